"""Models and integrators: the coupled robot-human-environment model (model.md §1).

Public API:

- :class:`CoupledParams`, :class:`SwitchRules`, :data:`PARAMETERS`: parameters as pytrees.
- :func:`coupling_force`, :func:`environment_force`, :func:`accelerations`,
  :func:`system_matrices`, :func:`system_matrices_axes`: the model (sign convention in
  :func:`coupling_force`).
- :func:`mode_of`, :func:`theta_of`: mode labels (model.md §1.1).
- :func:`simulate`: batched fixed-step simulation (exact ZOH or RK4; switching).
- :func:`simulate_axes`: n-axis (1-6) linear/wall simulation with a full coupling matrix.
- :data:`SCENARIOS`: the built-in scenarios (step, Z23 Figs. 6-9).
"""

from ._axes import simulate_axes
from ._coupled import (
    MODE_NAMES,
    accelerations,
    coupling_force,
    environment_force,
    mode_of,
    system_matrices,
    system_matrices_axes,
    theta_of,
)
from ._params import ENVIRONMENTS, PARAMETERS, POLAR, CoupledParams, SwitchRules
from ._scenarios import SCENARIOS, Scenario
from ._simulate import INTEGRATORS, SIM_VARIABLES, TRAJECTORY_VARIABLES, simulate

__all__ = [
    "CoupledParams", "SwitchRules", "PARAMETERS", "POLAR", "ENVIRONMENTS", "MODE_NAMES",
    "coupling_force", "environment_force", "accelerations", "system_matrices",
    "system_matrices_axes", "mode_of", "theta_of", "simulate", "simulate_axes",
    "INTEGRATORS", "SIM_VARIABLES", "TRAJECTORY_VARIABLES", "SCENARIOS", "Scenario",
]
