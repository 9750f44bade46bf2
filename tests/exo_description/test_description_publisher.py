"""The description_publisher node: latched URDF for late subscribers, markers from joint_states."""
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from exo_description import load_robot
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import arrays_to_joint_state


def _marker(msg, ns):
    return next((m for m in msg.markers if m.ns == ns), None)


def _end_of_chain(msg):
    m = _marker(msg, 'links')
    p = m.points[-1]
    return np.array([p.x, p.y, p.z])


@pytest.mark.ros
def test_urdf_reaches_a_late_joining_subscriber_and_markers_follow_joint_states(ros):
    robot = load_robot('cable4')
    ros.start('exo_description', 'description_publisher', params={'robot': 'cable4'})
    # the node is up once its first markers (published at start-up) arrive
    ros.wait_for_message(MarkerArray, topics.MARKERS, qos.STATE)
    # subscribe to the description only now, well after it was published
    late = ros.wait_for_message(String, topics.ROBOT_DESCRIPTION, qos.DESCRIPTION)
    assert late.data == robot.urdf_xml

    q = np.array([0.6, 0.4, 0.2, 0.9])
    target = robot.end_point(q)
    markers = ros.subscribe(MarkerArray, topics.MARKERS, qos.STATE)
    pub = ros.node.create_publisher(type(arrays_to_joint_state(['a'], [0.0])),
                                    topics.JOINT_STATES, qos.STATE)
    msg = arrays_to_joint_state(robot.joint_names, position=q)

    def moved():
        pub.publish(msg)
        return next((m for m in markers if np.allclose(_end_of_chain(m), target, atol=1e-9)),
                    None)

    got = ros.wait_for(moved, 30.0, 'markers at the published joint state')
    cables = _marker(got, 'cables')
    pts = [np.array([p.x, p.y, p.z]) for p in cables.points]
    lengths = np.linalg.norm(np.array(pts[1::2]) - np.array(pts[0::2]), axis=1)
    # 4 single-segment cables + 2 cables with two segments each
    assert len(lengths) == 8
    assert lengths.sum() == pytest.approx(robot.cable_lengths(q).sum(), abs=1e-9)


@pytest.mark.ros
def test_joint_states_with_wrong_names_are_reported_not_fatal(ros):
    proc = ros.start('exo_description', 'description_publisher', params={'robot': 'rehab4'})
    ros.wait_for_message(MarkerArray, topics.MARKERS, qos.STATE)
    diags = ros.subscribe(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
    pub = ros.node.create_publisher(type(arrays_to_joint_state(['a'], [0.0])),
                                    topics.JOINT_STATES, qos.STATE)
    bad = arrays_to_joint_state(['j1', 'j2', 'j3', 'j4'], position=[0.0] * 4)

    def reported():
        pub.publish(bad)
        return next((d for d in diags if d.status and d.status[0].level == b'\x02'), None)

    d = ros.wait_for(reported, 30.0, 'an ERROR diagnostic')
    assert 'unknown joint names' in d.status[0].message
    assert proc.returncode is None


@pytest.mark.ros
def test_an_unknown_robot_stops_the_node_with_a_reason(ros):
    proc = ros.start('exo_description', 'description_publisher', params={'robot': 'nope'})
    proc.expect_exit = True
    ros.wait_for(lambda: proc.returncode is not None, 30.0, 'the node to exit')
    assert proc.returncode != 0
    assert "'nope'" in proc.log()
