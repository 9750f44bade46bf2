"""StatePredictor: its per-joint float integration is the vector semi-implicit Euler with the
model terms per segment, bitwise; and it stays close to the one-ABA-per-substep integrator it
replaced (`aba_integrate`, the oracle), both measured against the arm's fine-step motion."""
import math

import numpy as np
import pinocchio as pin
import pytest

from exo_description import load_robot
from exo_controller.prediction import StatePredictor


def _torque_indices(p: StatePredictor, t, h, n_steps, command_delay_s):
    """Per substep, the index of the command acting at its middle (the predictor's rule)."""
    t_act = t + 0.5 * h - command_delay_s
    return [max(int(np.searchsorted(p._sent, t_act + k * h, side='right')) - 1, 0)
            for k in range(n_steps)]


def _stops(p, q, v):
    inside = np.minimum(np.maximum(q, p.lower), p.upper)
    if inside.tobytes() != q.tobytes():
        lo, hi = q < p.lower, q > p.upper
        q = inside
        v = np.where(lo, np.maximum(v, 0.0), np.where(hi, np.minimum(v, 0.0), v))
    return q, v


def vector_integrate(p: StatePredictor, q, v, t, horizon, command_delay_s, bias=None):
    """The vector form of `StatePredictor._integrate` (numpy on whole joint vectors): M^-1 and
    h = C v + g evaluated at the start of every `MODEL_SUBSTEPS` substeps, the acceleration
    M^-1 tau + (-M^-1 h + bias)."""
    n_steps = max(1, int(math.ceil(horizon / p.step_s - 1e-9)))
    h = horizon / n_steps
    q, v = np.array(q, dtype=float), np.array(v, dtype=float)
    index = _torque_indices(p, t, h, n_steps, command_delay_s)
    for k in range(n_steps):
        if k % p.MODEL_SUBSTEPS == 0:
            data = p.model.createData()
            minv = pin.computeMinverse(p.model, data, q)
            free = -minv.dot(pin.nonLinearEffects(p.model, data, q, v))
            if bias is not None:
                free = free + bias
            visc = 1.0 / (1.0 + h * p.viscous * np.diag(minv))
            dv = h * p.coulomb * np.diag(minv)
        a = minv.dot(p._tau[index[k]]) + free
        v = v + h * a
        if p._friction:
            v = v * visc
            v = v - np.minimum(np.maximum(v, -dv), dv)
        q = q + h * v
        q, v = _stops(p, q, v)
    return q, v


def aba_integrate(p: StatePredictor, q, v, t, horizon, command_delay_s, bias=None,
                  step_s=None):
    """The integrator StatePredictor had before (one pinocchio ABA per substep, the friction
    with the start state's effective inertia), kept as the oracle; `step_s` overrides the
    substep (a fine one gives the arm's own motion under this friction model)."""
    step_s = p.step_s if step_s is None else step_s
    n_steps = max(1, int(math.ceil(horizon / step_s - 1e-9)))
    h = horizon / n_steps
    q, v = np.array(q, dtype=float), np.array(v, dtype=float)
    data = p.model.createData()
    m_eff = 1.0 / np.diag(pin.computeMinverse(p.model, data, q))
    visc = 1.0 / (1.0 + h * p.viscous / m_eff)
    dv = h * p.coulomb / m_eff
    index = _torque_indices(p, t, h, n_steps, command_delay_s)
    for k in range(n_steps):
        a = pin.aba(p.model, data, q, v, p._tau[index[k]])
        if bias is not None:
            a = a + bias
        v = v + h * a
        if p._friction:
            v = v * visc
            v = v - np.minimum(np.maximum(v, -dv), dv)
        q = q + h * v
        q, v = _stops(p, q, v)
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
        horizon = rng.uniform(1e-4, 0.06)       # up to 6 model segments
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
    """Without a prediction from the previous measurement, `observe` integrates it with the bias
    (the vector form) and moves the bias by alpha (v - v_pred) / dt."""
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
        _, v_pred = vector_integrate(p, last[0], last[1], last[2], dt, 0.004, bias)
        alpha = dt / (dt + p.bias_time_constant_s)
        expected = np.clip(bias + alpha * ((v - v_pred) / dt), -3.0, 3.0)
        assert p.bias.tobytes() == expected.tobytes()
        clipped += int(np.sum(np.abs(expected) == 3.0))
    assert clipped > 0


