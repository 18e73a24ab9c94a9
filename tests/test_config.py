"""Sweep config parsing (issues #9, #10): the stored TOML reads back to the same config,
number expressions ("pi/2"), store-size checks, field names, ``hrcmap params --kind``."""

import math
import tomllib
from collections import namedtuple

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcmap import InputError
from hrcmap.cli import cli
from hrcmap.kinds import KINDS
from hrcmap.sweeps import run_sweep
from hrcmap.sweeps._config import (
    EXAMPLES,
    MAX_AXIS_POINTS,
    STORE_LIMIT_BYTES,
    apply_set,
    check_store_size,
    estimate_store_bytes,
    example_text,
    number_value,
    parse_config,
    resolve_numbers,
    to_toml,
)

BASE = {"model": {"K_Hd": 50.0}, "sweep": {"K_Rp": {"start": 0.0, "stop": 10.0, "num": 3}}}
REGION = {"kind": "region", "K_nor": 10.0, "theta_mod": [0.0, 0.1]}

#: SweepConfig.hash of every built-in example, computed before the TOML writer changed:
#: a run started then must still resume (the hash is of the parsed document, not the text).
OLD_HASHES = {
    "zhao2023-fig4": "a9ab5475ec8d34b45bb6373a5992b77763b7fee36b0324cbcd5929cbc0e7e593",
    "zhao2023-fig5": "71849bde9b6a29ab9c3819ab74336c8e10f656612414c765a73f430ca99548f0",
    "zhao2023-fig8": "ba75d4ad721c29024f232f0c82e1e1472c81880316d91da8a6b68fc683735d2f",
    "jlassi2014-chatter": "90a558dc0ca5c1ac5a1b28346e831fac6086f3f7955c76d4b1a369ca7a189d3d",
    "jlassi2014-lqr": "ed6994b081c0c6687e21dd0c85c6c16fc684616447c13e8195c98a56a145c861",
    "admittance-filter": "9ded7f83964ad309b7c00cef50ee3f83cb99b3efe27083c058c9878e227b93f6",
}


def _with(**tables):
    return {**{k: dict(v) for k, v in BASE.items()}, **tables}


def _same_config(a, b):
    assert (a.kind, a.environment, a.fixed, a.simulate, a.raw, a.hash) == \
        (b.kind, b.environment, b.fixed, b.simulate, b.raw, b.hash)
    assert list(a.axes) == list(b.axes)
    for name in a.axes:
        np.testing.assert_array_equal(a.axes[name], b.axes[name])


# -- round trip ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_round_trips_and_keeps_its_hash(name):
    assert set(OLD_HASHES) == set(EXAMPLES)
    cfg = parse_config(tomllib.loads(example_text(name)))
    assert cfg.hash == OLD_HASHES[name]
    back = tomllib.loads(cfg.toml)
    assert back == cfg.raw
    _same_config(parse_config(back), cfg)


def test_odd_certify_names_are_stored_as_valid_toml():
    names = ["mode I", 'say "hi"', "a.b", "théta", "two\nlines", ""]
    cfg = parse_config(_with(certify={n: dict(REGION) for n in names}))
    back = tomllib.loads(cfg.toml)  # unquoted keys made this a TOMLDecodeError
    assert list(back["certify"]) == names
    _same_config(parse_config(back), cfg)


_keys = st.text(st.characters(blacklist_categories=("Cs",)), max_size=8) | st.sampled_from(
    ["mode I", "a.b", 'q"uote', "new\nline", "é", "tab\t", "[x]", "#", "=", "'"])
_scalars = (st.integers(-2**70, 2**70) | st.floats(allow_nan=False) | st.booleans()
            | st.text(st.characters(blacklist_categories=("Cs",)), max_size=8))
_values = _scalars | st.lists(_scalars, max_size=3)
_tables = st.recursive(st.dictionaries(_keys, _values, max_size=3),
                       lambda inner: st.dictionaries(_keys, inner | _values, max_size=3),
                       max_leaves=8)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(["model", "sweep", "simulate", "certify"]), _tables,
                       min_size=1))
def test_to_toml_round_trips_any_document(doc):
    assert tomllib.loads(to_toml(doc)) == doc


@settings(max_examples=25, deadline=None)
@given(st.lists(_keys, min_size=1, max_size=3, unique=True))
def test_parse_write_parse_is_the_identity_for_odd_family_names(names):
    cfg = parse_config(_with(certify={n: dict(REGION) for n in names}))
    _same_config(parse_config(tomllib.loads(cfg.toml)), cfg)


