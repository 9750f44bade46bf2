"""PD + gravity (paper 002, Eq. 11) and the sampled damping it can use."""
import numpy as np
import pytest
from scipy.linalg import expm

from exo_description import load_robot
from exo_controller.errors import ControllerInputError
from exo_controller.pd_gravity import PdGravity
from exo_controller.safety import sampled_damping


@pytest.fixture(scope='module')
def robot():
    return load_robot('rehab4')


def test_pd_holds_a_set_point_against_gravity_exactly(robot):
    law = PdGravity(robot, [50.0] * 4, [5.0] * 4)
    q = np.deg2rad([-20.0, 40.0, 10.0, 60.0])
    tau = law.step(0.0, q, np.zeros(4), q, np.zeros(4))
    np.testing.assert_allclose(robot.forward_dynamics(q, np.zeros(4), tau), 0.0, atol=1e-9)


def test_printed_form_damps_absolute_velocity(robot):
    q = np.deg2rad([-20.0, 40.0, 10.0, 60.0])
    v, v_d = np.full(4, 0.2), np.full(4, 0.5)
    track = PdGravity(robot, [0.0] * 4, [2.0] * 4).step(0.0, q, v, q, v_d)
    printed = PdGravity(robot, [0.0] * 4, [2.0] * 4, velocity_error=False).step(0.0, q, v, q, v_d)
    g = robot.gravity_torque(q)
    np.testing.assert_allclose(track - g, 2.0 * (v_d - v))
    np.testing.assert_allclose(printed - g, -2.0 * v)


def test_sampled_damping_matches_the_continuous_decay_over_one_period():
    """Held over T, the torque gives the velocity change exp(-M^-1 C T) v of the continuous law."""
    rng = np.random.default_rng(0)
    a = rng.normal(size=(4, 4))
    mass = a @ a.T + np.diag([1e-4, 0.1, 0.5, 1.0])
    c = np.array([2.0, 1.0, 0.5, 3.0])
    v = rng.normal(size=4)
    period = 5e-3
    tau = sampled_damping(mass, c, v, period)
    v_next = v + np.linalg.solve(mass, tau) * period
    np.testing.assert_allclose(v_next, expm(-np.linalg.solve(mass, np.diag(c)) * period) @ v,
                               atol=1e-10)
    np.testing.assert_allclose(sampled_damping(mass, c, v, 1e-9), -c * v, rtol=1e-6, atol=1e-9)


def test_gain_shapes_are_checked(robot):
    with pytest.raises(ControllerInputError, match='kp has 3 values'):
        PdGravity(robot, [1.0, 1.0, 1.0], [1.0] * 4)
    with pytest.raises(ControllerInputError, match='kd='):
        PdGravity(robot, [1.0] * 4, [1.0, -1.0, 1.0, 1.0])
