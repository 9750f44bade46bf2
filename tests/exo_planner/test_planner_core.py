"""Goal handling of the planner without ROS: methods per goal, and rejected goals."""
import numpy as np
import pytest

from exo_planner.errors import PlannerInputError, UnreachableGoalError
from exo_planner.planner_core import CircleConfig, PlannerConfig, PlannerCore
from exo_planner.plan import PlanStatus
from exo_planner.sndf import SNDF_PEAK_FACTOR
from exo_planner.zd import ZDOptions

exo_description = pytest.importorskip('exo_description')

THETA0 = np.array([1.2 * np.pi / 8, 1.2 * np.pi / 6, 0.0, 1.2 * np.pi / 3, -1.2 * np.pi / 6,
                   1.2 * np.pi / 4])
FAST = ZDOptions(rate_hz=50.0, substeps=2)


@pytest.fixture(scope='module')
def industrial6():
    return exo_description.load_robot('industrial6')


def test_circle_starts_at_the_current_end_point_and_keeps_the_energy(industrial6):
    core = PlannerCore(industrial6, PlannerConfig(zd=FAST, circle=CircleConfig(
        plane='xz', duration_s=3.0)))
    plan = core.plan_circle(THETA0)
    assert plan.status is PlanStatus.OK
    np.testing.assert_allclose(plan.positions[0], THETA0)
    np.testing.assert_allclose(plan.end_points[0], industrial6.end_point(THETA0), atol=1e-12)
    assert plan.metrics['pe_range_j'] < 1e-6
    assert plan.duration_s == pytest.approx(3.0)


def test_automatic_sndf_duration_keeps_the_speed_within_the_scaled_limits(industrial6):
    core = PlannerCore(industrial6, PlannerConfig(method='sndf', zd=FAST, p2p_velocity_scale=0.5,
                                                  min_duration_s=0.1))
    target = THETA0 + np.array([2.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    plan = core.plan_joint(THETA0, target)
    assert np.max(np.abs(plan.velocities)) <= 0.5 * industrial6.velocity_limit[0] + 1e-9
    assert plan.duration_s == pytest.approx(SNDF_PEAK_FACTOR * 2.0 / (0.5 * 2.5))
    np.testing.assert_array_equal(plan.positions[-1], target)


def test_point_goal_follows_a_line_to_the_point(industrial6):
    core = PlannerCore(industrial6, PlannerConfig(method='zd', zd=FAST, duration_s=2.0))
    goal = industrial6.end_point(THETA0) + [0.05, -0.02, 0.03]
    plan = core.plan_point(THETA0, goal)
    assert plan.ok, plan.message
    np.testing.assert_allclose(plan.end_points[-1], goal, atol=1e-6)


def test_poly_nullspace_on_a_rigid_arm_counts_only_the_joint_limits():
    robot = exo_description.load_robot('rehab4')
    q0, qf = np.radians([-30.0, 20.0, 0.0, 60.0]), np.radians([-60.0, 100.0, -20.0, 45.0])
    core = PlannerCore(robot, PlannerConfig(method='poly_nullspace', zd=FAST, duration_s=2.0,
                                            poly_max_evaluations=20))
    plan = core.plan_joint(q0, qf)
    assert plan.ok and plan.metrics['infeasible_samples'] == 0
    np.testing.assert_allclose(plan.positions[[0, -1]], [q0, qf], atol=1e-9)
    np.testing.assert_allclose(plan.velocities[[0, -1]], 0.0, atol=1e-9)
    assert plan.metrics['joint_limit_margin_rad'] >= 0.0


def test_bad_goals_raise_typed_errors_naming_the_problem(industrial6):
    core = PlannerCore(industrial6, PlannerConfig(zd=FAST))
    with pytest.raises(UnreachableGoalError, match='not reachable'):
        core.plan_point(THETA0, [2.0, 2.0, 2.0])
    outside = THETA0.copy()
    outside[3] = industrial6.upper[3] + 0.2
    with pytest.raises(UnreachableGoalError, match=r'goal joint position\[3\]'):
        core.plan_joint(THETA0, outside)
    with pytest.raises(PlannerInputError, match='non-finite'):
        core.plan_joint(THETA0, np.full(6, np.nan))
    with pytest.raises(PlannerInputError, match='from the current end point'):
        core.plan_path(THETA0, [0.0, 1.0], [[1.0, 1.0, 1.0], [1.0, 1.1, 1.0]])
    with pytest.raises(PlannerInputError, match='method'):
        PlannerConfig(method='rrt')
