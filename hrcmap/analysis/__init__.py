"""Analysis: exact stability, the paper's criterion, boundaries, equilibria (design.md 1.2-1.3).

Public API:

- :func:`analyze`: every analysis variable for a batch of points (jit + vmap, float64).
- :func:`analyze_point`: the same for one point, pure (vmappable).
- :func:`char_poly`, :func:`hurwitz`, :func:`spectral_abscissa`: the quartic's pieces.
- :func:`paper_criterion`, :func:`critical_theta`: Z23 eqs. 26-27.
- :func:`equilibrium`: Z23 eqs. 28-30.
"""

from ._stability import (
    ANALYSIS_VARIABLES,
    analyze,
    analyze_point,
    char_poly,
    critical_theta,
    equilibrium,
    hurwitz,
    paper_criterion,
    spectral_abscissa,
    stiffness_damping,
)

__all__ = [
    "ANALYSIS_VARIABLES", "analyze", "analyze_point", "char_poly", "critical_theta",
    "equilibrium", "hurwitz", "paper_criterion", "spectral_abscissa", "stiffness_damping",
]
