"""The ``admittance`` kind: the controller most collaborative robots ship, coupled to the
same hand model and sign convention as the coupled kind (docs/model.md §7.2).

    M_d x_R'' + D_d x_R' + K_d (x_R - x_Rr) = F_f           (virtual mass-spring-damper)
    tau_f F_f' = F - F_f                                     (force-sensor filter)
    x_H'' = -K_Hp (x_H - x_Hr) - K_Hd x_H' + K_Hf F          (Z23 eq. 3, unfiltered F)
    F = -K_HR (x_R + x_H)                                    (the coupling, Z23 eq. 4)

State (x_R, x_H, v_R, v_H, F_f), n = 5; with tau_f = 0 the filter is gone (F_f = F) and
the state is (x_R, x_H, v_R, v_H), n = 4, with F_f reported as F. Without the filter the
model is the coupled kind's under M_d = 1/K_Rf, K_d = K_Rp/K_Rf, D_d = K_Rd/K_Rf
(K_Rf > 0), which the tests check.
"""

from __future__ import annotations

import math

import numpy as np

from ..sim._params import PARAMETERS
from ._linear_kind import Group, LinearKind
from .base import ParamSpec

__all__ = ["Admittance"]

_HAND = ("K_Hp", "K_Hd", "K_Hf", "K_HR", "x_Hr")


def _p(name, default, unit, doc, lo=0.0, lo_open=False):
    return ParamSpec(name, float(default), doc, unit, lo, math.inf, lo_open)


PARAMS = {
    "M_d": _p("M_d", 2.0, "kg", "virtual (desired) mass of the admittance law", lo_open=True),
    "D_d": _p("D_d", 20.0, "N s/m", "virtual damping of the admittance law"),
    "K_d": _p("K_d", 0.0, "N/m", "virtual stiffness towards x_Rr (0: free drag)"),
    "tau_f": _p("tau_f", 0.01, "s", "time constant of the first-order force-sensor filter "
                                    "(0: no filter)"),
    "x_Rr": ParamSpec("x_Rr", 0.0, "reference position of the virtual spring", "m"),
    **{k: PARAMETERS[k] for k in _HAND},
}


class Admittance(LinearKind):
    """Admittance control with a force filter, coupled to the hand (module docstring)."""

    name = "admittance"
    description = ("admittance control M_d x'' + D_d x' + K_d (x - x_Rr) = F_f with a "
                   "first-order force filter, coupled to the Z23 hand")
    state_names = ("x_R", "x_H", "v_R", "v_H", "F_f")
    capabilities = LinearKind.capabilities | {"validation"}

    def parameters(self):
        return PARAMS

    def multi_affine(self, names) -> bool:
        # A holds 1/M_d and 1/tau_f: affine in the others (products of distinct ones).
        return not ({"M_d", "tau_f"} & set(names))

    def outputs(self, cfg):
        from .base import Output

        out = super().outputs(cfg)
        out["force_eq"] = Output("float64", "N", "interaction force at rest, "
                                                 "F = -K_HR (x_R + x_H) (NaN: no equilibrium)")
        out["F_f_eq"] = Output("float64", "N", "filtered force at rest (= force_eq)")
        for s, unit in zip(self.state_names, ("m", "m", "m/s", "m/s", "N"), strict=True):
            for suffix in ("_eq", "_final", "_peak"):
                if s + suffix in out:
                    o = out[s + suffix]
                    out[s + suffix] = Output(o.dtype, unit, o.description)
        if cfg is not None and cfg.simulate is not None:
            out["F_f_peak"] = Output("float64", "N", "largest |F_f| over the run (NaN "
                                                     "without a filter: F_f is F then)")
        return out

    def evaluate(self, swept, cfg):
        out = super().evaluate(swept, cfg)
        v = self.point_values(cfg, swept)
        out["force_eq"] = -v["K_HR"] * (out["x_R_eq"] + out["x_H_eq"])
        return out

    def groups(self, values, cfg):
        tau = np.asarray(values["tau_f"], float)
        for filt in (True, False):
            idx = np.flatnonzero((tau > 0) == filt)
            if idx.size:
                sub = {k: np.asarray(v)[idx] for k, v in values.items()}
                A, b = self._matrices(sub, filt)
                n = A.shape[-1]
                yield Group(idx, A, b, np.zeros((idx.size, n)),
                            [0, 1, 2, 3, 4] if filt else [0, 1, 2, 3, None])

    def matrices(self, values):
        """(A, b) with the filter (n = 5) at every point (tau_f > 0 required)."""
        return self._matrices(values, True)

    @staticmethod
    def _matrices(v, filt: bool):
        M, D, K = (np.asarray(v[k], float) for k in ("M_d", "D_d", "K_d"))
        Hp, Hd, Hf, HR = (np.asarray(v[k], float) for k in ("K_Hp", "K_Hd", "K_Hf", "K_HR"))
        N = M.shape[0]
        n = 5 if filt else 4
        A = np.zeros((N, n, n))
        b = np.zeros((N, n))
        A[:, 0, 2] = A[:, 1, 3] = 1.0
        A[:, 2, 0] = -K / M
        A[:, 2, 2] = -D / M
        # The hand sees the coupling force unfiltered (Z23 eq. 3).
        A[:, 3, 0] = -Hf * HR
        A[:, 3, 1] = -Hp - Hf * HR
        A[:, 3, 3] = -Hd
        b[:, 2] = K * np.asarray(v["x_Rr"], float) / M
        b[:, 3] = Hp * np.asarray(v["x_Hr"], float)
        if filt:
            tau = np.asarray(v["tau_f"], float)
            A[:, 2, 4] = 1.0 / M
            A[:, 4, 0] = A[:, 4, 1] = -HR / tau
            A[:, 4, 4] = -1.0 / tau
        else:  # F_f = F = -K_HR (x_R + x_H) enters the robot directly
            A[:, 2, 0] -= HR / M
            A[:, 2, 1] = -HR / M
        return A, b

    def derived_state(self, name, group, x, values):
        # Without the filter F_f is F itself.
        HR = np.asarray(values["K_HR"], float)[group.index]
        return -HR * (x[:, 0] + x[:, 1])
