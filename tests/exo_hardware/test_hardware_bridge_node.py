"""hardware_bridge as a real process: disabled start, enable, watchdog, rejections, shutdown."""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_description import load_robot
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import Level, diagnostic_array_to_statuses
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

REHAB4 = load_robot('rehab4')
RAISED = [-0.8, 1.0, 0.3, 1.0]   # shoulder abducted and flexed, elbow bent: gravity pulls


def statuses(diag_msgs, name_part):
    return [s for m in diag_msgs for s in diagnostic_array_to_statuses(m) if name_part in s.name]


class Streamer:
    """Publishes a JointState command every `period_s` while `active` (from the test's spin)."""

    def __init__(self, ros, topic, names, period_s=0.02, **fields):
        self.pub = ros.node.create_publisher(JointState, topic, qos.COMMAND)
        self.names, self.fields, self.active, self.sent = list(names), fields, False, 0
        ros.node.create_timer(period_s, self._tick)

    def _tick(self):
        if self.active:
            msg = JointState(name=self.names)
            for k, v in self.fields.items():
                setattr(msg, k, [float(x) for x in v])
            self.pub.publish(msg)
            self.sent += 1


def start_bridge(ros, **params):
    base = {'robot': 'rehab4', 'mode': 'sim', 'rate_hz': 50.0, 'command_timeout': 0.3,
            'initial_positions': RAISED, 'diagnostics_period': 0.5}
    base.update(params)
    proc = ros.start('exo_hardware', 'hardware_bridge', params=base)
    states = ros.subscribe(JointState, topics.JOINT_STATES, qos.STATE)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    ros.wait_for(lambda: len(states) >= 3, 30, 'joint_states')
    return proc, states, diags


def positions(states):
    return np.array(states[-1].position)


def trigger(ros, name):
    return ros.call_service(Trigger, f'/{name}')


def test_disabled_start_enable_effort_moves_watchdog_holds_sigterm_exits_clean(ros):
    proc, states, diags = start_bridge(ros)
    assert list(states[-1].name) == list(REHAB4.joint_names)
    np.testing.assert_allclose(positions(states), RAISED, atol=1e-9)
    ros.wait_for(lambda: any(s.values.get('state') == 'DISABLED'
                             for s in statuses(diags, 'hardware_bridge: bridge')), 30,
                 'diagnostics saying DISABLED')

    # nothing moves until enable, even with commands streaming; 90 % of the gravity torque
    # lets the arm sink slowly (zero torque would free-fall it past the velocity limit, which
    # the supervisor stops: test_supervisor_node)
    sag = 0.9 * REHAB4.gravity_torque(np.array(RAISED))
    zero = Streamer(ros, topics.JOINT_COMMAND, REHAB4.joint_names, effort=sag)
    zero.active = True
    n0 = len(states)
    ros.wait_for(lambda: len(states) >= n0 + 25 and zero.sent > 20, 30, 'disabled samples')
    assert all(np.array_equal(m.position, RAISED) for m in states[n0:])

    resp = trigger(ros, topics.SRV_ENABLE)
    assert resp.success, resp.message
    # too little torque: gravity lowers the arm
    ros.wait_for(lambda: np.linalg.norm(positions(states) - RAISED) > 0.1, 30,
                 'the arm to sink under 90 % of the gravity torque')
    ros.wait_for(lambda: any(int(s.values.get('accepted', 0)) > 0
                             for s in statuses(diags, 'hardware_bridge: command')), 30,
                 'accepted commands')

    # silence -> watchdog: quick stop in torque mode, reported, the arm comes to rest
    zero.active = False
    trip = ros.wait_for(lambda: next((s for s in statuses(diags, 'hardware_bridge: watchdog')
                                      if s.level == Level.WARN), None), 30, 'watchdog trip')
    assert 'quick stop' in trip.message and trip.values['interface'] == 'effort'
    assert float(trip.values['silence_s']) > 0.3
    ros.wait_for(lambda: any(s.values.get('state') == 'QUICK_STOP'
                             for s in statuses(diags, 'hardware_bridge: bridge')), 30,
                 'state QUICK_STOP')
    ros.wait_for(lambda: len(states) > 10 and np.abs(states[-1].velocity).max() < 1e-3
                 and np.allclose(states[-1].position, states[-10].position, atol=1e-3), 30,
                 'the arm held still after quick stop')
    held = positions(states)
    # commands are ignored in quick stop until enable is called again
    zero.active = True
    n1 = len(states)
    ros.wait_for(lambda: len(states) >= n1 + 15, 30, 'samples in quick stop')
    np.testing.assert_allclose(positions(states), held, atol=2e-3)
    # restart inhibit after the watchdog's quick stop: enable refused until reset_fault
    resp = trigger(ros, topics.SRV_ENABLE)
    assert not resp.success and 'QUICK_STOP' in resp.message and 'reset_fault' in resp.message
    resp = trigger(ros, topics.SRV_RESET_FAULT)
    assert resp.success and resp.message == 'reset_fault: QUICK_STOP -> DISABLED', resp.message
    assert_stays(ros, diags, 'DISABLED')
    zero.active = False

    proc.send_signal(signal.SIGTERM)
    proc.expect_exit = True
    code = proc.proc.wait(30)
    assert code == 0, proc.log()
    assert 'backend closed: state=DISABLED' in proc.log()


