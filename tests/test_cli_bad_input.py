"""Bad input to every ``hrcmap`` sub-command: exit code 2, one line ``error: FIELD: ...``
naming the field, no traceback, and nothing written."""

from pathlib import Path

import pytest
from click.testing import CliRunner

from hrcmap.cli import cli

SMALL = ["--set", "sweep.K_Rp.num=3", "--set", "sweep.K_Rf.num=3",
         "--set", "simulate.duration=0.1"]
FIG4 = ["sweep", "--example", "zhao2023-fig4", "--out", "@/new", "--quiet", *SMALL]
CHATTER = ["sweep", "--example", "jlassi2014-chatter", "--out", "@/new", "--quiet"]
LQR = ["sweep", "--example", "jlassi2014-lqr", "--out", "@/new", "--quiet"]
OTG = ["otg", "simulate", "--out", "@/new"]
PEND = ["penducobot", "simulate", "--out", "@/new", "--duration", "0.1"]


@pytest.fixture(scope="module")
def base(tmp_path_factory):
    """A complete 3x3 run, an interrupted one, a config, a file, an empty folder, CSVs."""
    b = tmp_path_factory.mktemp("bad")
    for name, extra in (("run", []), ("part", ["--chunk-points", "3", "--max-chunks", "1"])):
        res = CliRunner().invoke(cli, ["sweep", "--example", "zhao2023-fig4", "--out",
                                       str(b / name), "--quiet", *SMALL, *extra])
        assert res.exit_code == 0, res.output
    (b / "cfg.toml").write_text("[model]\nK_Hd = 50.0\n\n[sweep.K_Rp]\nstart = 0.0\n"
                                "stop = 10.0\nnum = 3\n")
    (b / "empty.toml").write_text("")
    (b / "latin1.toml").write_bytes("[model]\nK_Hd = 50.0 # \u00e9\n".encode("latin-1"))
    (b / "top.toml").write_text("model = [1]\n\n[sweep.K_Rp]\nvalues = [1.0]\n")
    (b / "newline.toml").write_text('[model]\n"a\\nb" = 1.0\n\n[sweep.K_Rp]\nvalues = [1.0]\n')
    (b / "fam.toml").write_text("[model]\nK_Hd = 50.0\n\n[sweep.K_Rp]\nvalues = [1.0]\n\n"
                                "[[certify.fam]]\nkind = \"region\"\n")
    (b / "afile").write_text("x")
    (b / "notrun").mkdir()
    (b / "nan.csv").write_text("t,Fx\n0,1\n0.001,nan\n0.002,3\n")
    (b / "one.csv").write_text("t,Fx\n0,1\n")
    (b / "ok.csv").write_text("t,Fx\n0,1\n0.1,1\n0.2,1\n")
    return b


