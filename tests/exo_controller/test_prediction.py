"""StatePredictor: its per-joint float integration is the vector semi-implicit Euler, bitwise."""
import math

import numpy as np
import pinocchio as pin
import pytest

from exo_description import load_robot
from exo_controller.prediction import StatePredictor


def vector_integrate(p: StatePredictor, q, v, t, horizon, command_delay_s, bias=None):
    """The vector form of `StatePredictor._integrate` (numpy on whole joint vectors)."""
    n_steps = max(1, int(math.ceil(horizon / p.step_s - 1e-9)))
    h = horizon / n_steps
    q, v = np.array(q, dtype=float), np.array(v, dtype=float)
    if p._friction:
        m_eff = 1.0 / np.diag(pin.computeMinverse(p.model, p.model.createData(), q))
        visc = 1.0 / (1.0 + h * p.viscous / m_eff)
        dv = h * p.coulomb / m_eff
    for _ in range(n_steps):
        a = pin.aba(p.model, p.model.createData(), q, v, p._torque_at(t + 0.5 * h, command_delay_s))
        if bias is not None:
            a = a + bias
        v = v + h * a
        if p._friction:
            v = v * visc
            v = v - np.minimum(np.maximum(v, -dv), dv)
        q = q + h * v
        t += h
        inside = np.minimum(np.maximum(q, p.lower), p.upper)
        if inside.tobytes() != q.tobytes():
            lo, hi = q < p.lower, q > p.upper
            q = inside
            v = np.where(lo, np.maximum(v, 0.0), np.where(hi, np.minimum(v, 0.0), v))
    return q, v


@pytest.mark.parametrize('robot_name', ['rehab4', 'industrial6'])
@pytest.mark.parametrize('viscous, coulomb', [(0.0, 0.0), (0.5, 0.1), (0.0, 0.4)])
def test_prediction_is_the_vector_euler_bit_for_bit(robot_name, viscous, coulomb):
    robot = load_robot(robot_name)
    n = robot.nq
    rng = np.random.default_rng(4)
    p = StatePredictor(robot, viscous_friction=viscous, coulomb_friction=coulomb)
    for i in range(40):
        p.record(0.005 * i, rng.uniform(-8.0, 8.0, n))
    p.bias = rng.uniform(-2.0, 2.0, n)
    hit_stop = 0
    for _ in range(150):
        # some states start outside the limits or move fast into them: the hard stops act
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(-0.03, 1.03, n)
        v = rng.uniform(-6.0, 6.0, n) * (rng.uniform() < 0.8)
        horizon = rng.uniform(1e-4, 0.03)
        q_new, v_new, used = p.predict(q, v, 0.1, 0.1 + horizon, 0.004)
        q_ref, v_ref = vector_integrate(p, q, v, 0.1, used, 0.004, p.bias)
        assert used == pytest.approx(horizon, abs=1e-15)
        assert q_new.tobytes() == q_ref.tobytes() and v_new.tobytes() == v_ref.tobytes()
        hit_stop += bool(np.any(q_new == robot.lower) or np.any(q_new == robot.upper))
    assert hit_stop > 5


def test_prediction_returns_fresh_arrays_and_leaves_its_inputs():
    robot = load_robot('rehab4')
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    p.record(0.0, np.ones(4))
    q, v = (robot.lower + robot.upper) / 2, np.full(4, 0.3)
    q0, v0 = q.copy(), v.copy()
    q1, v1, _ = p.predict(q, v, 0.0, 0.01, 0.0)
    q2, v2, _ = p.predict(q, v, 0.0, 0.01, 0.0)
    assert np.array_equal(q, q0) and np.array_equal(v, v0)
    assert q1 is not q2 and np.array_equal(q1, q2) and np.array_equal(v1, v2)
    q1[:] = 0.0
    assert not np.array_equal(q1, q2)


def test_a_non_finite_prediction_stays_non_finite():
    """A NaN velocity must not be turned into a sticking zero by the Coulomb branch."""
    robot = load_robot('rehab4')
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    p.record(0.0, np.ones(4))
    q, v, _ = p.predict((robot.lower + robot.upper) / 2, [np.nan, 0.0, 0.0, 0.0], 0.0, 0.01, 0.0)
    assert np.isnan(v).any() and np.isnan(q).any()


def test_the_bias_update_is_the_vector_form_bit_for_bit():
    robot = load_robot('rehab4')
    rng = np.random.default_rng(9)
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1, max_bias_rad_s2=3.0)
    for i in range(40):
        p.record(0.005 * i, rng.uniform(-8.0, 8.0, 4))
    clipped = 0
    for k in range(60):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.1, 0.9, 4)
        v = rng.uniform(-3.0, 3.0, 4)
        stamp = 0.05 + 0.005 * k
        last, bias = p._last, p.bias.copy()
        p.observe(q, v, stamp, 0.004)
        if last is None:
            continue
        dt = stamp - last[2]
        _, v_pred = vector_integrate(p, last[0], last[1], last[2], dt, 0.004)
        alpha = dt / (dt + p.bias_time_constant_s)
        expected = np.clip(bias + alpha * ((v - v_pred) / dt - bias), -3.0, 3.0)
        assert p.bias.tobytes() == expected.tobytes()
        clipped += int(np.sum(np.abs(expected) == 3.0))
    assert clipped > 0
