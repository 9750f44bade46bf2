"""hardware_bridge as a managed node: every lifecycle transition, over DDS, in a real process."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import diagnostic_array_to_statuses
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

pytestmark = pytest.mark.ros

RAISED = [-0.8, 1.0, 0.3, 1.0]


def lifecycle(ros) -> str:
    return ros.call_service(GetState, '/hardware_bridge/get_state').current_state.label


def change(ros, transition_id: int) -> bool:
    req = ChangeState.Request()
    req.transition.id = transition_id
    return ros.call_service(ChangeState, '/hardware_bridge/change_state', req).success


def bridge_state(diags) -> str:
    found = [s for m in list(diags) for s in diagnostic_array_to_statuses(m)
             if s.name == 'hardware_bridge: bridge']
    return found[-1].values.get('state', '') if found else ''


def quiet_after(ros, stream, what: str) -> None:
    """No message of `stream` is stamped later than now, over the next 0.5 s of the test's
    clock (messages already on their way may still arrive: the stamps tell them apart)."""
    clock = ros.node.get_clock()
    t0 = clock.now().nanoseconds
    ros.wait_for(lambda: clock.now().nanoseconds - t0 > 500_000_000, 30, '0.5 s to pass')
    late = [m for m in list(stream)
            if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec > t0]
    assert not late, f'{what}: {len(late)} stamped after it'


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
    assert lifecycle(ros) == 'unconfigured'
    assert not states                                # nothing is open, nothing is published
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    assert lifecycle(ros) == 'inactive'
    ros.wait_for(lambda: bridge_state(diags) == 'DISABLED', 30, 'DISABLED after configure')
    ros.wait_for(lambda: len(states) >= 3, 30, 'joint_states once configured')

    assert change(ros, Transition.TRANSITION_ACTIVATE)
    assert lifecycle(ros) == 'active'
    ros.wait_for(lambda: bridge_state(diags) == 'ENABLED', 30, 'ENABLED after activate')
    assert change(ros, Transition.TRANSITION_DEACTIVATE)
    assert lifecycle(ros) == 'inactive'
    ros.wait_for(lambda: bridge_state(diags) == 'DISABLED', 30, 'DISABLED after deactivate')

    resp = ros.call_service(Trigger, '/hardware_bridge/enable')      # the short path
    assert resp.success, resp.message
    assert lifecycle(ros) == 'active'
    resp = ros.call_service(Trigger, '/hardware_bridge/quick_stop')  # the bridge stops itself
    assert resp.success, resp.message
    ros.wait_for(lambda: lifecycle(ros) == 'inactive', 30, 'the lifecycle to follow the stop')
    assert not change(ros, Transition.TRANSITION_ACTIVATE)            # restart inhibit
    assert lifecycle(ros) == 'inactive'
    assert ros.call_service(Trigger, '/hardware_bridge/reset_fault').success
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    resp = ros.call_service(Trigger, '/hardware_bridge/disable')     # the short path back
    assert resp.success, resp.message
    assert lifecycle(ros) == 'inactive'

    assert change(ros, Transition.TRANSITION_CLEANUP)
    assert lifecycle(ros) == 'unconfigured'
    ros.wait_for(lambda: 'backend closed' in proc.log(), 30, 'the backend to close')
    quiet_after(ros, states, 'joint_states after cleanup')
    n = len(states)
    assert change(ros, Transition.TRANSITION_CONFIGURE)        # configure again: a fresh backend
    ros.wait_for(lambda: len(states) >= n + 3, 30, 'joint_states after the second configure')
    np.testing.assert_allclose(states[-1].position, RAISED, atol=0.05)
    assert change(ros, Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert lifecycle(ros) == 'finalized'


def test_configure_on_an_unreachable_can_bus_fails_and_stays_unconfigured(ros):
    proc, states, diags = start(ros, mode='can', emulate=False,
                                **{'can.interface': 'socketcan', 'can.channel': 'nocan0'})
    assert lifecycle(ros) == 'unconfigured'
    assert not change(ros, Transition.TRANSITION_CONFIGURE)
    assert lifecycle(ros) == 'unconfigured'
    ros.wait_for(lambda: 'configure failed' in proc.log(), 30, 'the reason in the log')
    assert 'nocan0' in next(l for l in proc.log().splitlines() if 'configure failed' in l)
    assert change(ros, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)   # shutdown from there
    assert lifecycle(ros) == 'finalized'


def test_shutdown_while_active_disables_the_drives_and_closes_the_backend(ros):
    proc, states, diags = start(ros, autostart=True)        # a plain start: configured
    assert lifecycle(ros) == 'inactive'
    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.wait_for(lambda: bridge_state(diags) == 'ENABLED', 30, 'ENABLED after activate')
    assert change(ros, Transition.TRANSITION_ACTIVE_SHUTDOWN)
    assert lifecycle(ros) == 'finalized'
    ros.wait_for(lambda: 'backend closed: state=DISABLED' in proc.log(), 30,
                 'the backend closed, drives disabled')