MALFORMED = [
    dict(name=['shoulder_abduction', 'shoulder_flexion', 'shoulder_rotation'], effort=[0, 0, 0]),
    dict(name=list(REHAB4.joint_names), effort=[0.0, math.nan, 0.0, 0.0]),
    dict(name=list(REHAB4.joint_names), effort=[math.inf, 0.0, 0.0, 0.0]),
    dict(name=list(REHAB4.joint_names), effort=[0.0, 0.0, 0.0]),
    dict(name=list(REHAB4.joint_names[:3]) + ['wrist'], effort=[0, 0, 0, 0]),
    dict(name=[], effort=[]),
    dict(name=list(REHAB4.joint_names), position=[0.0, 0.0, 0.0, 9.0]),
    dict(name=list(REHAB4.joint_names), velocity=[0.0, 99.0, 0.0, 0.0]),
    dict(name=list(REHAB4.joint_names), effort=[0.0, 0.0, 0.0, 1e4]),
    dict(name=[REHAB4.joint_names[0]] * 4, effort=[0, 0, 0, 0]),
    dict(name=list(REHAB4.joint_names)),
]


def test_malformed_commands_are_rejected_with_diagnostics_and_never_move_the_arm(ros):
    proc, states, diags = start_bridge(ros)
    assert trigger(ros, topics.SRV_ENABLE).success
    n0 = len(states)
    ros.wait_for(lambda: len(states) >= n0 + 5, 30, 'samples after enable')
    q_hold = positions(states)
    pub = ros.node.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    ros.wait_for(lambda: pub.get_subscription_count() > 0, 30, 'bridge subscribed')
    for k, fields in enumerate(MALFORMED):
        msg = JointState(name=fields['name'])
        for f in ('position', 'velocity', 'effort'):
            if f in fields:
                setattr(msg, f, [float(x) for x in fields[f]])
        pub.publish(msg)
        ros.wait_for(lambda: any(int(s.values.get('rejected', 0)) >= k + 1
                                 for s in statuses(diags, 'hardware_bridge: command')), 30,
                     f'rejection of malformed command {k}: {fields}')
    errors = [s for s in statuses(diags, 'hardware_bridge: command') if s.level == Level.ERROR]
    assert errors and all(s.values['field'] for s in errors)
    assert {'name', 'effort[1]', 'effort[0]', 'effort', 'position[elbow_flexion]'} <= \
        {s.values['field'] for s in errors}
    last = statuses(diags, 'hardware_bridge: command')[-1]
    assert last.values['accepted'] == '0'
    # held at the enable posture (the position servo's own error only), never driven away
    for m in states[n0:]:
        np.testing.assert_allclose(m.position, q_hold, atol=5e-3)
    assert proc.returncode is None
    # the other services answer the state they reached, and success only when it is the one
    # they promise; after a quick stop enable is refused until reset_fault
    for srv, success, says in (
            (topics.SRV_QUICK_STOP, True, 'ENABLED -> QUICK_STOP'),
            (topics.SRV_ENABLE, False, 'call reset_fault first'),
            (topics.SRV_DISABLE, True, 'QUICK_STOP -> DISABLED'),
            (topics.SRV_RESET_FAULT, True, 'no fault to reset: DISABLED -> DISABLED'),
            (topics.SRV_QUICK_STOP, False, 'nothing to stop'),
            (topics.SRV_ENABLE, True, 'DISABLED -> ENABLED'),
            (topics.SRV_ENABLE, True, 'already ENABLED'),
            (topics.SRV_RESET_FAULT, False, 'no fault to reset; state stays ENABLED'),
            (topics.SRV_QUICK_STOP, True, 'ENABLED -> QUICK_STOP'),
            (topics.SRV_RESET_FAULT, True, 'QUICK_STOP -> DISABLED')):
        resp = trigger(ros, srv)
        assert resp.success is success and says in resp.message, (srv, resp.message)
    assert_stays(ros, diags, 'DISABLED')
    resp = trigger(ros, topics.SRV_ENABLE)
    assert resp.success and resp.message.endswith('DISABLED -> ENABLED'), resp.message


