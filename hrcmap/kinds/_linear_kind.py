"""The shared part of kinds whose model is linear, x' = A(p) x + b(p) (n = 2 ... 12 states):
the n-state analysis (:func:`hrcmap.analysis.linear_analysis`), per-point certificates,
and simulation with the exact (ZOH) integrator or RK4 (:func:`hrcmap.sim.simulate_linear`)
(docs/model.md §7).

A subclass says which states it has and gives the matrices at a batch of points; points
may fall into groups with different state counts (the admittance controller with and
without its force filter), each embedded back into the kind's declared states.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, ClassVar

import numpy as np

from .._errors import InputError, suggest, toml_key
from .base import Kind, Output

__all__ = ["LinearKind", "Group"]

#: Keys of a linear kind's ``[simulate]`` table and their defaults.
SIM_DEFAULTS = {"duration": 5.0, "dt": 1e-3, "integrator": "auto"}
_INTEGRATORS = ("auto", "exact", "rk4")


class Group:
    """Points of one state count: their indices, A (m, n, n), b (m, n), x0 (m, n), and the
    column of each of the kind's declared states in this group's state (None: derived by
    :meth:`LinearKind.derived_state`)."""

    def __init__(self, index, A, b, x0, columns):
        self.index, self.A, self.b, self.x0, self.columns = index, A, b, x0, columns


class LinearKind(Kind):
    """Base of the linear kinds (module docstring)."""

    capabilities = frozenset({"linear", "certificates", "simulation", "exact_integrator"})
    chunk_size = 1 << 16
    #: The state names, in order (a subclass or its bound instance sets them).
    state_names: ClassVar[tuple[str, ...]] = ()

    # -------------------------------------------------------------- to be provided

    def states(self, cfg=None) -> tuple[str, ...]:
        """The declared states, in order."""
        return tuple(self.state_names)

    def groups(self, values: dict[str, np.ndarray], cfg) -> Iterator[Group]:
        """The points as groups of one state count (default: one group, all states)."""
        A, b = self.matrices(values)
        n = len(self.states(cfg))
        N = A.shape[0]
        yield Group(np.arange(N), A, b, np.broadcast_to(self.x0(values, cfg), (N, n)),
                    list(range(n)))

    def matrices(self, values: dict[str, np.ndarray]):
        """(A (N, n, n), b (N, n)) as float64 numpy arrays at the points `values`."""
        raise NotImplementedError

    def x0(self, values: dict[str, np.ndarray], cfg) -> np.ndarray:
        """Initial state(s) of a simulation, (n,) or (N, n); default the origin."""
        return np.zeros(len(self.states(cfg)))

    def derived_state(self, name: str, group: Group, x: np.ndarray,
                      values: dict[str, np.ndarray]) -> np.ndarray:
        """A declared state that `group` does not carry, from its state `x` (m, n_g)."""
        raise NotImplementedError

    def multi_affine(self, names) -> bool:
        """Whether A is affine in each of the parameters `names` separately (then the
        vertices of a box of them prove a certificate for the whole box)."""
        return False

    # -------------------------------------------------------------- the protocol

    def options(self, sim: Any) -> dict | None:
        if sim is None:
            return None
        if not isinstance(sim, dict):
            raise InputError("simulate", "must be a table")
        for k in sim:
            if k not in SIM_DEFAULTS:
                raise InputError(f"simulate.{toml_key(k)}", f"unknown key for kind "
                                 f"'{self.name}'" + suggest(k, SIM_DEFAULTS)
                                 + f"; keys: {', '.join(SIM_DEFAULTS)}")
        out = {**SIM_DEFAULTS, **sim}
        from ..sim._simulate import step_count

        for k in ("duration", "dt"):
            v = out[k]
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                    or v <= 0:
                raise InputError(f"simulate.{k}", f"must be a positive finite number, got {v!r}")
            out[k] = float(v)
        step_count(out["duration"], out["dt"])
        if out["integrator"] not in _INTEGRATORS:
            raise InputError("simulate.integrator", f"unknown integrator {out['integrator']!r}"
                             f"; choose one of {', '.join(_INTEGRATORS)}")
        return out

    def outputs(self, cfg) -> dict[str, Output]:
        states = self.states(cfg)
        out = {
            "stable": Output("bool", "", "exact verdict: every eigenvalue of A has Re < 0 "
                                         "(Routh-Hurwitz on the characteristic polynomial)"),
            "marginal": Output("bool", "", "on the stability boundary to tolerance: a zero "
                                           "eigenvalue or an imaginary pair"),
            "spectral_abscissa": Output("float64", "1/s", "max Re(lambda) of A"),
            "boundary": Output("int8", "", "0 stable; how it is unstable: 1 a real root "
                                           "through zero (det(-A) <= 0), 2 a complex pair "
                                           "(det(-A) > 0); -1 undefined (non-finite A)"),
            "damping_ratio": Output("float64", "", "-Re/|lambda| of the dominant eigenvalue "
                                                   "(1 for a real negative one)"),
            "eq_exists": Output("bool", "", "a stable equilibrium exists"),
        }
        for s in states:
            out[f"{s}_eq"] = Output("float64", "", f"equilibrium of {s} (A x + b = 0; NaN: "
                                                   "none or unstable)")
        if cfg is not None and cfg.simulate is not None:
            for s in states:
                out[f"{s}_final"] = Output("float64", "", f"{s} at t = duration (NaN if "
                                                          "diverged)")
                out[f"{s}_peak"] = Output("float64", "", f"largest |{s}| over the run")
            out["diverged"] = Output("bool", "", "a state left the bound or became "
                                                 "non-finite")
            out["t_diverged"] = Output("float64", "s", "time divergence was detected (NaN "
                                                       "if never)")
        return out

    def evaluate(self, swept: dict[str, np.ndarray], cfg) -> dict[str, np.ndarray]:
        from ..analysis import linear_analysis

        values = self.point_values(cfg, swept)
        N = len(next(iter(values.values())))
        names = self.outputs(cfg)
        out = {k: np.full(N, False if o.dtype == "bool" else -1 if o.dtype == "int8"
                          else np.nan, dtype=o.dtype) for k, o in names.items()}
        states = self.states(cfg)
        for g in self.groups(values, cfg):
            res = linear_analysis(g.A, g.b)
            idx = g.index
            for k in ("stable", "marginal", "spectral_abscissa", "damping_ratio",
                      "eq_exists"):
                out[k][idx] = res[k]
            out["boundary"][idx] = res["crossing"]
            eq = self._embed(g, res["x_eq"], values, states)
            for j, s in enumerate(states):
                out[f"{s}_eq"][idx] = eq[:, j]
            if cfg.simulate is not None:
                from ..sim._linear import simulate_linear

                sim = simulate_linear(g.A, g.b, g.x0, duration=cfg.simulate["duration"],
                                      dt=cfg.simulate["dt"],
                                      integrator=cfg.simulate["integrator"])
                fin = self._embed(g, sim["final"], values, states)
                peak = self._embed(g, sim["peak"], values, states, peak=True)
                for j, s in enumerate(states):
                    out[f"{s}_final"][idx] = fin[:, j]
                    out[f"{s}_peak"][idx] = peak[:, j]
                out["diverged"][idx] = sim["diverged"]
                out["t_diverged"][idx] = sim["t_diverged"]
        return out

    def _embed(self, g: Group, x: np.ndarray, values, states, peak: bool = False):
        full = np.full((x.shape[0], len(states)), np.nan)
        for j, col in enumerate(g.columns):
            if col is not None:
                full[:, j] = x[:, col]
            elif not peak:  # a derived state has no per-state peak in this group
                full[:, j] = self.derived_state(states[j], g, x, values)
        return full

    def certify(self, values: dict[str, np.ndarray], cfg, periods=None,
                law: str = "acceleration") -> dict[str, np.ndarray]:
        """Per-point Lyapunov certificates: ``certified``, ``decay_rate``."""
        self.require("certificates", "RUN_DIR")
        if periods is not None:
            self.require("sampled_certificates", "--periods")
        from ..analysis import certify_linear_points

        N = len(next(iter(values.values())))
        out = {"certified": np.zeros(N, bool), "decay_rate": np.full(N, np.nan)}
        for g in self.groups(values, cfg):
            res = certify_linear_points(g.A)
            out["certified"][g.index] = res["certified"]
            out["decay_rate"][g.index] = res["decay_rate"]
        return out
