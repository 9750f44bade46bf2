"""Inverse kinematics: round trips within the joint limits, paper 002 Fig. 4 choice, errors."""
import math

import numpy as np
import pytest

from exo_description import ModelError, UnreachableError, load_robot
from exo_description.ik import arm_structure, fig4_elbow, numerical_ik

ROBOTS = ('cable4', 'industrial6', 'rehab4')


@pytest.mark.parametrize('name', ROBOTS)
def test_ik_round_trips_random_reachable_points_within_the_joint_limits(name):
    robot = load_robot(name)
    rng = np.random.default_rng(30)
    n = 15 if name == 'industrial6' else 60
    for q_true in rng.uniform(robot.lower, robot.upper, size=(n, robot.nq)):
        p = robot.end_point(q_true)
        q = robot.inverse_kinematics(p)
        assert robot.within_limits(q)
        np.testing.assert_allclose(robot.end_point(q), p, atol=1e-9, rtol=0)


def test_industrial6_ik_prefers_the_seed_branch():
    robot = load_robot('industrial6')
    q_true = np.array([0.4, 0.6, 0.1, 1.2, -0.6, 0.9])
    q = robot.inverse_kinematics(robot.end_point(q_true) + [0.002, -0.001, 0.0], q_seed=q_true)
    assert np.linalg.norm(q - q_true) < 0.1


@pytest.mark.parametrize('name', ['rehab4', 'cable4'])
def test_arm_ik_puts_shoulder_elbow_wrist_plane_perpendicular_to_the_frontal_plane(name):
    robot = load_robot(name)
    arm = arm_structure(robot)
    assert arm is not None
    rng = np.random.default_rng(31)
    checked = 0
    for q_true in rng.uniform(robot.lower, robot.upper, size=(200, 4)):
        p = robot.end_point(q_true)
        q = robot.inverse_kinematics(p)
        a, w = robot.elbow_point(q) - arm.shoulder, p - arm.shoulder
        fig4 = fig4_elbow(arm, w)
        if not np.allclose(a, fig4, atol=1e-9):
            continue  # Fig. 4 elbow broke a joint limit: the swivel fallback was used
        checked += 1
        normal = np.cross(a, w)
        if np.linalg.norm(normal) > 1e-6:
            # the plane S-A-W contains the anterior direction, so it is perpendicular to the
            # frontal plane (whose normal is the anterior direction)
            assert abs(normal @ robot.anterior) < 1e-9 * np.linalg.norm(normal)
            # of the two elbows in that plane, the lower one
            mirrored = 2 * (a @ w) / (w @ w) * w - a
            assert a @ arm.up <= mirrored @ arm.up + 1e-12
    assert checked > 60


def test_rehab4_ik_of_the_section_4_1_start_point_recovers_the_papers_posture():
    # paper 001's q(0) = (-30, 20, 0, 60) deg happens to be the Fig. 4 posture of its point
    robot = load_robot('rehab4')
    q0 = np.radians([-30, 20, 0, 60])
    q = robot.inverse_kinematics(robot.end_point(q0))
    np.testing.assert_allclose(q, q0, atol=1e-9)
    assert robot.elbow_point(q)[1] < 0  # elbow below the shoulder


@pytest.mark.parametrize('name, p', [
    ('rehab4', (0.0, -0.66, 0.0)),       # beyond l1 + l2 = 0.65 m
    ('rehab4', (0.0, -0.02, 0.0)),       # closer than l1 - l2 allows
    ('rehab4', (0.0, 0.6, 0.1)),         # overhead: beyond 150 deg flexion / 100 deg abduction
    ('cable4', (0.0, 0.0, 0.59)),        # beyond l1 + l2 = 0.58 m
    ('cable4', (0.5, -0.2, 0.0)),        # behind the back: beyond 40 deg of extension
    ('industrial6', (0.0, 0.0, 0.7)),    # beyond the reach 0.6744 m
])
def test_unreachable_points_raise_unreachable_error(name, p):
    robot = load_robot(name)
    with pytest.raises(UnreachableError, match='p='):
        robot.inverse_kinematics(p)


def test_unreachable_error_is_a_model_error():
    assert issubclass(UnreachableError, ModelError)


@pytest.mark.parametrize('name', ROBOTS)
@pytest.mark.parametrize('bad', [(0.1, 0.2), (0.1, math.nan, 0.2), 'abc'])
def test_bad_target_points_raise_model_errors(name, bad):
    with pytest.raises(ModelError, match='^p:'):
        load_robot(name).inverse_kinematics(bad)


def test_numerical_ik_also_solves_the_4dof_arms():
    robot = load_robot('rehab4')
    q_true = np.radians([-60, 100, -20, 45])
    p = robot.end_point(q_true)
    q = numerical_ik(robot, p, q_seed=np.radians([-50, 90, -10, 50]))
    assert robot.within_limits(q)
    np.testing.assert_allclose(robot.end_point(q), p, atol=1e-9)