def assert_stays(ros, diags, state: str) -> None:
    """The bridge reports `state` over at least two diagnostics periods (nothing re-enables)."""
    ros.wait_for(lambda: (statuses(diags, 'hardware_bridge: bridge') or [None])[-1] is not None
                 and statuses(diags, 'hardware_bridge: bridge')[-1].values.get('state') == state,
                 30, f'a bridge status saying {state}')
    # only what the bridge published from now on: events of the earlier transitions may still
    # be on their way to this test's node
    since_ns = ros.node.get_clock().now().nanoseconds
    diags.clear()

    def fresh():
        return [m for m in diags if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                > since_ns]
    def current():
        # an array's last bridge status is the state when it was published; the ones before it
        # can be events of earlier transitions that waited for the next publish
        out = []
        for msg in fresh():
            bridge = statuses([msg], 'hardware_bridge: bridge')
            if bridge:
                out.append(bridge[-1].values.get('state'))
        return out
    ros.wait_for(lambda: len(current()) >= 3, 30, 'three bridge statuses')
    seen = set(current())
    assert seen == {state}, seen


def test_cable4_publishes_cable_states_and_takes_tensions(ros):
    cable4 = load_robot('cable4')
    q0 = [float(x) for x in 0.5 * (cable4.lower + cable4.upper)]
    proc, states, diags = start_bridge(ros, robot='cable4', initial_positions=q0)
    cables = ros.subscribe(JointState, topics.CABLE_STATES, qos.STATE)
    ros.wait_for(lambda: len(cables) >= 3, 30, 'cable_states')
    assert list(cables[-1].name) == list(cable4.cable_names)
    np.testing.assert_allclose(cables[-1].position, cable4.cable_lengths(np.array(q0)),
                               atol=1e-9)
    assert trigger(ros, topics.SRV_ENABLE).success
    pull = Streamer(ros, topics.CABLE_COMMAND, cable4.cable_names,
                    effort=[10.0] * len(cable4.cable_names))
    pull.active = True
    ros.wait_for(lambda: np.allclose(cables[-1].effort, 10.0), 30, 'tensions applied')
    ros.wait_for(lambda: np.linalg.norm(positions(states) - q0) > 0.01, 30, 'the arm to move')
    pull.active = False
    proc.expect_exit = True
    proc.send_signal(signal.SIGINT)
    assert proc.proc.wait(30) == 0, proc.log()     # SIGINT: clean exit
    assert 'backend closed: state=DISABLED' in proc.log()


@pytest.mark.parametrize('params,says', [
    ({'command_timeout': -1.0}, 'command_timeout'),
    ({'hold_coast_s': 2.0}, 'hold_coast_s=2.0 must be in [0, 1] s'),
    ({'position_lead_s': 0.8}, 'position_lead_s=0.8 must be in [0, 0.5] s'),
    ({'mode': 'can', 'emulate': True, 'can.interface': 'socketcan'}, 'emulate'),
    ({'initial_positions': [0.0, 0.0, 0.0, 9.0]}, 'initial_positions[3]'),
    ({'mode': 'can', 'emulate': True, 'can.mode': 'CSP', 'can.channel': 'h_bad_q0',
      'initial_positions': [0.0, 0.0, 9.0, 0.0]}, 'initial_positions[2]'),
    ({'mode': 'can', 'emulate': True, 'drive_table': '/nonexistent/epos4.yaml'}, 'epos4.yaml'),
])
def test_bad_parameters_exit_with_a_clear_error(ros, params, says):
    proc = ros.start('exo_hardware', 'hardware_bridge', params={'robot': 'rehab4', **params},
                     name=f'bad_{says}'.replace('[', '').replace(']', '').replace('/', ''))
    proc.expect_exit = True
    assert proc.proc.wait(60) == 1
    assert says in proc.log()


