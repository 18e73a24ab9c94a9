"""The ``otg`` kind: chatter of J14's event-controlled trajectory generator under a noisy
push, one value per grid point (docs/model.md §2). The automaton itself is
:mod:`hrcmap.sim.otg`; this file is what a sweep needs of it."""

from __future__ import annotations

import math

import numpy as np

from .._errors import InputError
from ..sim.otg import MAX_FORCE, MAX_SEED, OTGParams, _whole, chatter, sine_force
from ._simulator import SimulatorKind, param_specs

__all__ = ["Otg", "SWEEP_PARAMETERS", "SWEEP_OUTPUTS", "evaluate_sweep", "check_sweep_options"]

#: Sweepable per-point parameters: name -> (default, lo, hi, doc).
SWEEP_PARAMETERS: dict[str, tuple[float, float, float, str]] = {
    "f_th": (4.475, 0.0, math.inf, "rise threshold f_th_up on |F| [N] (J14: 4.475 N)"),
    "hysteresis": (0.0, 0.0, math.inf,
                   "hysteresis width f_th_up - f_th_down [N], <= f_th (J14: 0)"),
    # Forces up to MAX_FORCE: beyond it |F| is not representable (as_force_2d).
    "noise": (0.2, 0.0, MAX_FORCE, "std of white force noise per component and sample [N]"),
    "n_seeds": (8.0, 1.0, 1000.0, "noise realisations per point (rounded to an integer)"),
    "eps_r": (0.6, 0.0, math.inf, "rise duration [s] (J14: 0.6 s)"),
    "eps_f": (0.3, 0.0, math.inf, "fall duration [s] (J14: 0.3 s)"),
    "V0": (0.2, 0.0, math.inf, "cruise speed (hrcmap default 0.2)"),
    "amplitude": (10.0, 0.0, MAX_FORCE, "amplitude of the sine push [N] (hrcmap default)"),
    "period": (10.0, 0.0, math.inf, "period of the sine push [s] (hrcmap default)"),
}

#: Outputs of :func:`evaluate_sweep`: name -> (unit, doc).
SWEEP_OUTPUTS: dict[str, tuple[str, str]] = {
    "transitions_clean": ("1", "phase transitions with the noise-free push"),
    "transitions_mean": ("1", "mean phase transitions with noise"),
    "spurious_mean": ("1", "mean spurious mode changes (noisy - clean transitions)"),
    "spurious_max": ("1", "largest spurious count over the seeds"),
    "chatter_fraction": ("1", "share of seeds with a transition count other than clean"),
    "rises_mean": ("1", "mean number of rise starts with noise"),
    "rises_clean": ("1", "rise starts with the noise-free push"),
    "displacement_error_mean": ("m", "mean |final position noisy - clean|"),
}

_SWEEP_OPTIONS = {"duration": 20.0, "tail": 2.0, "dt": 1e-3, "seed": 0, "batch_size": 64}
_MAX_SAMPLES = 10**8  # samples per push; beyond this the force batch does not fit in memory
def check_sweep_options(options: dict, field: str = "simulate") -> None:
    """Check the options of :func:`evaluate_sweep` (names, types, sample count) without
    running anything. **Raises:** InputError naming ``simulate.NAME``."""
    opt = {**_SWEEP_OPTIONS, **options}
    for k in ("duration", "tail", "dt"):
        v = opt[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v) \
                or v < 0 or (v == 0 and k != "tail"):
            sign = "non-negative" if k == "tail" else "positive"
            raise InputError(f"{field}.{k}", f"must be a {sign} finite number, got {v!r}")
    _whole(opt["seed"], f"{field}.seed", 0, MAX_SEED)
    _whole(opt["batch_size"], f"{field}.batch_size", 1)
    n = (opt["duration"] + opt["tail"]) / opt["dt"]
    if n > _MAX_SAMPLES:
        raise InputError(f"{field}.dt", f"(duration + tail) / dt = {n:.3g} samples is more than "
                                        f"{_MAX_SAMPLES:.0e}; choose a larger dt or a shorter run")


