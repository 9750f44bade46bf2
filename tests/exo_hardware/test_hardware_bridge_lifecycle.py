"""hardware_bridge as a managed node: every lifecycle transition, over DDS, in a real process."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import diagnostic_array_to_statuses
from lifecycle_msgs.msg import Transition
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

BRIDGE = 'hardware_bridge'

RAISED = [-0.8, 1.0, 0.3, 1.0]


def bridge_state(diags) -> str:
    found = [s for m in list(diags) for s in diagnostic_array_to_statuses(m)
             if s.name == 'hardware_bridge: bridge']
    return found[-1].values.get('state', '') if found else ''


def start(ros, **params):
    base = {'robot': 'rehab4', 'mode': 'sim', 'rate_hz': 50.0, 'command_timeout': 0.3,
            'initial_positions': RAISED, 'diagnostics_period': 0.2, 'autostart': False}
    base.update(params)
    proc = ros.start('exo_hardware', 'hardware_bridge', params=base)
    states = ros.subscribe(JointState, topics.JOINT_STATES, qos.STATE)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    return proc, states, diags


def test_every_transition_of_the_bridge_and_the_short_path_services_agree(ros):
    proc, states, diags = start(ros)
    assert ros.lifecycle_state(BRIDGE) == 'unconfigured'
    assert not states                                # nothing is open, nothing is published
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_CONFIGURE)
    assert ros.lifecycle_state(BRIDGE) == 'inactive'
    ros.wait_for(lambda: bridge_state(diags) == 'DISABLED', 30, 'DISABLED after configure')
    ros.wait_for(lambda: len(states) >= 3, 30, 'joint_states once configured')

    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_ACTIVATE)
    assert ros.lifecycle_state(BRIDGE) == 'active'
    ros.wait_for(lambda: bridge_state(diags) == 'ENABLED', 30, 'ENABLED after activate')
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_DEACTIVATE)
    assert ros.lifecycle_state(BRIDGE) == 'inactive'
    ros.wait_for(lambda: bridge_state(diags) == 'DISABLED', 30, 'DISABLED after deactivate')

    resp = ros.call_service(Trigger, '/hardware_bridge/enable')      # the short path
    assert resp.success, resp.message
    assert ros.lifecycle_state(BRIDGE) == 'active'
    resp = ros.call_service(Trigger, '/hardware_bridge/quick_stop')  # the bridge stops itself
    assert resp.success, resp.message
    ros.wait_for(lambda: ros.lifecycle_state(BRIDGE) == 'inactive', 30,
                 'the lifecycle to follow the stop')
    assert not ros.lifecycle_change(BRIDGE, Transition.TRANSITION_ACTIVATE)  # restart inhibit
    assert ros.lifecycle_state(BRIDGE) == 'inactive'
    assert ros.call_service(Trigger, '/hardware_bridge/reset_fault').success
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_ACTIVATE)
    resp = ros.call_service(Trigger, '/hardware_bridge/disable')     # the short path back
    assert resp.success, resp.message
    assert ros.lifecycle_state(BRIDGE) == 'inactive'

    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_CLEANUP)
    assert ros.lifecycle_state(BRIDGE) == 'unconfigured'
    ros.wait_for(lambda: 'backend closed' in proc.log(), 30, 'the backend to close')
    ros.assert_quiet_after_now(states, 'joint_states after cleanup')
    n = len(states)
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_CONFIGURE)  # again: a fresh backend
    ros.wait_for(lambda: len(states) >= n + 3, 30, 'joint_states after the second configure')
    np.testing.assert_allclose(states[-1].position, RAISED, atol=0.05)
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert ros.lifecycle_state(BRIDGE) == 'finalized'


def test_configure_on_an_unreachable_can_bus_fails_and_stays_unconfigured(ros):
    proc, states, diags = start(ros, mode='can', emulate=False,
                                **{'can.interface': 'socketcan', 'can.channel': 'nocan0'})
    assert ros.lifecycle_state(BRIDGE) == 'unconfigured'
    assert not ros.lifecycle_change(BRIDGE, Transition.TRANSITION_CONFIGURE)
    assert ros.lifecycle_state(BRIDGE) == 'unconfigured'
    ros.wait_for(lambda: 'configure failed' in proc.log(), 30, 'the reason in the log')
    assert 'nocan0' in next(l for l in proc.log().splitlines() if 'configure failed' in l)
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)  # from there
    assert ros.lifecycle_state(BRIDGE) == 'finalized'


def test_shutdown_while_active_disables_the_drives_and_closes_the_backend(ros):
    proc, states, diags = start(ros, autostart=True)        # a plain start: configured
    assert ros.lifecycle_state(BRIDGE) == 'inactive'
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_ACTIVATE)
    ros.wait_for(lambda: bridge_state(diags) == 'ENABLED', 30, 'ENABLED after activate')
    assert ros.lifecycle_change(BRIDGE, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert ros.lifecycle_state(BRIDGE) == 'finalized'
    ros.wait_for(lambda: 'backend closed: state=DISABLED' in proc.log(), 30,
                 'the backend closed, drives disabled')
