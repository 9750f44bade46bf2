"""Computed torque (paper 002, Eq. 11) vs PD+gravity on paper 002's cable4 motion (Fig. 8)."""
import numpy as np
import pytest

from cable4_motion import cable4_start, poly4_reference, track
from exo_description import load_robot
from exo_controller.computed_torque import ComputedTorque
from exo_controller.joint_control import load_loop_params
from exo_controller.pd_gravity import PdGravity


@pytest.fixture(scope='module')
def robot():
    return load_robot('cable4')


def test_computed_torque_settles_no_later_than_pd(robot):
    p = load_loop_params('cable4')
    q_i, q_f, q_start = cable4_start(robot)
    ref = poly4_reference(q_i, q_f)
    dt = 1e-3
    pd = PdGravity(robot, p.pd_kp, p.pd_kd, sample_period_s=dt)
    pd_err, pd_settle, pd_peak = track(robot, pd, ref, q_start)
    ct_err, ct_settle, ct_peak = track(robot, ComputedTorque(robot, p.ct_kp, p.ct_kd), ref, q_start)
    for label, err, settle, peak in (('PD+gravity', pd_err, pd_settle, pd_peak),
                                     ('computed torque', ct_err, ct_settle, ct_peak)):
        print(f'{label}: initial error {1e3 * err[0]:.2f} mm, at 0.5/1/2/3/4 s '
              f'{[round(1e3 * float(err[i]), 3) for i in (499, 999, 1999, 2999, 3999)]} mm, '
              f'settled to 1 mm at {settle:.3f} s, peak |tau|/limit {peak:.2f}')
    assert pd_err[0] > 5e-3 and ct_err[0] > 5e-3            # a start error like Fig. 8's
    assert pd_err[-1] < 1e-4 and ct_err[-1] < 1e-4           # both settle
    assert ct_settle <= pd_settle
    assert pd_peak <= 1.0 and ct_peak <= 1.0


def test_computed_torque_is_exact_inverse_dynamics(robot):
    """On the exact model the joint error obeys e_ddot + kd e_dot + kp e = 0."""
    law = ComputedTorque(robot, [100.0] * 4, [20.0] * 4)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.2, 0.8, 4)
        v, q_d, v_d, a_d = (rng.uniform(-1, 1, 4) for _ in range(4))
        a = robot.forward_dynamics(q, v, law.step(0.0, q, v, q_d, v_d, a_d))
        e, e_dot = q - q_d, v - v_d
        np.testing.assert_allclose(a - a_d, -20.0 * e_dot - 100.0 * e, atol=1e-8)


def test_integral_removes_the_steady_error_that_unmodelled_friction_leaves():
    """A constant friction torque the model does not know: the PD part alone leaves an error."""
    from exo_controller.computed_torque import ComputedTorque
    from exo_description import load_robot
    robot = load_robot('rehab4')
    q_d = np.radians([-40.0, 40.0, 10.0, 70.0])
    friction = np.array([0.3, -0.3, 0.3, 0.2])   # [N m] opposing, unknown to the controller

    def settle(ki):
        law = ComputedTorque(robot, kp=[100.0] * 4, kd=[20.0] * 4, ki=[ki] * 4,
                             integral_limit_rad_s=0.5)
        q, v, dt = np.radians([-30.0, 20.0, 0.0, 60.0]), np.zeros(4), 1e-3
        for k in range(6000):
            tau = law.step(k * dt, q, v, q_d)
            a = robot.forward_dynamics(q, v, tau - friction)
            v = v + dt * a
            q = q + dt * v
        return np.abs(q - q_d).max()

    without, with_integral = settle(0.0), settle(300.0)
    print(f'steady error without / with the integral: {without:.2e} / {with_integral:.2e} rad')
    assert without > 1e-3
    assert with_integral < 1e-2 * without


def test_integral_gain_must_keep_the_error_dynamics_stable():
    from exo_controller.computed_torque import ComputedTorque
    from exo_controller.errors import ControllerInputError
    from exo_description import load_robot
    with pytest.raises(ControllerInputError, match='must be < kp \\* kd'):
        ComputedTorque(load_robot('rehab4'), kp=[100.0] * 4, kd=[20.0] * 4, ki=[2500.0] * 4)
