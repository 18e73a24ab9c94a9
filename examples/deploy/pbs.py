"""Run an hrcmap sweep on a PBS cluster (PBS Pro, OpenPBS, Torque): dask-jobqueue submits
the Dask workers as batch jobs, this script runs the scheduler and the sweep's client (on
a login node, or in a small job of its own). Not run by the project's tests (no PBS
here); see docs/deploy.md.

    pip install 'hrcmap[dask]' dask-jobqueue
    python examples/deploy/pbs.py sweep.toml /scratch/$USER/runs/fig4 \
        --tls-dir ~/.hrcmap-tls --jobs 16 --queue workq --account myproject

OUT must be on a file system every compute node mounts at the same path (/scratch, GPFS,
Lustre, NFS), or be object storage (README, "Runs on object storage"). Rerun the same
command with --resume after an interruption (a job killed at its walltime, a lost
scheduler): only the missing chunks are computed.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dask_jobqueue import PBSCluster
from distributed import Security

from hrcmap import InputError
from hrcmap.sweeps import RunError, load_config, run_sweep


def tls_files(folder: str) -> dict[str, str]:
    """ca.pem, cert.pem and key.pem in `folder` (docs/deploy.md shows how to make them)."""
    d = Path(folder).expanduser().resolve()
    return {"ca": str(d / "ca.pem"), "cert": str(d / "cert.pem"), "key": str(d / "key.pem")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("config", help="the sweep's TOML config")
    p.add_argument("out", help="the run directory, on a file system every node mounts")
    p.add_argument("--tls-dir", required=True, help="folder with ca.pem, cert.pem, key.pem")
    p.add_argument("--jobs", type=int, default=4, help="batch jobs, one Dask worker each")
    p.add_argument("--cores", type=int, default=8, help="cores per job (worker threads)")
    p.add_argument("--memory", default="16GB", help="memory per job")
    p.add_argument("--walltime", default="01:00:00", help="walltime per job")
    p.add_argument("--queue", default=None, help="queue (#PBS -q)")
    p.add_argument("--account", default=None, help="account (#PBS -A)")
    p.add_argument("--resume", action="store_true", help="continue the run in OUT")
    args = p.parse_args()

    try:
        cfg = load_config(args.config)  # a bad config fails here, before any job is queued
        tls = tls_files(args.tls_dir)
        # One certificate for scheduler, workers and client, signed by the CA: the scheduler
        # listens on the cluster's network and executes what it is sent, so TLS is required.
        security = Security(tls_ca_file=tls["ca"], tls_scheduler_cert=tls["cert"],
                            tls_scheduler_key=tls["key"], tls_worker_cert=tls["cert"],
                            tls_worker_key=tls["key"], tls_client_cert=tls["cert"],
                            tls_client_key=tls["key"], require_encryption=True)
        # resource_spec defaults to select=1:ncpus=CORES:mem=MEMORY; pass resource_spec=... for
        # a site that wants another form.
        with PBSCluster(cores=args.cores, processes=1, memory=args.memory,
                        walltime=args.walltime, queue=args.queue, account=args.account,
                        security=security,
                        scheduler_options={"dashboard_address": "127.0.0.1:8787"}) as cluster:
            # The workers run this Python (sys.executable): its environment must be on the
            # shared file system too, or set python=... / job_script_prologue=[...].
            cluster.scale(jobs=args.jobs)
            # run_sweep waits for no worker: chunks start as jobs leave the queue.
            ds = run_sweep(cfg, Path(args.out).resolve(), resume=args.resume, executor="dask",
                           scheduler=cluster.scheduler_address, tls=tls)
    except (InputError, RunError) as exc:  # one line, with hrcmap's exit codes
        print(f"error: {exc}", file=sys.stderr)
        sys.exit(2 if isinstance(exc, InputError) else 1)
    print(f"{args.out}: {dict(ds.sizes)} written; check it with `hrcmap check {args.out}`")


if __name__ == "__main__":
    main()
