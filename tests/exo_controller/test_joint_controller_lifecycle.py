"""joint_controller as a managed node: configure, activate, deactivate, cleanup, shutdown."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_description import load_robot
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import arrays_to_joint_state
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros

REHAB4 = load_robot('rehab4')


def lifecycle(ros) -> str:
    return ros.call_service(GetState, '/joint_controller/get_state').current_state.label


def change(ros, transition_id: int) -> bool:
    req = ChangeState.Request()
    req.transition.id = transition_id
    return ros.call_service(ChangeState, '/joint_controller/change_state', req).success


def wait_quiet(ros, stream, what: str) -> None:
    """No message of `stream` is stamped later than now, over the next 0.5 s of the test's
    clock (messages already on their way may still arrive: the stamps tell them apart)."""
    clock = ros.node.get_clock()
    t0 = clock.now().nanoseconds
    ros.wait_for(lambda: clock.now().nanoseconds - t0 > 500_000_000, 30, '0.5 s to pass')
    late = [m for m in list(stream)
            if m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec > t0]
    assert not late, f'{what}: {len(late)} stamped after it'


def test_commands_flow_only_while_active_and_every_transition_answers(ros):
    proc = ros.start('exo_controller', 'joint_controller',
                     params={'robot': 'rehab4', 'law': 'computed_torque', 'rate_hz': 50.0,
                             'autostart': False})
    q = np.deg2rad([-30.0, 40.0, 10.0, 60.0])
    node = ros.node
    state_pub = node.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
    node.create_timer(0.02, lambda: state_pub.publish(arrays_to_joint_state(
        list(REHAB4.joint_names), q, np.zeros(4), stamp_ns=node.get_clock().now().nanoseconds)))
    cmds = ros.subscribe(JointState, topics.JOINT_COMMAND, qos.COMMAND)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)

    assert lifecycle(ros) == 'unconfigured'
    wait_quiet(ros, diags, 'diagnostics before configure')
    assert change(ros, Transition.TRANSITION_CONFIGURE)
    assert lifecycle(ros) == 'inactive'
    ros.wait_for(lambda: len(diags) >= 3, 30, 'diagnostics of the configured loop')
    assert not cmds, 'joint_command while inactive'

    assert change(ros, Transition.TRANSITION_ACTIVATE)
    ros.wait_for(lambda: len(cmds) >= 20, 30, 'joint_command once active')
    g = REHAB4.gravity_torque(q)
    ros.wait_for(lambda: np.allclose(cmds[-1].effort, g, atol=1e-6), 30, 'the hold, ramped in')
    assert np.max(np.abs(cmds[0].effort)) < np.max(np.abs(g))          # it ramps in from 0

    assert change(ros, Transition.TRANSITION_DEACTIVATE)
    assert lifecycle(ros) == 'inactive'
    wait_quiet(ros, cmds, 'joint_command after deactivate')
    assert change(ros, Transition.TRANSITION_CLEANUP)
    assert lifecycle(ros) == 'unconfigured'
    wait_quiet(ros, diags, 'diagnostics after cleanup')
    assert change(ros, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert lifecycle(ros) == 'finalized'
    assert 'Traceback' not in proc.log()