def test_can_mode_with_emulated_drives_moves_on_torque_and_sigterm_disables_every_drive(ros):
    proc, states, diags = start_bridge(ros, mode='can', emulate=True, rate_hz=100.0,
                                       **{'can.channel': f'e2_test_{ros.domain_id}'})
    np.testing.assert_allclose(positions(states), RAISED, atol=1e-3)   # drives adopt the posture
    # the controller streams gravity compensation plus a lift before enable
    tau = REHAB4.gravity_torque(np.array(RAISED)) + np.array([0.0, 4.0, 0.0, 0.0])
    push = Streamer(ros, topics.JOINT_COMMAND, REHAB4.joint_names, effort=tau)
    push.active = True
    n0 = len(states)
    ros.wait_for(lambda: len(states) >= n0 + 20 and push.sent > 10, 30, 'disabled samples')
    np.testing.assert_allclose(positions(states), RAISED, atol=1e-3)   # nothing moves
    resp = trigger(ros, topics.SRV_ENABLE)
    assert resp.success, resp.message
    ros.wait_for(lambda: positions(states)[1] > RAISED[1] + 0.05, 30,
                 'shoulder_flexion to lift under a CST torque')
    assert abs(positions(states)[0] - RAISED[0]) < 0.2   # held by the streamed torque, no drop
    push.active = False
    ros.wait_for(lambda: any(s.level == Level.WARN
                             for s in statuses(diags, 'hardware_bridge: watchdog')), 30,
                 'watchdog quick stop on the drives')
    proc.send_signal(signal.SIGTERM)
    proc.expect_exit = True
    assert proc.proc.wait(30) == 0, proc.log()
    line = next(l for l in proc.log().splitlines() if 'backend closed' in l)
    for name in REHAB4.joint_names:
        assert f'{name}:SWITCH_ON_DISABLED' in line.split('emulated=')[1], line


@pytest.mark.parametrize('can_mode', ['CSP', 'PPM'])
def test_can_mode_position_drives_start_at_initial_positions_and_take_feed_forward(ros, can_mode):
    proc, states, diags = start_bridge(ros, mode='can', emulate=True, rate_hz=100.0,
                                       **{'can.channel': f'h_test_{ros.domain_id}',
                                          'can.mode': can_mode})
    np.testing.assert_allclose(positions(states), RAISED, atol=1e-3)   # emulated arm starts there
    target = np.array(RAISED) + np.array([0.0, 0.02, -0.02, 0.0])
    push = Streamer(ros, topics.JOINT_COMMAND, REHAB4.joint_names, period_s=0.05,
                    position=target, velocity=[0.0, 0.1, -0.1, 0.0], effort=[0.0, 1.0, 0.0, 0.0])
    push.active = True
    resp = trigger(ros, topics.SRV_ENABLE)
    assert resp.success, resp.message
    ros.wait_for(lambda: np.allclose(positions(states), target, atol=1e-3), 30,
                 f'{can_mode} drives to reach the commanded position')
    ros.wait_for(lambda: any(s.values.get('accepted', '0') not in ('0', '')
                             for s in statuses(diags, 'hardware_bridge: command')), 30,
                 'the command summary')
    summary = statuses(diags, 'hardware_bridge: command')[-1]
    assert summary.values['rejected'] == '0', summary.message    # feed-forward is accepted
    push.active = False
    proc.send_signal(signal.SIGTERM)
    proc.expect_exit = True
    assert proc.proc.wait(30) == 0, proc.log()


class StampedStreamer(Streamer):
    """A Streamer whose messages carry the test node's ROS time as header stamp."""

    def __init__(self, ros, *args, **kwargs):
        self.ros = ros
        super().__init__(ros, *args, **kwargs)

    def _tick(self):
        if self.active:
            msg = JointState(name=self.names)
            now = self.ros.node.get_clock().now().nanoseconds
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
            for k, v in self.fields.items():
                setattr(msg, k, [float(x) for x in v])
            self.pub.publish(msg)
            self.sent += 1