def test_observe_reads_the_previous_prediction_between_its_substeps():
    """After a prediction from the previous measurement that reaches this one, v_pred is that
    prediction's velocity, linear between its substep ends (the vector form to each end), and
    nothing is integrated; a measurement beyond its horizon is integrated."""
    robot = load_robot('rehab4')
    rng = np.random.default_rng(21)
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    for i in range(40):
        p.record(0.005 * i - 0.1, rng.uniform(-8.0, 8.0, 4))
    p.bias = rng.uniform(-1.0, 1.0, 4)
    calls = []
    euler = p._euler
    p._euler = lambda *args: calls.append(1) or euler(*args)
    read = 0
    for k in range(200):
        q0 = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.1, 0.9, 4)
        v0 = rng.uniform(-2.0, 2.0, 4)
        stamp0, horizon = 0.1 * k, rng.uniform(0.002, 0.03)
        p.reset()
        for i in range(40):
            p.record(stamp0 + 0.005 * i - 0.15, rng.uniform(-8.0, 8.0, 4))
        bias = p.bias = rng.uniform(-1.0, 1.0, 4)
        p.observe(q0, v0, stamp0, 0.005)
        p.predict(q0, v0, stamp0, stamp0 + horizon, 0.005)
        dt = rng.uniform(0.0005, 1.3 * horizon)
        q1, v1 = q0 + 0.01, v0 + rng.uniform(-0.1, 0.1, 4)
        calls.clear()
        p.observe(q1, v1, stamp0 + dt, 0.005)
        dt = (stamp0 + dt) - stamp0
        if dt > horizon:
            assert calls == [1]
            continue
        assert calls == []
        read += 1
        n_steps = max(1, int(math.ceil(horizon / p.step_s - 1e-9)))
        h = horizon / n_steps
        x = dt / h
        j = min(int(x), n_steps - 1)
        v_lo = v0 if j == 0 else vector_integrate(p, q0, v0, stamp0, j * h, 0.005, bias)[1]
        v_hi = vector_integrate(p, q0, v0, stamp0, (j + 1) * h, 0.005, bias)[1]
        v_pred = v_lo + (x - j) * (v_hi - v_lo)
        alpha = dt / (dt + p.bias_time_constant_s)
        expected = np.clip(bias + alpha * ((v1 - v_pred) / dt), -10.0, 10.0)
        assert np.allclose(p.bias, expected, rtol=0.0, atol=1e-9)
    assert read > 100


def old_rule_observe(p: StatePredictor, q, v, stamp_s, command_delay_s):
    """`observe` as it was (kept as the oracle): the previous measurement integrated again
    without the bias, b += alpha ((v - v_pred) / dt - b)."""
    v_list = np.asarray(v, dtype=float).tolist()
    last, p._last = p._last, (np.asarray(q, dtype=float).tolist(), v_list, float(stamp_s))
    if last is None or not len(p._tau):
        return
    dt = stamp_s - last[2]
    if not 0.0 < dt <= p.max_horizon_s:
        return
    v_pred = p._integrate(last[0], last[1], last[2], dt, command_delay_s, lists=True)[1]
    alpha = dt / (dt + p.bias_time_constant_s)
    limit = p.max_bias_rad_s2
    p.bias = np.array([min(max(b + alpha * ((v_i - p_i) / dt - b), -limit), limit)
                       for b, v_i, p_i in zip(p.bias.tolist(), v_list, v_pred)])


