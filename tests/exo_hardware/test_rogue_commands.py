"""Rogue commands against real bridge processes: the bridge protects the arm by itself.

A rogue publisher sends maximum torque, an oscillating torque, NaN bursts and stale stamps on
joint_command (cable_command for cable4), against a sim bridge and a CAN bridge with emulated
CST drives. In every case the arm stops within a bounded time (the supervisor's breach and its
quick stop fall in the same cycle, the disable follows within stop_timeout_s), no joint passes
its velocity limit by more than 10 %, and a tripped arm stays stopped until reset_fault and
enable.
"""
from __future__ import annotations

import math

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
CABLE4 = load_robot('cable4')
RAISED = [-0.8, 1.0, 0.3, 1.0]
Q0_CABLE4 = [1.05812, 0.632265, 0.809743, 0.488101]
STOP_TIMEOUT_S = 1.0


def statuses(diags, part):
    return [s for m in diags for s in diagnostic_array_to_statuses(m) if part in s.name]


class Rogue:
    """Publishes `fields(t)` (a dict of lists, or None to skip) every `period_s`, stamped now
    minus `age_s` (ROS time of this host), from the test's spin."""

    def __init__(self, ros, topic, names, fields, period_s=0.01, age_s=0.0):
        self.ros, self.names, self.fields, self.age_s = ros, list(names), fields, age_s
        self.pub = ros.node.create_publisher(JointState, topic, qos.COMMAND)
        self.active, self.sent, self.t0 = False, 0, None
        ros.node.create_timer(period_s, self._tick)

    def start(self):
        self.t0 = self.ros.node.get_clock().now().nanoseconds
        self.active = True

    def _tick(self):
        if not self.active:
            return
        now = self.ros.node.get_clock().now().nanoseconds
        values = self.fields((now - self.t0) * 1e-9)
        if values is None:
            return
        msg = JointState(name=self.names)
        stamp = now - int(self.age_s * 1e9)
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
        for k, v in values.items():
            setattr(msg, k, [float(x) for x in v])
        self.pub.publish(msg)
        self.sent += 1


def start_bridge(ros, **params):
    base = {'robot': 'rehab4', 'mode': 'sim', 'rate_hz': 100.0, 'command_timeout': 0.5,
            'initial_positions': RAISED, 'diagnostics_period': 0.5,
            'supervisor.stop_timeout_s': STOP_TIMEOUT_S}
    base.update(params)
    proc = ros.start('exo_hardware', 'hardware_bridge', params=base)
    states = ros.subscribe(JointState, topics.JOINT_STATES, qos.STATE)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    ros.wait_for(lambda: len(states) >= 3, 60, 'joint_states')
    return proc, states, diags


def trigger(ros, name):
    return ros.call_service(Trigger, f'/{name}')


def bridge_state(diags):
    found = [s for s in statuses(diags, 'hardware_bridge: bridge')]
    return found[-1].values.get('state') if found else None


def at_rest(states, n=10, tol=1e-3):
    return len(states) > n and all(np.abs(m.velocity).max() < tol for m in states[-n:])


def check_velocity_bound(robot, states, factor=1.1):
    v = np.array([m.velocity for m in states])
    ratio = np.abs(v).max(axis=0) / robot.velocity_limit
    assert ratio.max() <= factor, f'peak |v| / limit per joint {np.round(ratio, 3)}'
    return ratio


