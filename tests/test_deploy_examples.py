"""The deployment examples (examples/deploy/*.py, docs/deploy.md) cannot run here (no SLURM,
PBS or Kubernetes), so this checks what can be checked without them: each script compiles
and passes ruff, every hrcmap name it imports exists, its calls into hrcmap bind to the
real signatures, and its calls into dask-jobqueue / dask-kubernetes use only keywords those
projects document (dask-jobqueue's ``JobQueueCluster``/``SLURMCluster``/``PBSCluster`` and
``scale``, the operator's ``KubeCluster`` and ``make_cluster_spec``, read off their current
sources; ``distributed.Security`` is checked against the installed class)."""

from __future__ import annotations

import ast
import importlib
import inspect
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted((ROOT / "examples" / "deploy").glob("*.py"))

_JOBQUEUE = {"cores", "memory", "processes", "walltime", "queue", "account", "security",
             "scheduler_options", "job_extra_directives", "job_script_prologue", "interface",
             "local_directory", "log_directory", "python", "death_timeout", "n_workers",
             "shared_temp_directory", "worker_extra_args", "job_directives_skip", "nanny",
             "protocol", "name", "config_name"}
#: Keywords each third-party callable documents (checked by hand against their sources).
DOCUMENTED = {
    "SLURMCluster": _JOBQUEUE | {"job_cpu", "job_mem"},
    "PBSCluster": _JOBQUEUE | {"resource_spec"},
    "scale": {"n", "jobs", "memory", "cores", "worker_group"},
    "KubeCluster": {"name", "namespace", "image", "n_workers", "resources", "env",
                    "worker_command", "custom_cluster_spec", "create_mode",
                    "shutdown_on_close", "idle_timeout", "resource_timeout",
                    "scheduler_service_type", "port_forward_cluster_ip", "jupyter"},
    "make_cluster_spec": {"name", "image", "n_workers", "resources", "env",
                          "worker_command", "scheduler_service_type", "idle_timeout",
                          "jupyter"},
    "Security": {"require_encryption", "tls_ca_file", "tls_client_key", "tls_client_cert",
                 "tls_scheduler_key", "tls_scheduler_cert", "tls_worker_key",
                 "tls_worker_cert"},
}


def test_security_keywords_are_the_installed_ones():
    from distributed import Security

    assert DOCUMENTED["Security"] <= set(Security.__slots__)


def test_there_are_the_three_examples():
    assert [p.name for p in SCRIPTS] == ["kubernetes.py", "pbs.py", "slurm.py"]


def test_the_examples_pass_ruff():
    ruff = Path(sys.executable).with_name("ruff")
    res = subprocess.run([str(ruff), "check", *map(str, SCRIPTS)], capture_output=True,
                         text=True, cwd=ROOT)
    assert res.returncode == 0, res.stdout + res.stderr


def _name(func: ast.expr) -> str | None:
    if isinstance(func, ast.Name):
        return func.id
    if isinstance(func, ast.Attribute):
        return func.attr
    return None


@pytest.mark.parametrize("script", SCRIPTS, ids=lambda p: p.name)
def test_example_compiles_and_its_calls_match(script):
    source = script.read_text()
    tree = ast.parse(compile(source, str(script), "exec", ast.PyCF_ONLY_AST))
    hrcmap_names = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module.split(".")[0] == "hrcmap":
            module = importlib.import_module(node.module)
            for alias in node.names:
                assert hasattr(module, alias.name), f"{node.module} has no {alias.name}"
                hrcmap_names[alias.asname or alias.name] = getattr(module, alias.name)
    assert "run_sweep" in hrcmap_names  # every example drives hrcmap's Python API
    checked = set()
    for node in ast.walk(tree):
        if not isinstance(node, ast.Call):
            continue
        name = _name(node.func)
        keywords = [k.arg for k in node.keywords]
        assert None not in keywords, f"{name}: **kwargs cannot be checked"
        if isinstance(node.func, ast.Name) and name in hrcmap_names:
            sig = inspect.signature(hrcmap_names[name])
            # Placeholders: the binding, not the values, is what is checked here.
            sig.bind(*[None] * len(node.args), **dict.fromkeys(keywords))
            checked.add(name)
        elif name in DOCUMENTED:
            unknown = set(keywords) - DOCUMENTED[name]
            assert not unknown, f"{script.name}: {name}() has no keyword(s) {unknown}"
            checked.add(name)
    assert {"run_sweep", "load_config"} <= checked
    run_calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and _name(n.func) == "run_sweep"]
    for call in run_calls:
        kw = {k.arg: k.value for k in call.keywords}
        assert isinstance(kw.get("executor"), ast.Constant) and kw["executor"].value == "dask"
        assert ast.unparse(kw["scheduler"]) == "cluster.scheduler_address"
