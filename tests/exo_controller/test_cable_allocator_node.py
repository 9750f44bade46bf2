"""The cable_allocator node as a real process: valid, bad, stale and lost input."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import (arrays_to_joint_state, diagnostic_array_to_statuses,
                                     joint_state_to_arrays)

Q0 = np.array([1.0, 0.6, 0.8, 0.45])     # near paper 002's start posture


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def tensions(msgs, robot):
    return [joint_state_to_arrays(m, robot.cable_names, required=('effort',)).effort for m in msgs]


def last_status(diags):
    for msg in reversed(diags):
        for st in diagnostic_array_to_statuses(msg):
            if 'tension allocation' in st.name:
                return st
    return None


def command(ros, robot, effort, age_s=0.0, names=None):
    stamp = ros.node.get_clock().now().nanoseconds - int(age_s * 1e9)
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.name = list(names or robot.joint_names)
    msg.effort = [float(x) for x in effort]
    return msg


@pytest.mark.ros
def test_allocator_follows_valid_commands_and_never_uses_bad_or_stale_ones(ros, robot):
    from exo_controller.tension import TensionAllocator
    alloc = TensionAllocator(robot, 'min_norm')
    lo, hi = robot.tension_min, robot.tension_max
    hold_t = alloc.hold(Q0).tensions_n
    assert alloc.hold(Q0).feasible
    ros.start('exo_controller', 'cable_allocator',
              params={'robot': 'cable4', 'method': 'min_norm', 'input_timeout_s': 0.5,
                      'rate_hz': 20.0, 'diagnostics_rate_hz': 5.0})
    cables = ros.subscribe(JointState, topics.CABLE_COMMAND, qos.COMMAND)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    state_pub = ros.node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
    cmd_pub = ros.node.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    ros.node.create_timer(0.05, lambda: state_pub.publish(arrays_to_joint_state(
        robot.joint_names, position=Q0, velocity=np.zeros(4),
        stamp_ns=ros.node.get_clock().now().nanoseconds)))

    # no command yet: the watchdog holds the arm against gravity
    ros.wait_for(lambda: any(np.allclose(t, hold_t, atol=1e-4) for t in tensions(cables, robot)),
                 30.0, 'hold tensions while no command arrived')
    ros.wait_for(lambda: (s := last_status(diags)) is not None and s.values.get('mode') == 'hold',
                 30.0, 'diagnostics mode=hold')

    # a valid command: tensions that make its torque
    tau1 = robot.cable_jacobian(Q0) @ np.array([30.0, 25.0, 40.0, 35.0, 50.0, 45.0])
    want1 = alloc.allocate(Q0, tau1).tensions_n

    def sent(want):
        return any(np.allclose(t, want, atol=1e-4) for t in tensions(cables, robot))

    def publish_until(msg, cond, what):
        ros.wait_for(lambda: (cmd_pub.publish(msg), cond())[1], 30.0, what)

    publish_until(command(ros, robot, tau1), lambda: sent(want1), 'tensions of a valid command')
    ros.wait_for(lambda: (s := last_status(diags)) is not None and s.values.get('mode') == 'command',
                 30.0, 'diagnostics mode=command')
    s = last_status(diags)
    assert s.values['feasible'] == 'True' and float(s.values['residual_nm']) <= 1e-6
    for key in ('method', 'margin_n', 'solve_time_s'):
        assert key in s.values

    # bad commands, each with a torque whose allocation would be recognisable
    tau_bad = robot.cable_jacobian(Q0) @ np.array([60.0, 70.0, 20.0, 15.0, 30.0, 80.0])
    want_bad = alloc.allocate(Q0, tau_bad).tensions_n
    rejected_before = int(last_status(diags).values['rejected'])
    bad = [command(ros, robot, tau_bad, age_s=3.0),                        # stale
           command(ros, robot, [tau_bad[0], np.nan, tau_bad[2], tau_bad[3]]),  # non-finite
           command(ros, robot, tau_bad[:3]),                                # wrong length
           command(ros, robot, tau_bad, names=['a', 'b', 'c', 'd']),        # unknown names
           command(ros, robot, [tau_bad[0], np.inf, 0.0, 0.0])]
    start = len(cables)
    # one at a time: the allocator keeps only the newest command (qos.LATEST), so a burst
    # would be thinned before it is judged; each one must be counted as rejected
    for k, msg in enumerate(bad, 1):
        cmd_pub.publish(msg)
        ros.wait_for(lambda: (s := last_status(diags)) is not None
                     and int(s.values['rejected']) >= rejected_before + k,
                     30.0, f'bad command {k} rejected')
    # the valid command times out -> hold tensions again, never the bad command's tensions
    ros.wait_for(lambda: any(np.allclose(t, hold_t, atol=1e-4) for t in tensions(cables[start:], robot)),
                 30.0, 'hold tensions after the last valid command timed out')
    for t in tensions(cables[start:], robot):
        assert not np.allclose(t, want_bad, atol=1e-3)
        assert np.allclose(t, hold_t, atol=1e-4) or np.allclose(t, want1, atol=1e-4)
    assert not np.allclose(hold_t, want_bad, atol=1e-3)

    # an infeasible command: gravity plus the feasible fraction of the rest, reported infeasible
    tau_inf = np.array([40.0, -30.0, 20.0, 10.0])
    want_inf = alloc.allocate(Q0, tau_inf)
    assert not want_inf.feasible
    publish_until(command(ros, robot, tau_inf), lambda: sent(want_inf.tensions_n),
                  'the scaled tensions of an infeasible command')
    ros.wait_for(lambda: (s := last_status(diags)) is not None and s.values.get('feasible') == 'False'
                 and s.values.get('mode') == 'command', 30.0, 'diagnostics feasible=False')

    for t in tensions(cables, robot):
        assert np.all(np.isfinite(t))
        assert np.all(t >= lo - 1e-9) and np.all(t <= hi + 1e-9)


@pytest.mark.ros
def test_without_joint_states_commands_are_refused_and_t_min_is_sent(ros, robot):
    ros.start('exo_controller', 'cable_allocator',
              params={'robot': 'cable4', 'method': 'safety', 'input_timeout_s': 0.3,
                      'rate_hz': 20.0, 't_min': 8.0, 't_max': 120.0})
    cables = ros.subscribe(JointState, topics.CABLE_COMMAND, qos.COMMAND)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    cmd_pub = ros.node.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    tau = robot.gravity_torque(Q0)
    ros.wait_for(lambda: (cmd_pub.publish(command(ros, robot, tau)),
                          (s := last_status(diags)) is not None
                          and int(s.values.get('rejected', '0')) > 0)[1],
                 30.0, 'command rejected without joint states')
    ros.wait_for(lambda: len(cables) >= 3, 30.0, 'watchdog tensions')
    for t in tensions(cables, robot):
        np.testing.assert_allclose(t, np.full(6, 8.0))
    # the last status may still be a rejection's until the watchdog's next report
    ros.wait_for(lambda: (s := last_status(diags)) is not None and s.values['mode'] == 't_min',
                 30.0, 'diagnostics in mode t_min')
    assert last_status(diags).values['method'] == 'safety'


@pytest.mark.ros
def test_commands_before_the_first_state_are_info_then_error_after_state_wait(ros, robot):
    proc = ros.start('exo_controller', 'cable_allocator',
                     params={'robot': 'cable4', 'input_timeout_s': 0.3, 'rate_hz': 20.0,
                             'state_wait_s': 8.0})
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    cmd_pub = ros.node.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    tau = robot.gravity_torque(Q0)
    ros.node.create_timer(0.05, lambda: cmd_pub.publish(command(ros, robot, tau)))
    # the commands flow well within state_wait_s (discovery on a loaded machine included)
    ros.wait_for(lambda: 'waiting for the first joint state' in proc.log(), 30.0,
                 'the INFO line while waiting')
    log = ros.wait_for(lambda: (lambda t: t if 'cannot allocate' in t else None)(proc.log()),
                       30.0, 'the ERROR once state_wait_s has passed')
    lines = log.splitlines()
    info = next(i for i, l in enumerate(lines) if '[INFO]' in l and
                'waiting for the first joint state' in l)
    first_error = next(i for i, l in enumerate(lines) if '[ERROR]' in l)
    assert info < first_error and 'cannot allocate' in lines[first_error], log
    assert not any('[WARN]' in l for l in lines[:first_error]), log
    waiting = [s for m in diags for s in diagnostic_array_to_statuses(m)
               if 'waiting for the first joint state' in s.message]
    assert waiting and all(s.level == 1 for s in waiting)     # WARN while waiting


@pytest.mark.ros
@pytest.mark.parametrize('params,says', [
    ({'state_wait_s': -1.0}, 'state_wait_s'),
    ({'realtime_priority': 120}, 'realtime_priority=120 must be an integer in 0..99'),
])
def test_a_bad_parameter_is_refused(ros, params, says):
    proc = ros.start('exo_controller', 'cable_allocator', params={'robot': 'cable4', **params})
    proc.expect_exit = True
    assert proc.proc.wait(60) == 1
    assert says in proc.log()