# -- number expressions --------------------------------------------------------------------


@pytest.mark.parametrize("text, value", [
    ("pi", math.pi), ("pi/2", math.pi / 2), ("3*pi/4", 0.75 * math.pi), ("-pi/6", -math.pi / 6),
    (" (1 + 2) * pi ", 3 * math.pi), ("1e-3", 1e-3), ("+2", 2.0), ("2*(pi-1)/4", (math.pi - 1) / 2),
])
def test_number_expressions(text, value):
    assert number_value(text, "f") == pytest.approx(value, rel=1e-15)


@pytest.mark.parametrize("text", [
    "__import__('os').system('false')", "pi**2", "e", "1/0", "abs(1)", "pi.real", "1e308*10",
    "", "1" * 300, "True", "[1]", "1 if 1 else 2", "1j", "x", "pi pi", "'1'", "9" * 400,
])
def test_number_expressions_refused(text):
    with pytest.raises(InputError) as exc:
        number_value(text, "sweep.theta_mod.stop")
    assert exc.value.field == "sweep.theta_mod.stop"


def test_pi_in_sweep_and_model_keeps_the_string_as_written():
    raw = {"model": {"K_nor": 10.0, "theta_II": "pi/12"},
           "sweep": {"theta_mod": {"start": "pi/2", "stop": "pi", "num": 3},
                     "K_Hd": {"values": ["10", 20.0]}}}
    cfg = parse_config(raw)
    np.testing.assert_array_equal(cfg.axes["theta_mod"], np.linspace(math.pi / 2, math.pi, 3))
    np.testing.assert_array_equal(cfg.axes["K_Hd"], [10.0, 20.0])
    assert cfg.fixed["theta_II"] == math.pi / 12
    assert cfg.raw["sweep"]["theta_mod"]["stop"] == "pi"
    numeric = parse_config(resolve_numbers(raw))
    assert numeric.raw["sweep"]["theta_mod"]["stop"] == math.pi
    assert numeric.fixed == cfg.fixed and numeric.hash != cfg.hash
    _same_config(parse_config(tomllib.loads(cfg.toml)), cfg)


# -- store size ----------------------------------------------------------------------------


def test_estimate_matches_the_written_store(tmp_path):
    cfg = parse_config(_with(sweep={"K_Rp": {"start": 0.0, "stop": 10.0, "num": 3},
                                    "K_Rf": {"values": [-1.0, 1.0]}}))
    ds = run_sweep(cfg, tmp_path / "run", progress=False)
    assert estimate_store_bytes(cfg) == ds.nbytes  # data variables + coordinates


def _huge(num=10**5):
    return parse_config({"sweep": {"K_Rp": {"start": 0.0, "stop": 1.0, "num": num},
                                   "K_Rf": {"start": 0.0, "stop": 1.0, "num": num}}})


Usage = namedtuple("Usage", "total used free")


def test_store_size_limit_and_free_space(tmp_path, monkeypatch):
    cfg = _huge()  # 10^10 points
    per_point = sum(np.dtype(d).itemsize for d, _, _ in KINDS["coupled"].variables(cfg).values())
    assert estimate_store_bytes(cfg) == 10**10 * per_point + 8 * 2 * 10**5
    out = tmp_path / "a" / "b" / "run"
    seen = []
    monkeypatch.setattr("shutil.disk_usage",
                        lambda p: seen.append(p) or Usage(10**15, 0, 10**15))
    with pytest.raises(InputError) as exc:
        check_store_size(cfg, out, allow_large=False)
    assert exc.value.field == "--allow-large" and " GB (uncompressed" in exc.value.message
    assert f"about {10**10 * per_point / 1e9:.3g} GB" in exc.value.message
    assert check_store_size(cfg, out, allow_large=True) == estimate_store_bytes(cfg)
    assert seen == [tmp_path, tmp_path]  # the nearest existing parent
    mid = parse_config(_with(sweep={"K_Rp": {"start": 0.0, "stop": 1.0, "num": 10**5},
                                    "K_Rf": {"start": 0.0, "stop": 1.0, "num": 500}}))
    assert STORE_LIMIT_BYTES < estimate_store_bytes(mid) < 10 * STORE_LIMIT_BYTES
    with pytest.raises(InputError) as exc:
        check_store_size(mid, out, allow_large=False)
    assert exc.value.field == "--allow-large" and " GB (uncompressed" in exc.value.message
    monkeypatch.setattr("shutil.disk_usage", lambda p: Usage(10**12, 0, 10**9))
    with pytest.raises(InputError) as exc:
        check_store_size(cfg, out, allow_large=False)  # no room: refused first
    assert exc.value.field == "--out" and "1 GB free" in exc.value.message
    assert "--allow-large" in exc.value.message
    # The estimate is uncompressed (an upper bound): the flag is the user's call.
    assert check_store_size(cfg, out, allow_large=True) == estimate_store_bytes(cfg)
    assert cfg.size == 10**10
    big = parse_config(_with(sweep={k: {"start": 1.0, "stop": 2.0, "num": 10**6}
                                    for k in ("K_Rp", "K_Rf", "K_Rd", "K_Hp")}))
    assert big.size == 10**24  # not wrapped around int64
    assert estimate_store_bytes(big) == 10**24 * per_point + 8 * 4 * 10**6
    small = parse_config(BASE)
    assert check_store_size(small, out, allow_large=False) == estimate_store_bytes(small)
    assert estimate_store_bytes(small) < 10**9 < STORE_LIMIT_BYTES
    assert not (tmp_path / "a").exists()