def evaluate_sweep(params: dict, options: dict) -> dict:
    """Chatter of the automaton under a noisy sine push, one value per grid point.

    **Arguments:**

    - `params`: every name of :data:`SWEEP_PARAMETERS` -> 1-D float64 array of length N.
      The fall threshold is ``f_th - hysteresis``.
    - `options`: non-swept settings: ``duration`` of the push [s] (20), ``tail`` [s] (2):
      zero force (noise only) after the push, so that the last fall ends inside the
      horizon and a noise-shifted event is not counted as spurious merely because it
      crosses the end of the run; ``dt`` [s] (1e-3), ``seed`` (0), ``batch_size`` (points
      per compiled call, 64; it does not change the numbers).

    **Returns:** every name of :data:`SWEEP_OUTPUTS` -> (N,) float64 array. Deterministic:
    the noise depends only on (seed, seed index), never on N or the batching.
    """
    unknown = set(options) - set(_SWEEP_OPTIONS)
    if unknown:
        raise InputError("options", f"unknown otg sweep option(s) {sorted(unknown)}; "
                                    f"known: {sorted(_SWEEP_OPTIONS)}")
    opt = {**_SWEEP_OPTIONS, **options}
    missing = set(SWEEP_PARAMETERS) - set(params)
    if missing:
        raise InputError("params", f"missing otg sweep parameter(s) {sorted(missing)}")
    P = {k: np.atleast_1d(np.asarray(params[k], dtype=np.float64)) for k in SWEEP_PARAMETERS}
    N = P["f_th"].shape[0]
    for k, v in P.items():
        if v.shape != (N,):
            raise InputError("params", "all parameter arrays must be 1-D of equal length")
        if not np.all(np.isfinite(v)):
            raise InputError(f"model.{k}", "must be finite")
    if np.any(P["hysteresis"] > P["f_th"]):
        raise InputError("model.hysteresis", "the hysteresis width must not exceed f_th "
                                             "(the fall threshold would be negative)")
    if np.any(P["period"] <= 0):
        raise InputError("model.period", "must be > 0")
    dt, duration, tail = float(opt["dt"]), float(opt["duration"]), float(opt["tail"])
    if not (np.isfinite(tail) and tail >= 0):
        raise InputError("options.tail", "must be >= 0")
    t, _ = sine_force(duration + tail, dt)
    pushing = t <= duration + 0.5 * dt
    out = {k: np.empty(N) for k in SWEEP_OUTPUTS}
    bs = min(max(1, int(opt["batch_size"])), N)
    max_seeds = int(np.round(P["n_seeds"]).max())
    for a in range(0, N, bs):
        # Pad the last chunk with copies of its last point: one compiled shape per sweep.
        idx = np.minimum(np.arange(a, a + bs), N - 1)
        Q = {k: v[idx] for k, v in P.items()}
        clean = Q["amplitude"][:, None] * np.sin(2 * np.pi * t[None, :] / Q["period"][:, None])
        clean = clean * pushing[None, :]
        prm = OTGParams(Q["f_th"], Q["f_th"] - Q["hysteresis"], Q["eps_r"], Q["eps_f"], Q["V0"])
        res = chatter(clean, dt, prm, Q["noise"], Q["n_seeds"], seed=int(opt["seed"]),
                      max_seeds=max_seeds)
        m = min(bs, N - a)
        for k in SWEEP_OUTPUTS:
            out[k][a:a + m] = res[k][:m]
    return out


_UNITS = {"f_th": "N", "hysteresis": "N", "noise": "N", "n_seeds": "1", "eps_r": "s",
          "eps_f": "s", "V0": "m/s", "amplitude": "N", "period": "s"}


class Otg(SimulatorKind):
    """J14's trajectory generator under a noisy sine push: how often it chatters."""

    name = "otg"
    description = "J14 event-controlled trajectory generator: chatter under a noisy push"
    PARAMS = param_specs(SWEEP_PARAMETERS, _UNITS,
                         positive=("eps_r", "eps_f", "V0", "period", "n_seeds"),
                         integer=("n_seeds",))
    OUTPUTS = SWEEP_OUTPUTS
    OPTIONS = _SWEEP_OPTIONS
    NONNEGATIVE = ("tail",)
    chunk_size = 64
    check = staticmethod(check_sweep_options)
    evaluate_points = staticmethod(evaluate_sweep)
