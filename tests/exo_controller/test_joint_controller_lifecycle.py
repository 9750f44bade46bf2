"""joint_controller as a managed node: configure, activate, deactivate, cleanup, shutdown."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from exo_description import load_robot
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import arrays_to_joint_state
from lifecycle_msgs.msg import Transition
from sensor_msgs.msg import JointState

pytestmark = pytest.mark.ros

CONTROLLER = 'joint_controller'

REHAB4 = load_robot('rehab4')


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

    assert ros.lifecycle_state(CONTROLLER) == 'unconfigured'
    ros.assert_quiet_after_now(diags, 'diagnostics before configure')
    assert ros.lifecycle_change(CONTROLLER, Transition.TRANSITION_CONFIGURE)
    assert ros.lifecycle_state(CONTROLLER) == 'inactive'
    ros.wait_for(lambda: len(diags) >= 3, 30, 'diagnostics of the configured loop')
    assert not cmds, 'joint_command while inactive'

    assert ros.lifecycle_change(CONTROLLER, Transition.TRANSITION_ACTIVATE)
    ros.wait_for(lambda: len(cmds) >= 20, 30, 'joint_command once active')
    g = REHAB4.gravity_torque(q)
    ros.wait_for(lambda: np.allclose(cmds[-1].effort, g, atol=1e-6), 30, 'the hold, ramped in')
    assert np.max(np.abs(cmds[0].effort)) < np.max(np.abs(g))          # it ramps in from 0

    assert ros.lifecycle_change(CONTROLLER, Transition.TRANSITION_DEACTIVATE)
    assert ros.lifecycle_state(CONTROLLER) == 'inactive'
    ros.assert_quiet_after_now(cmds, 'joint_command after deactivate')
    assert ros.lifecycle_change(CONTROLLER, Transition.TRANSITION_CLEANUP)
    assert ros.lifecycle_state(CONTROLLER) == 'unconfigured'
    ros.assert_quiet_after_now(diags, 'diagnostics after cleanup')
    assert ros.lifecycle_change(CONTROLLER, Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert ros.lifecycle_state(CONTROLLER) == 'finalized'
    assert 'Traceback' not in proc.log()
