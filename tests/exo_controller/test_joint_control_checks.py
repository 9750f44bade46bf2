"""JointControlLoop's per-cycle checks in plain floats reject what `check_vector` rejects, with
its messages, and status values formatted on read are those of the cycle that made them."""
import numpy as np
import pytest

from exo_description import load_robot
from exo_controller.errors import ControllerInputError
from exo_controller.joint_control import (JointControlLoop, LoopParams, StateInput, TrajectoryInput,
                                          _checked)
from exo_controller.reference import JointTrajectoryReference
from exo_controller.safety import check_vector
from exo_msgs_py.conversions import Level


@pytest.mark.parametrize('values', [[0.1, np.nan, 0.0, 0.2], [np.inf, 0, 0, 0],
                                    [0.0, 0.0, 0.0, -np.inf], [0.1, 0.2, 0.3],
                                    [[0.1, 0.2, 0.3, 0.4]], 1.0])
def test_an_invalid_vector_gets_check_vectors_error(values):
    with pytest.raises(ControllerInputError) as expected:
        check_vector(values, 4, 'joint_states.position')
    with pytest.raises(ControllerInputError) as got:
        _checked(values, 4, 'joint_states.position')
    assert str(got.value) == str(expected.value)


def test_a_valid_vector_is_a_float_copy():
    src = np.array([1, 2, 3, 4])
    out = _checked(src, 4, 'q')
    assert out.dtype == float and np.array_equal(out, src) and not np.shares_memory(out, src)
    big = _checked([1e308, -1e308, 0.0, 5e-324], 4, 'q')
    assert big.tolist() == [1e308, -1e308, 0.0, 5e-324]


def _tracking_loop():
    robot = load_robot('rehab4')
    loop = JointControlLoop(robot, LoopParams(law='computed_torque'))
    q = (robot.lower + robot.upper) / 2
    loop.set_state(StateInput(q, np.zeros(4), 0.0))
    traj = JointTrajectoryReference([0.0, 2.0], [q, q + 0.1])
    loop.set_reference(TrajectoryInput(traj, 0.0, 0.0))
    loop.step(0.005)
    return robot, loop, q


@pytest.mark.parametrize('bad, what', [([np.nan, 0, 0, 0], 'position'),
                                       ([0, 0, np.inf, 0], 'velocity')])
def test_a_non_finite_state_still_holds_with_an_error(bad, what):
    robot, loop, q = _tracking_loop()
    state = StateInput(bad, np.zeros(4), 0.01) if what == 'position' else StateInput(q, bad, 0.01)
    cmd, st = loop.step(0.01, state=state)
    assert st[0].level == Level.ERROR and loop.mode.value == 'hold'
    assert f'invalid joint state: joint_states.{what}[' in st[0].message
    assert 'is not finite' in st[0].message
    assert np.isfinite(cmd.effort).all()
    cmd, st = loop.step(0.015, state=StateInput(q, np.zeros(4), 0.015))
    assert st[0].level == Level.OK


def test_lazy_status_values_keep_their_cycles_figures():
    robot, loop, q = _tracking_loop()
    _, st1 = loop.step(0.010, state=StateInput(q, np.zeros(4), 0.008, stamp_s=0.007))
    _, st2 = loop.step(0.020, state=StateInput(q, np.zeros(4), 0.011, stamp_s=0.010))
    assert st1[0].values['state_age_s'] == '0.002' and st2[0].values['state_age_s'] == '0.009'
    assert st1[0].values['prediction_s'] != st2[0].values['prediction_s']
    assert dict(st1[0].values)['mode'] == 'track'
    assert st1[0].message == 'tracking with computed_torque'


def test_check_vector_accepts_values_whose_sum_overflows_and_names_a_nan_beside_them():
    assert check_vector([1e308, 1e308, -1e308, 0.0], 4, 'q').tolist() == [1e308, 1e308, -1e308, 0.0]
    with pytest.raises(ControllerInputError, match=r'q\[2\]=nan is not finite'):
        check_vector([1e308, 1e308, np.nan, 0.0], 4, 'q')


def test_the_float_clamp_is_clamp_effort_bit_for_bit():
    """The loop's per-cycle clamp against safety.clamp_effort: the same values (bytes), the same
    joints clamped, on random torques and at the edges (exactly at a limit, signed zeros, NaN,
    huge values)."""
    from exo_controller.joint_control import _clamped
    from exo_controller.safety import clamp_effort
    rng = np.random.default_rng(17)
    edges = [0.0, -0.0, np.nan, np.inf, -np.inf, 1e308, -1e308, 5e-324]
    clamped_some = 0
    for k in range(5000):
        limit = rng.uniform(0.1, 50.0, 4)
        tau = rng.uniform(-2.0, 2.0, 4) * limit
        pick = rng.integers(0, 4, 2)
        if k % 3 == 0:
            tau[pick[0]] = limit[pick[0]] * rng.choice([-1.0, 1.0])      # a tie
        if k % 5 == 0:
            tau[pick[1]] = rng.choice(edges)
        tau_list = tau.tolist()
        out, key = _clamped(tau_list, [(-lim, lim) for lim in limit.tolist()])
        expected, mask = clamp_effort(tau, limit)
        assert np.array(out).tobytes() == expected.tobytes()
        changed = mask & ~np.isnan(tau)
        assert key == (tuple(changed.tolist()) if changed.any() else None)
        assert all((c is t) == (not m) for c, t, m in zip(out, tau_list, changed))
        clamped_some += bool(np.any(mask))
    assert clamped_some > 1000


def test_the_fast_built_status_command_and_state_are_the_dataclasses():
    import dataclasses
    from exo_controller.joint_control import JointCommand, Mode, _status
    from exo_msgs_py.conversions import Status
    st = _status(Level.WARN, 'm', {'a': '1'})
    assert st == Status('joint_controller', Level.WARN, 'm', values={'a': '1'})
    assert repr(st) == repr(Status('joint_controller', Level.WARN, 'm', values={'a': '1'}))
    effort = np.ones(4)
    cmd = JointCommand(('a',), effort=effort, mode=Mode.HOLD)
    assert (cmd.names, cmd.effort, cmd.position, cmd.velocity, cmd.mode) == \
        (('a',), effort, None, None, Mode.HOLD)
    state = StateInput([0.0] * 4, None, 1.0)
    assert (state.names, state.stamp_s) == (None, None)
    assert dataclasses.replace(state, received_s=2.0) == StateInput([0.0] * 4, None, 2.0)
    for obj, name in ((st, 'message'), (cmd, 'mode'), (state, 'q')):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(obj, name, None)