def test_the_bias_follows_the_old_rule_closely_on_a_moving_arm():
    """On a measured motion (a fine-step arm tracking a sine in its joint ranges with a payload
    and a Coulomb friction the model lacks or has otherwise, 200 Hz states 3 ms old, 5 ms command
    delay) the bias read off the previous prediction stays close to the old rule's (the window
    re-integrated without the bias): within 1 rad/s^2 (the biases themselves span +-10), 0.2 in
    the median."""
    robot = load_robot('rehab4')
    rng = np.random.default_rng(5)
    new = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    old = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    data = robot.model.createData()
    mid, amp = (robot.lower + robot.upper) / 2, 0.3 * (robot.upper - robot.lower)
    q, v = mid.copy(), np.zeros(4)
    payload = np.array([1.5, -1.0, 0.5, 2.0])      # [rad/s^2]
    period, delay, age, fine = 0.005, 0.005, 0.003, 50
    diffs, pending = [], []
    for k in range(600):
        t = k * period
        for p, observe in ((new, StatePredictor.observe), (old, old_rule_observe)):
            observe(p, q, v, t - age, delay)
            p.predict(q, v, t - age, t + delay, delay)
        diffs.append(np.abs(new.bias - old.bias).max())
        phase = 2.0 * t + np.arange(4)
        a_d = -4.0 * amp * np.sin(phase) + 100.0 * (mid + amp * np.sin(phase) - q) \
            + 20.0 * (2.0 * amp * np.cos(phase) - v)
        tau = pin.rnea(robot.model, data, q, v, a_d) + rng.normal(0.0, 0.2, 4)
        for p in (new, old):
            p.record(t, tau)
        pending.append((t + delay, tau))
        for j in range(fine):       # the arm until the next state
            acting = [c[1] for c in pending if c[0] <= t + (j + 0.5) * period / fine]
            tau_now = acting[-1] if acting else np.zeros(4)
            a = pin.aba(robot.model, data, q, v, tau_now - 0.5 * v - 0.1 * np.sign(v)) + payload
            v = v + (period / fine) * a
            q = q + (period / fine) * v
        assert np.all(q > robot.lower) and np.all(q < robot.upper)
    assert max(diffs[100:]) <= 1.0 and np.median(diffs[100:]) <= 0.2
    assert np.abs(new.bias).max() > 0.5


# (robot, horizon [s]) -> (max |q - q_ABA| [rad], max |v - v_ABA| [rad/s]) over the states of
# `test_prediction_stays_close_to_the_aba_integrator`: about 2x the largest seen over its 300
# states (joint speeds up to the velocity limits, the commands of +-30 rad/s^2 motions); the
# medians are 20x to 40x smaller (e.g. rehab4, 10 ms: 6e-5 rad, 1.3e-2 rad/s)
ABA_TOLERANCE = {
    ('rehab4', 0.005): (2e-4, 0.07), ('rehab4', 0.01): (2e-3, 0.5),
    ('rehab4', 0.02): (6e-3, 0.6), ('rehab4', 0.06): (0.1, 5.0), ('rehab4', 0.1): (0.4, 20.0),
    ('industrial6', 0.005): (2.5e-4, 0.1), ('industrial6', 0.01): (2e-3, 0.5),
    ('industrial6', 0.02): (6e-3, 0.4), ('industrial6', 0.06): (0.07, 4.0),
    ('industrial6', 0.1): (0.4, 11.0),
}
# median error against the fine-step motion, (q, v): at most this many times the ABA form's
# (plus a floor): alike up to 20 ms; beyond, the terms held over 10 ms segments cost more
MEDIAN_RATIO = {0.005: (1.5, 4.5), 0.01: (1.5, 4.5), 0.02: (1.5, 4.5), 0.06: (5.0, 8.0),
                0.1: (5.0, 8.0)}


def _motion_states(robot, p, rng, count):
    """States within the joint ranges at speeds up to the velocity limits, each with a
    command history of the torques of a +-30 rad/s^2 motion from that state."""
    n = robot.nq
    data = robot.model.createData()
    for _ in range(count):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.1, 0.9, n)
        v = rng.uniform(-1.0, 1.0, n) * robot.velocity_limit
        p.reset()
        for i in range(60):
            p.record(0.005 * i - 0.2, pin.rnea(robot.model, data, q, v, rng.uniform(-30, 30, n)))
        yield q, v