@pytest.mark.parametrize('can_mode,lead_s', [('CSP', 0.1), ('PPM', 0.0)])
def test_csp_set_points_are_led_along_their_velocity_for_at_most_position_lead_s(ros, can_mode,
                                                                                lead_s):
    """A stamped position command that is never renewed: CSP drives go on along its velocity
    for position_lead_s, then stop there; PPM drives stop at the set-point itself."""
    proc, states, diags = start_bridge(ros, mode='can', emulate=True, rate_hz=100.0,
                                       position_lead_s=0.1,
                                       **{'can.channel': f'h_lead_{ros.domain_id}',
                                          'can.mode': can_mode})
    velocity = np.array([0.0, 0.3, -0.3, 0.0])
    assert trigger(ros, topics.SRV_ENABLE).success
    # one command, sent three times: a copy is the same command (same stamp, same set-point)
    msg = JointState(name=list(REHAB4.joint_names), position=[float(x) for x in RAISED],
                     velocity=[float(x) for x in velocity])
    now = ros.node.get_clock().now().nanoseconds
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
    pub = ros.node.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    ros.wait_for(lambda: pub.get_subscription_count() >= 1, 30, 'the bridge to match')
    for _ in range(3):
        pub.publish(msg)
    expected = np.array(RAISED) + velocity * lead_s
    ros.wait_for(lambda: np.allclose(positions(states), expected, atol=2e-3), 30,
                 f'{can_mode} drives to stop at {expected}')
    seen = len(states)
    ros.wait_for(lambda: len(states) >= seen + 20, 30, '20 more joint states')
    later = np.array([s.position for s in list(states)[seen:]])
    np.testing.assert_allclose(later, np.tile(expected, (len(later), 1)), atol=2e-3)
    proc.send_signal(signal.SIGTERM)
    proc.expect_exit = True
    assert proc.proc.wait(30) == 0, proc.log()


def test_deadline_hold_apply_delay_and_supervisor_diagnostics(ros):
    proc, states, diags = start_bridge(ros, rate_hz=100.0, command_timeout=2.0,
                                       command_deadline=0.05)
    ros.wait_for(lambda: 'realtime:' in proc.log(), 30, 'the realtime log line')
    assert 'realtime: SCHED_FIFO 50 on' in proc.log() or '[WARN]' in proc.log()
    sup = ros.wait_for(lambda: next(iter(statuses(diags, 'hardware_bridge: supervisor')), None),
                       30, 'the supervisor status')
    assert sup.level == Level.OK and sup.values['latched'] == 'false'
    assert sup.values['velocity_max_rad_s'] == '3,3,3,3'
    assert sup.values['position_margin_rad'] == '0.02'
    g = REHAB4.gravity_torque(np.array(RAISED))
    push = StampedStreamer(ros, topics.JOINT_COMMAND, REHAB4.joint_names, period_s=0.01,
                           effort=g)
    push.active = True
    ros.wait_for(lambda: push.sent > 5, 30, 'commands streaming')
    assert trigger(ros, topics.SRV_ENABLE).success
    cmd = ros.wait_for(lambda: next((s for s in statuses(diags, 'hardware_bridge: command')
                                     if 'apply_delay_p99_ms' in s.values
                                     and int(s.values['accepted']) > 50), None), 30,
                       'apply delay figures')
    median, p99 = float(cmd.values['apply_delay_median_ms']), \
        float(cmd.values['apply_delay_p99_ms'])
    assert 0.0 <= median <= p99 < 1000.0
    assert 5.0 < float(cmd.values['state_publish_period_ms']) < 50.0     # 100 Hz nominal
    # the stream pauses for longer than the deadline, shorter than command_timeout: the
    # bridge holds the arm itself, then fresh commands resume effort control
    missed0 = int(cmd.values['missed_deadlines'])
    push.active = False
    ros.wait_for(lambda: any(s.values.get('holding') == 'position'
                             for s in statuses(diags, 'hardware_bridge: command')), 30,
                 'the bridge holding the arm')
    n = len(states)
    ros.wait_for(lambda: len(states) >= n + 40, 30, 'samples while holding')
    assert np.abs(np.array([m.position for m in states[n:]]) - RAISED).max() < 0.05
    push.active = True
    ros.wait_for(lambda: any(s.values.get('holding') == 'no' and
                             int(s.values['missed_deadlines']) > missed0
                             for s in statuses(diags, 'hardware_bridge: command')[-3:]), 30,
                 'effort control resumed')
    assert not any(s.level == Level.WARN for s in statuses(diags, 'hardware_bridge: watchdog'))
    push.active = False
