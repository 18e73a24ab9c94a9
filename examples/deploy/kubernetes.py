"""Run an hrcmap sweep on Kubernetes through the Dask operator (dask-kubernetes): the
operator starts a scheduler pod and worker pods from an image with hrcmap installed; this
script is the sweep's client and runs in a pod of the same cluster (a Job, or an
interactive pod) that mounts the run directory. Not run by the project's tests (no
Kubernetes here); see docs/deploy.md for the image, the volume claim and the driver pod.

    pip install 'hrcmap[dask]' dask-kubernetes      # in the image
    python examples/deploy/kubernetes.py sweep.toml /runs/fig4 \
        --image registry.example.org/hrcmap:0.1 --claim hrcmap-runs --workers 16

The workers mount the ReadWriteMany volume claim --claim at the path OUT lives under
(--mount, default /runs), as the driver pod does, or OUT is object storage (README,
"Runs on object storage"). The scheduler is a ClusterIP service: reachable inside the
Kubernetes cluster only. Rerun with --resume after an interruption.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import PurePosixPath

from dask_kubernetes.operator import KubeCluster, make_cluster_spec

from hrcmap import InputError
from hrcmap.sweeps import RunError, load_config, run_sweep


def cluster_spec(name: str, image: str, workers: int, cpu: str, memory: str, claim: str,
                 mount: str) -> dict:
    """A DaskCluster resource whose worker pods mount the run volume at `mount`."""
    per_worker = {"cpu": cpu, "memory": memory}
    spec = make_cluster_spec(name=name, image=image, n_workers=workers,
                             resources={"requests": per_worker, "limits": per_worker})
    pod = spec["spec"]["worker"]["spec"]
    pod["volumes"] = [{"name": "runs", "persistentVolumeClaim": {"claimName": claim}}]
    for container in pod["containers"]:
        container["volumeMounts"] = [{"name": "runs", "mountPath": mount}]
        # One thread a CPU asked for: Dask would otherwise count the node's cores.
        container["args"] += ["--nthreads", cpu]
    return spec


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", help="the sweep's TOML config")
    p.add_argument("out", help="the run directory, under --mount")
    p.add_argument("--image", required=True, help="an image with hrcmap[dask] installed")
    p.add_argument("--claim", required=True, help="ReadWriteMany PersistentVolumeClaim")
    p.add_argument("--mount", default="/runs", help="where the claim is mounted")
    p.add_argument("--workers", type=int, default=4, help="worker pods")
    p.add_argument("--cpu", default="2", help="CPUs per worker pod (whole number)")
    p.add_argument("--memory", default="4Gi", help="memory per worker pod")
    p.add_argument("--name", default="hrcmap-sweep", help="the DaskCluster's name")
    p.add_argument("--namespace", default=None, help="default: the pod's own namespace")
    p.add_argument("--resume", action="store_true", help="continue the run in OUT")
    args = p.parse_args()

    try:
        cfg = load_config(args.config)  # a bad config fails here, before any pod starts
        if not PurePosixPath(args.out).is_relative_to(args.mount):
            raise InputError("OUT", f"{args.out} is not under --mount {args.mount}, which "
                                    "the workers share")
        spec = cluster_spec(args.name, args.image, args.workers, args.cpu, args.memory,
                            args.claim, args.mount)
        with KubeCluster(custom_cluster_spec=spec, namespace=args.namespace) as cluster:
            ds = run_sweep(cfg, args.out, resume=args.resume, executor="dask",
                           scheduler=cluster.scheduler_address)
    except (InputError, RunError) as exc:  # one line, with hrcmap's exit codes
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2 if isinstance(exc, InputError) else 1)
    print(f"{args.out}: {dict(ds.sizes)} written; check it with `hrcmap check {args.out}`")


if __name__ == "__main__":
    main()
