"""Why bringup plans cable4's point goals with poly_nullspace (exo_description.launching's
PLANNER_METHODS): from the arm's resting pose (the sim's default start, elbow nearly straight)
to paper 002's x_f, the ZD straight line runs at the velocity limits and the arm cannot follow
it through its cables, while the polynomial plan is followed. Both run through the suite's own
controller, allocator and sim in the offline closed loop (tests/closed_loop.py), with cable4's
default gains and bridge rate, so the figures are those of `ros2 launch ... robot:=cable4`."""
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests'))

import closed_loop as cl  # noqa: E402
from exo_description import load_robot  # noqa: E402
from exo_description.launching import planner_method  # noqa: E402
from exo_hardware.sim import SimConfig  # noqa: E402
from exo_planner.planner_core import PlannerConfig, PlannerCore  # noqa: E402
from exo_planner.zd import ZDOptions  # noqa: E402

REST_Q = (0.0, 0.0, 0.0, 0.1)      # hardware_bridge_cable4.yaml initial_positions


def _closed_loop(method: str) -> dict:
    robot = load_robot('cable4')
    plan = PlannerCore(robot, PlannerConfig(method=method, zd=ZDOptions(rate_hz=100.0))) \
        .plan_point(np.asarray(REST_Q), np.asarray(cl.X_F_002))
    arrays = (plan.times_s, plan.positions, plan.velocities, plan.accelerations)
    scenario = cl.Scenario(f'cable4_{method}', 'cable4', REST_Q, plan.times_s[-1] + 0.5,
                           overrides={'law': 'computed_torque'},
                           plan=lambda r, q0: arrays, sim=SimConfig(damping=0.5, coulomb=0.1),
                           allocator='min_norm', bridge_hz=100.0)
    return cl.run(scenario).figures


def test_bringup_plans_cable4_point_goals_with_the_polynomial():
    assert planner_method('cable4', '') == 'poly_nullspace'
    assert planner_method('cable4', 'zd') == 'zd'
    assert planner_method('rehab4', '') == ''          # the planner's own default


@pytest.mark.parametrize('method', ['zd', 'poly_nullspace'])
def test_cable4_from_rest_to_x_f(method):
    figures = _closed_loop(method)
    if method == 'poly_nullspace':
        assert figures['max_velocity_ratio'] < 0.5, figures
        assert figures['tracking_error_max_mm'] < 40.0, figures
    else:
        # the reason for PLANNER_METHODS: at the velocity limits, far off the line
        assert figures['max_velocity_ratio'] > 0.8, figures
        assert figures['tracking_error_max_mm'] > 80.0, figures