@pytest.mark.parametrize('robot_name', ['rehab4', 'industrial6'])
@pytest.mark.parametrize('horizon', [0.005, 0.01, 0.02, 0.06, 0.1])
def test_prediction_stays_close_to_the_aba_integrator(robot_name, horizon):
    """The model terms per 10 ms segment against one ABA per substep: the difference stays
    within ABA_TOLERANCE, and the median error against the arm's fine-step (0.1 ms) motion
    within MEDIAN_RATIO of the ABA form's (itself a 2.5 ms Euler)."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(11)
    p = StatePredictor(robot, max_horizon_s=1.0, viscous_friction=0.5, coulomb_friction=0.1)
    tol_q, tol_v = ABA_TOLERANCE[(robot_name, horizon)]
    err = {'new': [], 'aba': []}
    for q, v in _motion_states(robot, p, rng, 300):
        q_new, v_new, _ = p.predict(q, v, 0.0, horizon, 0.005)
        q_aba, v_aba = aba_integrate(p, q, v, 0.0, horizon, 0.005, p.bias)
        q_true, v_true = aba_integrate(p, q, v, 0.0, horizon, 0.005, p.bias, step_s=1e-4)
        assert np.all(np.isfinite(q_new)) and np.all(np.isfinite(v_new))
        assert np.abs(q_new - q_aba).max() <= tol_q
        assert np.abs(v_new - v_aba).max() <= tol_v
        err['new'].append((np.abs(q_new - q_true).max(), np.abs(v_new - v_true).max()))
        err['aba'].append((np.abs(q_aba - q_true).max(), np.abs(v_aba - v_true).max()))
    med = {k: np.median(np.array(e), axis=0) for k, e in err.items()}
    ratio_q, ratio_v = MEDIAN_RATIO[horizon]
    assert med['new'][0] <= ratio_q * med['aba'][0] + 1e-5
    assert med['new'][1] <= ratio_v * med['aba'][1] + 1e-3


@pytest.mark.parametrize('robot_name', ['rehab4', 'industrial6'])
def test_one_substep_is_the_aba_step(robot_name):
    """Within the first substep the model terms are exact: the same step as ABA's to rounding."""
    robot = load_robot(robot_name)
    rng = np.random.default_rng(12)
    p = StatePredictor(robot, max_horizon_s=1.0, viscous_friction=0.5, coulomb_friction=0.1)
    for q, v in _motion_states(robot, p, rng, 200):
        horizon = rng.uniform(1e-4, p.step_s)
        q_new, v_new, _ = p.predict(q, v, 0.0, horizon, 0.005)
        q_aba, v_aba = aba_integrate(p, q, v, 0.0, horizon, 0.005)
        assert np.allclose(q_new, q_aba, rtol=0.0, atol=1e-12)
        assert np.allclose(v_new, v_aba, rtol=1e-9, atol=1e-9)


def test_observe_reuses_the_model_terms_of_the_previous_prediction(monkeypatch):
    """One model evaluation per cycle: `observe` starts where the last `predict` did."""
    robot = load_robot('rehab4')
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.1)
    calls = []
    evaluate = p._evaluate
    monkeypatch.setattr(p, '_evaluate', lambda q, v: calls.append(1) or evaluate(q, v))
    rng = np.random.default_rng(13)
    for k in range(20):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.2, 0.8, 4)
        v = rng.uniform(-1.0, 1.0, 4)
        stamp, now = 0.005 * k, 0.005 * k + 0.003
        p.observe(q, v, stamp, 0.005)
        p.predict(q, v, stamp, now + 0.005, 0.005)
        p.record(now, rng.uniform(-5.0, 5.0, 4))
    assert len(calls) == 20


def test_the_history_keeps_the_last_commands_in_order():
    """The command buffers compact when full: the kept commands are always the last `history`
    ones, oldest first; a command sent before the last one starts a new history."""
    robot = load_robot('rehab4')
    p = StatePredictor(robot, history=8)
    sent = []
    for i in range(37):
        p.record(0.005 * i, np.full(4, float(i)))
        sent.append(0.005 * i)
        assert p._sent.tolist() == sent[-8:]
        assert p._tau[:, 0].tolist() == [float(round(s / 0.005)) for s in sent[-8:]]
    p.record(0.01, np.ones(4))
    assert p._sent.tolist() == [0.01] and p._tau.tolist() == [[1.0] * 4]
    with pytest.raises(Exception, match='history'):
        StatePredictor(robot, history=0)