def expect_trip_and_latch(ros, proc, states, diags, robot, rogue, gravity_cmd):
    """The rogue trips the supervisor; stopped within bounds; latched until reset + enable."""
    trip = ros.wait_for(lambda: next((s for s in statuses(diags, 'hardware_bridge: supervisor')
                                      if s.level == Level.ERROR), None), 30, 'a supervisor trip')
    assert trip.values['latched'] == 'true'
    ros.wait_for(lambda: bridge_state(diags) == 'FAULT', 30, 'state FAULT')
    done = ros.wait_for(lambda: next((s for s in statuses(diags, 'hardware_bridge: supervisor')
                                      if 'last_disabled_cycle' in s.values), None), 30,
                        'the disable after the quick stop')
    v = done.values
    breach, qs, off = (int(v['last_breach_cycle']), int(v['last_quick_stop_cycle']),
                       int(v['last_disabled_cycle']))
    assert qs - breach == 0, v                   # quick stop in the cycle of the breach
    assert off >= qs and float(v['last_stop_duration_s']) <= STOP_TIMEOUT_S + 0.5, v
    ros.wait_for(lambda: at_rest(states), 30, 'the arm at rest')
    ratio = check_velocity_bound(robot, states)
    print(f'\n{trip.message}; breach cycle {breach}, quick stop +{qs - breach} cycles, '
          f'disabled +{off - breach} cycles ({v["last_stop_duration_s"]} s); peak |v|/limit '
          f'{ratio.max():.3f}')
    # stays stopped while the rogue goes on; enable refused until reset_fault
    held = np.array(states[-1].position)
    n = len(states)
    ros.wait_for(lambda: len(states) >= n + 30, 30, 'samples after the stop')
    for m in states[n:]:
        np.testing.assert_allclose(m.position, held, atol=1e-6)
    resp = trigger(ros, topics.SRV_ENABLE)
    assert not resp.success and 'reset_fault' in resp.message, resp.message
    rogue.active = False
    resp = trigger(ros, topics.SRV_RESET_FAULT)
    assert resp.success and resp.message.endswith('-> DISABLED'), resp.message
    gravity_cmd.start()
    ros.wait_for(lambda: gravity_cmd.sent > 5, 30, 'gravity commands')
    resp = trigger(ros, topics.SRV_ENABLE)
    assert resp.success, resp.message
    ros.wait_for(lambda: bridge_state(diags) == 'ENABLED', 30, 'ENABLED again')
    assert proc.returncode is None
    return trip, done, ratio


def gravity_fields(robot, q):
    tau = robot.gravity_torque(np.array(q))
    return lambda t: {'effort': tau}


def test_max_torque_sim_trips_before_it_moves_the_arm(ros):
    proc, states, diags = start_bridge(ros)
    limit = REHAB4.effort_limit
    rogue = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names, lambda t: {'effort': limit})
    hold = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names, gravity_fields(REHAB4, RAISED))
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    trip, done, ratio = expect_trip_and_latch(ros, proc, states, diags, REHAB4, rogue, hold)
    assert 'velocity limit (forecast' in trip.message, trip.message
    assert ratio.max() < 0.5                     # refused before it was ever applied
    hold.active = False


def test_oscillating_torque_sim_is_stopped_within_the_velocity_limit(ros):
    proc, states, diags = start_bridge(ros)
    g = REHAB4.gravity_torque(np.array(RAISED))
    amp = 0.35 * REHAB4.effort_limit
    rogue = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names,
                  lambda t: {'effort': g + amp * math.sin(2 * math.pi * 2.0 * t)})
    hold = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names, gravity_fields(REHAB4, RAISED))
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    trip, done, ratio = expect_trip_and_latch(ros, proc, states, diags, REHAB4, rogue, hold)
    assert trip.values['last_joint'] in REHAB4.joint_names
    hold.active = False


def test_nan_bursts_hold_the_arm_then_the_watchdog_stops_it(ros):
    proc, states, diags = start_bridge(ros)
    g = REHAB4.gravity_torque(np.array(RAISED))
    nan = np.full(4, math.nan)

    def fields(t):      # valid gravity, then NaN bursts of 0.2 s, then NaN for good
        if t > 3.0 or (t > 1.0 and (t % 0.6) < 0.2):
            return {'effort': nan}
        return {'effort': g}
    rogue = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names, fields)
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    ros.wait_for(lambda: bridge_state(diags) == 'QUICK_STOP', 30, 'the watchdog quick stop')
    cmd = statuses(diags, 'hardware_bridge: command')
    ros.wait_for(lambda: any(int(s.values.get('missed_deadlines', 0)) >= 2
                             for s in statuses(diags, 'hardware_bridge: command')), 30,
                 'missed deadlines counted')
    cmd = statuses(diags, 'hardware_bridge: command')
    assert max(int(s.values['rejected']) for s in cmd) > 10
    ros.wait_for(lambda: at_rest(states), 30, 'the arm at rest')
    ratio = check_velocity_bound(REHAB4, states)
    drift = np.abs(np.array([m.position for m in states]) - RAISED).max()
    assert drift < 0.1, drift            # held through the bursts, never dropped
    print(f'\nNaN bursts: {cmd[-1].values["missed_deadlines"]} missed deadlines, '
          f'{cmd[-1].values["rejected"]} rejected, drift {drift:.4f} rad, peak |v|/limit '
          f'{ratio.max():.3f}')
    assert not statuses(diags, 'hardware_bridge: supervisor') or all(
        s.level == Level.OK for s in statuses(diags, 'hardware_bridge: supervisor'))
    rogue.active = False


