"""Dask without exposure: the cluster ``--executor dask`` starts listens on loopback only,
and a remote scheduler is reached over TLS (``--tls-ca/--tls-cert/--tls-key``), tested with
self-signed certificates made by ``openssl`` on 127.0.0.1."""

from __future__ import annotations

import ipaddress
import os
import subprocess
from pathlib import Path

import dask
import psutil
import pytest
import xarray as xr
from click.testing import CliRunner
from distributed import Client, LocalCluster, Security
from helpers import SMALL_SWEEP

from hrcmap.cli import cli
from hrcmap.sweeps import _run, open_run

CONFIG = SMALL_SWEEP
CHUNK = ["--chunk-points", "40"]  # 6 chunks


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line_error(res, code=2):
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == code, res.output
    assert len(lines) == 1 and lines[0].startswith("error: "), res.output
    return lines[0]


def listeners() -> set[tuple[str, int]]:
    """(address, port) of every socket this process listens on (TCP, IPv4 and IPv6)."""
    return {(c.laddr.ip, c.laddr.port) for c in psutil.Process(os.getpid()).net_connections("inet")
            if c.status == psutil.CONN_LISTEN}


@pytest.fixture(scope="module")
def config(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "sweep.toml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def reference(config, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref") / "run"
    res = run("sweep", config, "--out", out, "--quiet", *CHUNK, "--workers", 1)
    assert res.exit_code == 0, res.output
    return open_run(out).load()


@pytest.fixture(scope="module")
def certs(tmp_path_factory) -> dict[str, Path]:
    """A self-signed CA and one certificate it signed for 127.0.0.1 (server and client)."""
    d = tmp_path_factory.mktemp("tls")
    ec = ["-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:prime256v1", "-nodes"]

    def ssl(*args):
        subprocess.run(["openssl", *args], cwd=d, check=True, capture_output=True)

    ssl("req", "-x509", *ec, "-days", "2", "-subj", "/CN=hrcmap-test-ca", "-keyout", "ca.key",
        "-out", "ca.pem")
    ssl("req", *ec, "-subj", "/CN=127.0.0.1", "-keyout", "key.pem", "-out", "req.csr")
    (d / "ext.cnf").write_text("subjectAltName=IP:127.0.0.1\n"
                               "extendedKeyUsage=serverAuth,clientAuth\n")
    ssl("x509", "-req", "-in", "req.csr", "-CA", "ca.pem", "-CAkey", "ca.key",
        "-CAcreateserial", "-days", "2", "-extfile", "ext.cnf", "-out", "cert.pem")
    return {"ca": d / "ca.pem", "cert": d / "cert.pem", "key": d / "key.pem"}


@pytest.fixture(scope="module")
def tls_scheduler(certs):
    """A TLS-only scheduler and worker on 127.0.0.1 (in this process)."""
    c = {k: str(v) for k, v in certs.items()}
    sec = Security(tls_ca_file=c["ca"], require_encryption=True,
                   tls_scheduler_cert=c["cert"], tls_scheduler_key=c["key"],
                   tls_worker_cert=c["cert"], tls_worker_key=c["key"],
                   tls_client_cert=c["cert"], tls_client_key=c["key"])
    cluster = LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                           protocol="tls://", host="127.0.0.1", security=sec,
                           dashboard_address="127.0.0.1:0")
    try:
        yield cluster.scheduler_address
    finally:
        cluster.close()


def tls_args(certs):
    return ["--tls-ca", certs["ca"], "--tls-cert", certs["cert"], "--tls-key", certs["key"]]


# ------------------------------------------------------------------- the local cluster


