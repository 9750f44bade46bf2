"""exo_planner: where to go. Pure planning modules (no rclpy) and the `planner` node.

- `paths`: circle / line / waypoint paths r_d(t), rdot_d(t)
- `activations`: ZD activation functions (paper 000, Theorem 3; power-sigmoid typo fixed)
- `zd`: zeroing-dynamics tracking with the potential-energy row (paper 000, Eqs. 5-8),
  joint limits kept by a bounded minimum-norm solve; Cartesian SNDF
- `sndf`: bell-shaped point-to-point (paper 001, Eqs. 47-50)
- `poly_nullspace`: 4th-order polynomial with nullspace parameter k (paper 002, Eqs. 6-10)
- `metrics`: PEVI (paper 000, Eq. 4), tracking error, PE range, joint-limit margin
- `planner_core`: which method serves which goal (what the node calls)
"""
from .activations import ACTIVATIONS, linear, make_activation, power_sigmoid, sinh
from .errors import PlanFailedError, PlannerError, PlannerInputError, UnreachableGoalError
from .metrics import joint_limit_margin, max_tracking_error, pe_range, pevi, tracking_errors
from .paths import CirclePath, LinePath, WaypointPath
from .plan import Plan, PlanStatus
from .poly_nullspace import PolyNullspaceResult, plan_poly_nullspace
from .sndf import sndf_joint, sndf_profile
from .zd import ZDOptions, ZeroingDynamics, bounded_min_norm, min_norm, plan_zd, sndf_cartesian

__all__ = [
    'ACTIVATIONS', 'linear', 'make_activation', 'power_sigmoid', 'sinh',
    'PlanFailedError', 'PlannerError', 'PlannerInputError', 'UnreachableGoalError',
    'joint_limit_margin', 'max_tracking_error', 'pe_range', 'pevi', 'tracking_errors',
    'CirclePath', 'LinePath', 'WaypointPath', 'Plan', 'PlanStatus',
    'PolyNullspaceResult', 'plan_poly_nullspace', 'sndf_joint', 'sndf_profile',
    'ZDOptions', 'ZeroingDynamics', 'bounded_min_norm', 'min_norm', 'plan_zd', 'sndf_cartesian',
]