def test_the_compiled_kernels_are_their_python_source():
    """The compiled substeps (with a pending bias update) give the bits of their own source run
    by the interpreter (numba's py_func), on states that engage the friction and the stops."""
    from exo_controller import prediction
    robot = load_robot('rehab4')
    rng = np.random.default_rng(17)
    p = StatePredictor(robot, viscous_friction=0.5, coulomb_friction=0.2)
    for i in range(30):
        p.record(0.005 * i, rng.uniform(-8.0, 8.0, 4))
    for _ in range(100):
        q = robot.lower + (robot.upper - robot.lower) * rng.uniform(-0.03, 1.03, 4)
        v = rng.uniform(-6.0, 6.0, 4)
        minv, nle = p._evaluate(q, v)
        bias = rng.uniform(-2.0, 2.0, 4)
        previous = rng.uniform(-3.0, 3.0, (4, 5))
        runs = []
        for kernel in (prediction._segment, prediction._segment.py_func):
            qa, va, traj, b = q.copy(), v.copy(), np.zeros((4, 7)), bias.copy()
            i = kernel(qa, va, 0.0025, 6, 0.05, p._sent_buf, p._tau_buf, p._count, 20, -1,
                       minv, nle, b, p._limits, True, traj, 0, True, v + 0.1, previous, 2,
                       0.3, 0.01, 0.005, 3.0)
            runs.append((i, qa.tobytes(), va.tobytes(), traj.tobytes(), b.tobytes()))
        assert runs[0] == runs[1]
        assert runs[0][0] >= p._count - 20


def test_update_is_observe_then_predict_bit_for_bit():
    """`update` (the loop's one call per cycle) against `observe` (on a new stamp) and
    `predict`: the same predictions and biases, bytes, over cycles with repeated stamps, old
    states, multi-segment horizons, commands whose time runs back (a reset) and array inputs;
    most cycles take its one-call path."""
    robot = load_robot('rehab4')
    rng = np.random.default_rng(29)
    fused, ref = (StatePredictor(robot, viscous_friction=0.4, coulomb_friction=0.05)
                  for _ in range(2))
    calls = []
    fused.observe = lambda *args: (calls.append(args), StatePredictor.observe(fused, *args))
    mid, amp = (robot.lower + robot.upper) / 2, 0.3 * (robot.upper - robot.lower)
    stamp, t, new_stamps = -1.0, 0.0, 0
    for k in range(2000):
        t += 0.005
        event = rng.uniform()
        if event < 0.9 or k < 3:
            stamp_new = t - rng.uniform(0.001, 0.004)
        elif event < 0.95:
            stamp_new = stamp                             # no new state this cycle
        else:
            stamp_new = t - rng.uniform(0.01, 0.05)       # an old one: several segments
        new = stamp_new != stamp
        stamp = stamp_new
        q = (mid + amp * np.sin(0.01 * k + np.arange(4))).tolist()
        v = (rng.normal(0.0, 0.5, 4)).tolist()
        delay = 0.005 if rng.uniform() < 0.9 else rng.uniform(0.0, 0.02)
        if rng.uniform() < 0.02:
            q, v = np.array(q), np.array(v)
        new_stamps += new
        out = fused.update(q, v, stamp, t + delay, delay, new)
        if new:
            ref.observe(q, v, stamp, delay)
        expected = ref.predict(q, v, stamp, t + delay, delay)
        assert [np.asarray(x).tobytes() for x in out] == \
            [np.asarray(x).tobytes() for x in expected]
        assert fused.bias.tobytes() == ref.bias.tobytes()
        tau = rng.normal(0.0, 3.0, 4)
        sent = t - 0.5 if rng.uniform() < 0.005 else t      # time running back: a reset
        for p in (fused, ref):
            p.record(sent, tau)
    assert len(calls) < 0.3 * new_stamps