def test_local_cluster_listens_on_loopback_only(config, reference, tmp_path, monkeypatch):
    before = listeners()
    seen = {}
    real = _run._execute_dask

    def watched(out, cfg, plan, todo, client, bar):
        seen["during"] = listeners() - before
        seen["scheduler"] = client.scheduler.address
        return real(out, cfg, plan, todo, client, bar)

    monkeypatch.setattr(_run, "_execute_dask", watched)
    out = tmp_path / "run"
    res = run("sweep", config, "--out", out, "--quiet", *CHUNK, "--executor", "dask")
    assert res.exit_code == 0, res.output
    # The cluster does open sockets (its HTTP endpoints): each on a loopback address.
    assert seen["during"], "no listener seen: the check would not see a wildcard one either"
    outside = {(a, p) for a, p in seen["during"] if not ipaddress.ip_address(a).is_loopback}
    assert outside == set(), f"listening beyond loopback: {outside}"
    assert seen["scheduler"].startswith("inproc://")  # no TCP comm port at all
    xr.testing.assert_identical(open_run(out).load(), reference)
    assert listeners() - before == set()  # and all of them closed with the run


# ------------------------------------------------------------------- TLS


def test_tls_scheduler_gives_the_same_store(config, reference, certs, tls_scheduler, tmp_path):
    assert tls_scheduler.startswith("tls://127.0.0.1:")
    out = tmp_path / "run"
    res = run("sweep", config, "--out", out, "--quiet", *CHUNK, "--executor", "dask",
              "--scheduler", tls_scheduler, *tls_args(certs))
    assert res.exit_code == 0, res.output
    xr.testing.assert_identical(open_run(out).load(), reference)


def test_tls_scheduler_refuses_a_client_without_tls(config, certs, tls_scheduler, tmp_path):
    # The scheduler really requires TLS: a plain client cannot connect...
    with pytest.raises(TypeError, match="TLS"):
        Client(tls_scheduler, timeout="5s", set_as_default=False)
    # ...and the CLI says so in one line, writing nothing.
    out = tmp_path / "run"
    line = one_line_error(run("sweep", config, "--out", out, "--quiet", "--executor", "dask",
                              "--scheduler", tls_scheduler))
    assert line.startswith("error: --scheduler: cannot connect")
    assert not out.exists()
    assert dask.config.get("scheduler", None) is None  # no default client left behind


def test_tls_with_a_certificate_from_another_ca_is_refused(config, certs, tls_scheduler,
                                                           tmp_path):
    other = tmp_path / "other"
    other.mkdir()
    subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt",
                    "ec_paramgen_curve:prime256v1", "-nodes", "-days", "2", "-subj",
                    "/CN=127.0.0.1", "-keyout", "key.pem", "-out", "cert.pem"], cwd=other,
                   check=True, capture_output=True)
    out = tmp_path / "run"
    line = one_line_error(run("sweep", config, "--out", out, "--quiet", "--executor", "dask",
                              "--scheduler", tls_scheduler, "--tls-ca", certs["ca"],
                              "--tls-cert", other / "cert.pem", "--tls-key",
                              other / "key.pem"))
    assert line.startswith("error: --scheduler: cannot connect") and "TLS files" in line
    assert not out.exists()


@pytest.mark.parametrize("case", ["missing-file", "only-ca", "no-scheduler", "tcp-address",
                                  "local-executor"])
def test_bad_tls_options_are_one_line_and_write_nothing(config, certs, tmp_path, case):
    args = ["--executor", "dask", "--scheduler", "tls://127.0.0.1:1", *tls_args(certs)]
    field = "--tls-key"
    if case == "missing-file":
        args[args.index("--tls-key") + 1] = tmp_path / "nope.pem"
    elif case == "only-ca":
        args = args[:6]
        field = "--tls-cert"
    elif case == "no-scheduler":
        args = ["--executor", "dask", *tls_args(certs)]
        field = "--tls-ca"
    elif case == "tcp-address":
        args[3] = "tcp://127.0.0.1:1"
        field = "--scheduler"
    else:
        args = tls_args(certs)
        field = "--tls-ca"
    out = tmp_path / "run"
    line = one_line_error(run("sweep", config, "--out", out, "--quiet", *args))
    assert line.startswith(f"error: {field}: "), line
    assert not out.exists()