def test_huge_axis_refused_before_it_is_built(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("linspace called")

    monkeypatch.setattr(np, "linspace", boom)
    with pytest.raises(InputError) as exc:
        parse_config(_with(sweep={"K_Rp": {"start": 0.0, "stop": 1.0,
                                           "num": MAX_AXIS_POINTS + 1}}))
    assert exc.value.field == "sweep.K_Rp.num"


# -- fields, tables, environments ----------------------------------------------------------


@pytest.mark.parametrize("raw, field", [
    ({**BASE, "model": [1]}, "model"),
    ({**BASE, "model": "x"}, "model"),
    ({**BASE, "model": 3}, "model"),
    ({"model": {}, "sweep": [1]}, "sweep"),
    ({"model": {}, "sweep": "x"}, "sweep"),
    ({"model": {}, "sweep": 3}, "sweep"),
    ({**BASE, "simulate": [1]}, "simulate"),
    ({**BASE, "simulate": "x"}, "simulate"),
    ({**BASE, "simulate": 3}, "simulate"),
    ({**BASE, "certify": 5}, "certify"),
    ({**BASE, "certify": {"fam": [{"kind": "region"}]}}, "certify.fam"),
    ({**BASE, "certify": {"when": tomllib.loads("d = 1979-05-27")["d"]}}, "certify.when"),
    ({**BASE, "certify": {"mode I": {**REGION, "kind": "bogus"}}}, 'certify."mode I".kind'),
    ({**BASE, "certify": {"f": {**REGION, "theta_mod": "pi/0"}}}, "certify.f.theta_mod"),
    ({**BASE, "certify": {}}, "certify"),
    ({"model": {"a\nb": 1.0}, "sweep": BASE["sweep"]}, 'model."a\\nb"'),
    ({"model": {}, "sweep": {"x.y": {"values": [1.0]}}}, 'sweep."x.y"'),
    ({"model": {}, "sweep": {"K_Rp": {"values": [1.0], "n m": 1}}}, 'sweep.K_Rp."n m"'),
    ({"model": {}, "sweep": {"theta_mod": {"values": [9.0]}}}, "sweep.theta_mod"),
    ({"model": {}, "sweep": {"K_Rp": {"start": "pi", "stop": "2pi", "num": 2}}},
     "sweep.K_Rp.stop"),
    ({"model": {"K_Hd": "pi/"}, "sweep": BASE["sweep"]}, "model.K_Hd"),
    ({**BASE, "simulate": {"dt x": 1}}, 'simulate."dt x"'),
    ({**BASE, "model": {"environment": ["none"]}}, "model.environment"),
    ({**BASE, "nope table": {}}, '"nope table"'),
])
def test_bad_tables_name_the_key_as_written(raw, field):
    with pytest.raises(InputError) as exc:
        parse_config(raw)
    assert exc.value.field == field
    assert len(str(exc.value).splitlines()) == 1


def test_certify_table_needs_the_coupled_kind():
    raw = tomllib.loads(example_text("jlassi2014-chatter"))
    parse_config(raw)
    with pytest.raises(InputError) as exc:
        parse_config({**raw, "certify": {"f": dict(REGION)}})
    assert exc.value.field == "certify"


@pytest.mark.parametrize("example", ["jlassi2014-chatter", "jlassi2014-lqr"])
def test_module_kinds_have_no_environment(example):
    raw = tomllib.loads(example_text(example))
    assert parse_config(apply_set(raw, ["environment=none"])).environment == "none"
    for bad in ("bogus", "spring", "wall"):
        with pytest.raises(InputError) as exc:
            parse_config(apply_set(raw, [f"environment={bad}"]))
        assert exc.value.field == "model.environment"


def test_input_error_is_always_one_line():
    exc = InputError("model.a\nb", "x\ny\r\u2028z\x00")
    assert len(str(exc).splitlines()) == 1
    assert len(f"error: {exc.field}: {exc.message}".splitlines()) == 1


def test_set_paths():
    raw = apply_set(BASE, ['certify."mode I".kind=region', "certify=5"])
    assert raw["certify"] == 5
    raw = apply_set(BASE, ['certify."mode I".kind=region', 'sweep.K_Rp.stop="pi"', "K_Rp=1"])
    assert raw["certify"] == {"mode I": {"kind": "region"}}
    assert raw["model"]["K_Rp"] == 1 and "K_Rp" not in raw["sweep"]
    assert apply_set(BASE, ["model=[1]"])["model"] == [1]
    for bad in ("a b=1", "=1", "K_Hd = 1\nK_Rd=2", "[x]=1"):
        with pytest.raises(InputError) as exc:
            apply_set(BASE, [bad])
        assert exc.value.field == "--set"


# -- hrcmap params --kind ------------------------------------------------------------------


def test_params_of_a_config_defined_kind_says_where_they_are():
    res = CliRunner().invoke(cli, ["params", "--kind", "linear"])
    assert res.exit_code == 0 and "[model.parameters]" in res.output


@pytest.mark.parametrize("kind", [k for k in KINDS if KINDS[k].parameters()])
def test_params_lists_each_kind_and_the_hint_points_there(kind):
    res = CliRunner().invoke(cli, ["params", "--kind", kind])
    assert res.exit_code == 0, res.output
    names = [line.split()[0] for line in res.output.splitlines() if not line.startswith("#")]
    assert names == list(KINDS[kind].parameters())
    with pytest.raises(InputError) as exc:
        parse_config({"model": {"kind": kind, "bogus_param": 1.0},
                      "sweep": {names[0]: {"values": [
                          KINDS[kind].parameters()[names[0]].default]}}})
    assert exc.value.message.endswith(f"`hrcmap params --kind {kind}` lists them")


# -- a run stores what it was given, and the run readers see the numbers --------------------


def test_run_with_odd_family_and_pi_reads_back(tmp_path):
    import xarray as xr

    from hrcmap.reports._figures import run_fixed_values
    from hrcmap.validation._validate import load_run

    (tmp_path / "c.toml").write_text(
        '[model]\nK_nor = 10.0\ntheta_mod = "pi/3"\n\n[sweep.K_Hd]\nvalues = ["10*pi", 50]\n\n'
        '[certify."mode I"]\nkind = "region"\nK_nor = 10.0\ntheta_mod = [0.0, 0.1]\n')
    run = tmp_path / "run"
    res = CliRunner().invoke(cli, ["sweep", str(tmp_path / "c.toml"), "--out", str(run),
                                   "--quiet"])
    assert res.exit_code == 0, res.output
    ds = xr.open_zarr(run / "sweep.zarr", consolidated=False)
    stored = tomllib.loads(ds.attrs["config_toml"])
    assert stored["model"]["theta_mod"] == "pi/3"
    assert list(stored["certify"]) == ["mode I"]
    np.testing.assert_array_equal(ds["K_Hd"].values, [10 * math.pi, 50.0])
    np.testing.assert_allclose(ds["K_Rp"].values, 10 * math.sin(math.pi / 3), rtol=1e-15)
    assert run_fixed_values(ds)["theta_mod"] == math.pi / 3
    assert load_run(run)[1].fixed["theta_mod"] == math.pi / 3
    res = CliRunner().invoke(cli, ["certify", str(run), "--quiet"])
    assert res.exit_code == 0, res.output


def test_certify_config_takes_number_expressions():
    from hrcmap.analysis._lmi_families import run_config

    def record(k_hd, k_nor):
        (rec,) = run_config({"model": {"K_Hd": k_hd},
                             "certify": {"f": {**REGION, "K_nor": k_nor}}})
        return rec

    a, b = record("25*2", "5+5"), record(50.0, 10.0)
    # The conic solver's last digits vary from one call to the next (same inputs too).
    assert a["status"] == b["status"] == "certified"
    assert a["details"]["decay_bounds"] == b["details"]["decay_bounds"]
    assert a["decay_rate"] == pytest.approx(b["decay_rate"], rel=1e-9)