def test_stale_stamps_are_never_applied(ros):
    proc, states, diags = start_bridge(ros)
    rogue = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names,
                  lambda t: {'effort': REHAB4.effort_limit}, age_s=1.0)
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    ros.wait_for(lambda: any(int(s.values.get('stale_commands', 0)) >= 50
                             for s in statuses(diags, 'hardware_bridge: command')), 30,
                 'stale commands counted')
    last = statuses(diags, 'hardware_bridge: command')[-1]
    assert last.values['accepted'] == '0', last.values
    assert bridge_state(diags) == 'ENABLED'
    for m in states[-50:]:
        np.testing.assert_allclose(m.position, RAISED, atol=5e-3)
    rogue.active = False


def test_max_tension_cable4_sim_is_stopped(ros):
    proc, states, diags = start_bridge(ros, robot='cable4', initial_positions=Q0_CABLE4)
    rogue = Rogue(ros, topics.CABLE_COMMAND, CABLE4.cable_names,
                  lambda t: {'effort': CABLE4.tension_max})
    hold = Rogue(ros, topics.CABLE_COMMAND, CABLE4.cable_names,
                 lambda t: {'effort': 0.3 * CABLE4.tension_max})
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    trip = ros.wait_for(lambda: next((s for s in statuses(diags, 'hardware_bridge: supervisor')
                                      if s.level == Level.ERROR), None), 30, 'a supervisor trip')
    ros.wait_for(lambda: any('last_disabled_cycle' in s.values
                             for s in statuses(diags, 'hardware_bridge: supervisor')), 30,
                 'the disable')
    ros.wait_for(lambda: at_rest(states), 30, 'the arm at rest')
    ratio = check_velocity_bound(CABLE4, states)
    print(f'\n{trip.message}; peak |v|/limit {ratio.max():.3f}')
    assert trip.values['last_quick_stop_cycle'] == trip.values['last_breach_cycle']
    resp = trigger(ros, topics.SRV_ENABLE)
    assert not resp.success and 'reset_fault' in resp.message
    rogue.active = False
    hold.active = False


def test_max_torque_can_cst_emulated_drives_stop_and_switch_off(ros):
    proc, states, diags = start_bridge(ros, mode='can', emulate=True, rate_hz=100.0,
                                       **{'can.channel': f'rogue_{ros.domain_id}',
                                          'can.mode': 'CST'})
    g = REHAB4.gravity_torque(np.array(RAISED))
    rogue = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names,
                  lambda t: {'effort': g + np.minimum(60.0 * t, 0.5 * REHAB4.effort_limit)})
    hold = Rogue(ros, topics.JOINT_COMMAND, REHAB4.joint_names, gravity_fields(REHAB4, RAISED))
    assert trigger(ros, topics.SRV_ENABLE).success
    rogue.start()
    trip, done, ratio = expect_trip_and_latch(ros, proc, states, diags, REHAB4, rogue, hold)
    hold.active = False
    ros.wait_for(lambda: any('SWITCH_ON_DISABLED' in s.message or 'OPERATION_ENABLED' in
                             s.message for s in statuses(diags, 'hardware_bridge: can/')), 30,
                 'drive summaries')