CASES = [
    # sweep: config values and --set
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "K_Hd=nan"], "model.K_Hd"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "K_Hd=-1"], "model.K_Hd"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "K_Hd=abc"], "model.K_Hd"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "K_Hdd=1"], "model.K_Hdd"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.K_Rp.num=0"], "sweep.K_Rp.num"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.K_Rp.start=inf"],
     "sweep.K_Rp.start"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.K_Rp.start=-1e308",
      "--set", "sweep.K_Rp.stop=1e308"], "sweep.K_Rp"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.K_Rp.num=100000000000000"],
     "sweep.K_Rp.num"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "model.kind=[1]"], "model.kind"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "noequals"], "--set"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "a b=1"], "--set"),
    # sweep: config files and tables of the wrong type (issues #9, #10)
    (["sweep", "@/latin1.toml", "--out", "@/new"], "CONFIG"),
    (["sweep", "@/top.toml", "--out", "@/new"], "model"),
    (["sweep", "@/fam.toml", "--out", "@/new"], "certify.fam"),
    (["sweep", "@/newline.toml", "--out", "@/new"], 'model."a\\nb"'),
    *[(["sweep", "@/cfg.toml", "--out", "@/new", "--set", f"{table}={value}"], table)
      for table in ("model", "sweep", "simulate", "certify") for value in ("[1]", '"x"', "3")],
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "certify.when=1979-05-27"],
     "certify.when"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "certify.fam.kind=region",
      "--set", "certify.fam.when=1979-05-27"], "certify.fam.when"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", 'certify.fam=[{kind="region"}]'],
     "certify.fam"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", 'certify."mode I".kind=bogus'],
     'certify."mode I".kind'),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", '"a\\nb"=1'], 'model."a\\nb"'),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.theta_mod.values=[9]"],
     "sweep.theta_mod"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", 'sweep.K_Rp.stop="pi**2"'],
     "sweep.K_Rp.stop"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", 'K_Hd="1/0"'], "model.K_Hd"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--set", "sweep.K_Rp.num=2000000000"],
     "sweep.K_Rp.num"),
    ([*CHATTER, "--set", "environment=bogus"], "model.environment"),
    ([*LQR, "--set", "environment=wall"], "model.environment"),
    ([*CHATTER, "--set", "certify.f.kind=region"], "certify"),
    ([*FIG4, "--set", "simulate.scenario=[1]"], "simulate.scenario"),
    ([*FIG4, "--set", "simulate.scenario=bogus"], "simulate.scenario"),
    ([*FIG4, "--set", "simulate.dt=0"], "simulate.dt"),
    ([*FIG4, "--set", "simulate.duration=nan"], "simulate.duration"),
    ([*FIG4, "--set", "simulate.dt=0.3"], "simulate.dt"),
    ([*CHATTER, "--set", "simulate.seed=1.5"], "simulate.seed"),
    ([*CHATTER, "--set", "simulate.batch_size=0"], "simulate.batch_size"),
    ([*CHATTER, "--set", "simulate.tail=1e9"], "simulate.dt"),
    ([*CHATTER, "--set", "hysteresis=-1"], "model.hysteresis"),
    ([*LQR, "--set", "simulate.plant=bogus"], "simulate.plant"),
    ([*LQR, "--set", "simulate.push_torque=3"], "simulate.push_torque"),
    ([*LQR, "--set", "simulate.batch_size=-2"], "simulate.batch_size"),
    ([*LQR, "--set", "r=0"], "model.r"),
    # sweep: options and folders
    (["sweep", "@/cfg.toml", "--out", "@/new", "--chunk-points", "0"], "--chunk-points"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--chunk-points", "x"], "--chunk-points"),
    (["sweep", "@/cfg.toml", "--out", "@/new", "--executor", "bogus"], "--executor"),
    (["sweep", "@/cfg.toml", "--out", "@/afile"], "--out"),
    (["sweep", "@/cfg.toml", "--out", "@/run"], "--out"),
    (["sweep", "@/cfg.toml", "--out", "@/run", "--resume"], "--resume"),
    (["sweep", "@/cfg.toml", "--out", "@/notrun", "--resume"], "--resume"),
    (["sweep", "@/notrun", "--out", "@/new"], "CONFIG"),
    (["sweep", "@/missing.toml", "--out", "@/new"], "CONFIG"),
    (["sweep", "@/empty.toml", "--out", "@/new"], "sweep"),
    (["sweep", "--example", "bogus", "--out", "@/new"], "--example"),
    (["sweep", "--example", "zhao2023-fig4"], "--out"),
    (["sweep", "--example", "zhao2023-fig4", "--out", "@/new", "--bogus"], "--bogus"),
    (["bogus"], "COMMAND"),
    # plot
    (["plot", "@/run", "bogus", "--out", "@/new.png"], "VARIABLE"),
    (["plot", "@/notrun", "stable", "--out", "@/new.png"], "RUN_DIR"),
    (["plot", "@/part", "stable", "--out", "@/new.png"], "RUN_DIR"),
    (["plot", "@/run", "stable", "--out", "@/notrun"], "--out"),
    (["plot", "@/run", "stable", "--out", "@/new.txt"], "--out"),
    # certify
    (["certify", "@/part"], "RUN_DIR"),
    (["certify", "@/notrun"], "RUN_DIR"),
    (["certify", "@/run", "--periods", "nan"], "--periods"),
    (["certify", "@/run", "--periods", "a,b"], "--periods"),
    (["certify", "@/run", "--law", "bogus"], "--law"),
    (["certify", "@/run", "--out", "@/new"], "--out"),
    (["certify", "@/empty.toml", "--out", "@/new"], "certify"),
    (["certify", "@/latin1.toml", "--out", "@/new"], "SOURCE"),
    (["certify", "--example", "bogus", "--out", "@/new"], "--example"),
    (["certify", "--example", "zhao2023-modes", "--out", "@/afile"], "--out"),
    # validate (all refused before any MuJoCo run)
    (["validate", "@/part", "--out", "@/new", "--no-render"], "RUN_DIR"),
    (["validate", "@/notrun", "--out", "@/new", "--no-render"], "RUN_DIR"),
    (["validate", "@/run", "--out", "@/new", "--points", "K_Rp=100,K_Rf=1"], "points"),
    (["validate", "@/run", "--out", "@/new", "--points", "K_Rp=1"], "points"),
    (["validate", "@/run", "--out", "@/new", "--points", "K_Rp=a,K_Rf=1"], "points"),
    (["validate", "@/run", "--out", "@/new", "--points", ";"], "points"),
    (["validate", "@/run", "--out", "@/new", "--controller", "bogus"], "--controller"),
    (["validate", "@/run", "--out", "@/new", "--rate", "7"], "rate"),
    (["validate", "@/run", "--out", "@/new", "--mass-scale", "inf"], "mass-scale"),
    (["validate", "@/run", "--out", "@/new", "--noise", "inf"], "noise"),
    (["validate", "@/run", "--out", "@/new", "--bias", "nan"], "bias"),
    (["validate", "@/run", "--out", "@/new", "--grip-damping", "inf"], "grip-damping"),
    (["validate", "@/run", "--out", "@/afile"], "--out"),
    (["validate", "--example", "bogus", "--out", "@/new"], "example"),
    # report, reproduce, demo, params
    (["report", "@/part"], "RUN_DIR"),
    (["report", "@/notrun"], "RUN_DIR"),
    (["report", "@/run", "--format", "docx"], "--format"),
    (["reproduce", "bogus", "--out", "@/new"], "PAPER"),
    (["reproduce", "zhao2023", "--out", "@/run", "--quick"], "--out"),
    (["reproduce", "zhao2023", "--out", "@/afile", "--quick"], "--out"),
    (["reproduce", "jlassi2014", "--out", "@/new", "--quick", "--format", ""], "--format"),
    (["demo", "--out", "@/afile"], "--out"),
    (["params", "extra"], "params"),
    (["params", "--kind", "bogus"], "--kind"),
    # penducobot
    (["penducobot", "lqr", "--q", "1,2,3"], "--q"),
    (["penducobot", "lqr", "--Q", "nan,1,1,1"], "--q"),
    (["penducobot", "lqr", "--r", "0"], "--r"),
    (["penducobot", "lqr", "--g", "nan"], "penducobot.g"),
    (["penducobot", "lqr", "--theta0-deg", "nan"], "--theta0-deg"),
    (["penducobot", "lqr", "--theta0-deg", "inf"], "--theta0-deg"),
    (["penducobot", "lqr", "--frame", "bogus"], "--frame"),
    (["penducobot", "bogus"], "COMMAND"),
    ([*PEND, "--weights", "3"], "--weights"),
    ([*PEND, "--dt", "0"], "force.dt"),
    ([*PEND, "--dt", "1"], "force.dt"),
    ([*PEND, "--amplitude", "inf"], "force.amplitude"),
    ([*PEND, "--theta0-deg", "nan"], "--theta0-deg"),
    (["penducobot", "simulate", "--out", "@/afile"], "--out"),
    # otg
    ([*OTG, "--force", "@/nan.csv"], "--force"),
    ([*OTG, "--force", "@/one.csv"], "--force"),
    ([*OTG, "--force", "@/empty.toml"], "--force"),
    ([*OTG, "--force", "@/notrun"], "--force"),
    ([*OTG, "--force", "@/ok.csv", "--noise", "nan"], "--noise"),
    ([*OTG, "--force", "@/ok.csv", "--noise", "1", "--seed", "-1"], "--seed"),
    ([*OTG, "--force", "@/ok.csv", "--f-th-down", "10"], "otg.f_th_down"),
    ([*OTG, "--force", "@/ok.csv", "--eps-r", "0"], "otg.eps_r"),
    ([*OTG, "--force", "sine", "--dt", "100", "--duration", "1"], "force.dt"),
    ([*OTG, "--force", "sine", "--direction-deg", "inf"], "force.direction_deg"),
    (["otg", "simulate", "--force", "@/ok.csv", "--out", "@/afile"], "--out"),
]


def _snapshot(root: Path) -> list:
    return sorted((str(p.relative_to(root)), p.stat().st_size if p.is_file() else -1,
                   p.stat().st_mtime_ns) for p in root.rglob("*"))


@pytest.mark.parametrize("args, field", CASES, ids=[" ".join(a[:4]) + f" [{f}]"
                                                   for a, f in CASES])
def test_bad_input_is_one_line_exit_2_and_writes_nothing(base, args, field):
    before = _snapshot(base)
    res = CliRunner().invoke(cli, [a.replace("@", str(base)) for a in args])
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    assert len(lines) == 1 and lines[0].startswith(f"error: {field}: "), res.output
    assert _snapshot(base) == before
