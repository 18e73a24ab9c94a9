"""The validation's automatic points are named by what the analysis computes: the unstable
point with det S > 0 is not called "flutter" (it may grow through real eigenvalues)."""

import numpy as np
import xarray as xr
from helpers import PAPER

from hrcmap.analysis import analyze
from hrcmap.sim import CoupledParams, system_matrices
from hrcmap.sweeps import parse_config
from hrcmap.validation import pick_points


def test_unstable_det_s_positive_pick_is_named_by_det_s():
    kp = np.linspace(0.0, 10.0, 21)
    kf = np.linspace(-5.0, 2.0, 15)
    KP, KF = np.meshgrid(kp, kf, indexing="ij")
    res = analyze(CoupledParams.create(K_Rp=KP, K_Rf=KF, **PAPER))
    dims = ("K_Rp", "K_Rf")
    ds = xr.Dataset({k: (dims, res[k]) for k in ("stable", "spectral_abscissa", "boundary",
                                                  "force_eq", "mode")},
                    coords={"K_Rp": kp, "K_Rf": kf})
    ds.attrs["config_toml"] = "[model]\n" + "".join(f"{k} = {v}\n" for k, v in PAPER.items())
    cfg = parse_config({"model": dict(PAPER), "sweep": {"K_Rp": {"values": kp.tolist()},
                                                        "K_Rf": {"values": kf.tolist()}}})
    picks = dict(pick_points(ds, cfg))
    assert not any("flutter side" in label for label in picks), picks
    pt = picks["unstable (det S > 0 side)"]
    p = CoupledParams.create(**{**PAPER, **pt})
    S = -system_matrices(p)[0][2:, :2]
    ev = np.linalg.eigvals(system_matrices(p)[0])
    assert np.linalg.det(S) > 0 and ev.real.max() > 0
