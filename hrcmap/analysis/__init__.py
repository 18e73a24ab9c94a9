"""Analysis: exact stability, the paper's criterion, boundaries, equilibria (model.md §1.2–1.3).

Public API:

- :func:`analyze`: every analysis variable for a batch of points (jit + vmap, float64).
- :func:`analyze_point`: the same for one point, pure (vmappable).
- :func:`char_poly`, :func:`hurwitz`, :func:`spectral_abscissa`: the quartic's pieces.
- :func:`paper_criterion`, :func:`critical_theta`: Z23 eqs. 26-27.
- :func:`equilibrium`: Z23 eqs. 28-30.
- :func:`edge_crossing`: where and how a path leaves the stable region (real root or
  complex pair).

Certificates (model.md §3; re-verified in float64 independently of the solver):

- :func:`certify_points`, :func:`certify_matrices`, :func:`certify_point`: per point.
- :func:`common_lyapunov`, :func:`certify_region`, :func:`certify_robust`,
  :func:`largest_certified_interval`, :func:`largest_certified_box`: one P for a family.
- :func:`mode_iv_limit`: the exact Mode IV stability limit on theta_mod (one value).
- :func:`certify_switching`, :func:`certify_dwell`, :func:`destabilizing_signal`: switching.
- :func:`certify_sampled`, :func:`max_stable_period`, :func:`sampled_matrices`: sampled data.
- :func:`verify_continuous`, :func:`verify_discrete`: the independent re-checks.

Any linear model with 2 <= n <= 12 states (x' = A x + b):

- :func:`linear_analysis`, :func:`linear_analysis_point`, :func:`linear_char_poly`.
- :func:`certify_linear_points`, :func:`certify_linear_box`.
"""

from ._linear import (
    LINEAR_ANALYSIS_VARIABLES,
    linear_analysis,
    linear_analysis_point,
    linear_char_poly,
)
from ._stability import (
    ANALYSIS_VARIABLES,
    analyze,
    analyze_point,
    char_poly,
    critical_theta,
    edge_crossing,
    equilibrium,
    hurwitz,
    paper_criterion,
    spectral_abscissa,
    stiffness_damping,
)

# The certificate modules import cvxpy and scipy (about 0.3 s): loaded on first use, so
# that an analysis-only sweep does not pay for them (PEP 562).
_LAZY = {
    **dict.fromkeys((
        "CERTIFIED", "CERTIFIED_SCALED", "NOT_CERTIFIED", "SOLVER_FAILED", "Certificate",
        "arc_cover", "certify_matrices", "certify_point", "certify_points", "certify_region",
        "certify_robust", "common_lyapunov", "largest_certified_box",
        "largest_certified_interval", "mode_iv_limit", "verify_continuous", "verify_discrete",
    ), "_lmi"),
    **dict.fromkeys(("certify_sampled", "max_stable_period", "sampled_matrices"), "_lmi_sampled"),
    **dict.fromkeys(("certify_dwell", "certify_switching", "destabilizing_signal"), "_lmi_switch"),
    **dict.fromkeys(("certify_linear_box", "certify_linear_points"), "_linear_lmi"),
}

__all__ = [
    "CERTIFIED", "CERTIFIED_SCALED", "NOT_CERTIFIED", "SOLVER_FAILED", "Certificate", "arc_cover",
    "certify_matrices", "certify_point", "certify_points", "certify_region", "certify_robust",
    "common_lyapunov", "largest_certified_box", "largest_certified_interval", "mode_iv_limit",
    "verify_continuous", "verify_discrete", "certify_sampled", "max_stable_period",
    "sampled_matrices", "certify_dwell", "certify_switching", "destabilizing_signal",
    "ANALYSIS_VARIABLES", "analyze", "analyze_point", "char_poly", "critical_theta",
    "edge_crossing", "equilibrium", "hurwitz", "paper_criterion", "spectral_abscissa",
    "stiffness_damping",
    "LINEAR_ANALYSIS_VARIABLES", "linear_analysis", "linear_analysis_point",
    "linear_char_poly", "certify_linear_box", "certify_linear_points",
]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f"{__name__}.{_LAZY[name]}"), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
