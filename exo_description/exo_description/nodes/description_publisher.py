"""description_publisher: the URDF on `robot_description` and RViz markers of links and cables.

Publishes the robot's URDF once (std_msgs/String, transient local, so late subscribers get it)
and, for every `joint_states` message (at most `marker_rate_hz`), a visualization_msgs/MarkerArray
on `robot_markers`: the link chain (joint origins to the end point), the joints, and for
cable-driven robots each cable from its motor through its eyelets to its anchor. The markers of
the latest joint state are republished every `republish_period_s` (q = 0 until one arrives), so
a viewer that starts later still sees the arm. Malformed joint states are logged (throttled) and
reported on `diagnostics` (at most twice a second), never fatal.
"""
from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA, String
from visualization_msgs.msg import Marker, MarkerArray

from exo_description import ModelError, load_robot
from exo_msgs_py import qos, topics
from exo_msgs_py.cli import node_help, wants_help
from exo_msgs_py.node import spin
from exo_msgs_py.conversions import (Level, Status, joint_state_to_arrays,
                                     statuses_to_diagnostic_array)
from exo_msgs_py.errors import MessageError

__all__ = ['DescriptionPublisher', 'PARAMETERS', 'main', 'build_markers']


# name -> (default, description, read_only)
PARAMETERS = {
    'robot': ('rehab4', 'robot name (cable4, industrial6, rehab4) or path of a URDF file', True),
    'cable_geometry': ('', "cable geometry YAML for a URDF path (empty: the built-in robot's "
                           'own)', True),
    'frame_id': ('base_link', 'frame of the markers (the URDF root link)', False),
    'marker_rate_hz': (30.0, 'highest rate at which joint_states update the markers [Hz]', False),
    'republish_period_s': (1.0, 'period of republishing the last markers [s] (0: never)', False),
}


def _point(p: np.ndarray) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def build_markers(robot, q: np.ndarray, frame_id: str, stamp) -> MarkerArray:
    """Markers of the robot at q: 'links' (LINE_STRIP), 'joints' (SPHERE_LIST), 'cables'."""
    chain = [robot.frame_position(q, name) for name in robot.joint_names]
    chain.append(robot.end_point(q))
    out = MarkerArray()

    def marker(ns: str, kind: int, scale: float, color: tuple) -> Marker:
        m = Marker()
        m.header.frame_id = frame_id
        m.header.stamp = stamp
        m.ns = ns
        m.id = 0
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = scale
        m.color = ColorRGBA(r=color[0], g=color[1], b=color[2], a=1.0)
        out.markers.append(m)
        return m

    links = marker('links', Marker.LINE_STRIP, 0.02, (0.6, 0.6, 0.65))
    links.points = [_point(p) for p in chain]
    joints = marker('joints', Marker.SPHERE_LIST, 0.04, (0.2, 0.4, 0.9))
    joints.points = [_point(p) for p in chain]
    if robot.is_cable_driven:
        cables = marker('cables', Marker.LINE_LIST, 0.004, (0.9, 0.3, 0.1))
        for pts in robot.cable_points(q):
            for a, b in zip(pts[:-1], pts[1:]):
                cables.points += [_point(a), _point(b)]
    return out


class DescriptionPublisher(Node):
    """Publishes the URDF (latched) and markers driven by joint_states."""

    def __init__(self) -> None:
        super().__init__('description_publisher')
        for name, (default, text, read_only) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text,
                                                                      read_only=read_only))
        name = self.get_parameter('robot').value
        geometry = self.get_parameter('cable_geometry').value or None
        self.frame_id = self.get_parameter('frame_id').value
        rate = float(self.get_parameter('marker_rate_hz').value)
        republish_s = float(self.get_parameter('republish_period_s').value)
        self.min_period_s = 1.0 / rate if rate > 0 else 0.0
        self.robot = load_robot(name, cable_geometry=geometry)
        self.description_pub = self.create_publisher(String, topics.ROBOT_DESCRIPTION,
                                                     qos.DESCRIPTION)
        self.markers_pub = self.create_publisher(MarkerArray, topics.MARKERS, qos.STATE)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self.create_subscription(JointState, topics.JOINT_STATES, self.on_joint_states,
                                 qos.STATE)
        self.description_pub.publish(String(data=self.robot.urdf_xml))
        self.last_markers_s = -float('inf')
        self.last_diag_s = -float('inf')
        self.q = np.clip(np.zeros(self.robot.nq), self.robot.lower, self.robot.upper)
        self.publish_markers(self.q)
        if republish_s > 0:
            self.create_timer(republish_s, lambda: self.publish_markers(self.q))
        self.get_logger().info(f'publishing {self.robot.name} ({self.robot.urdf_path}) on '
                               f'{topics.ROBOT_DESCRIPTION}, markers on {topics.MARKERS}')

    def publish_markers(self, q: np.ndarray) -> None:
        stamp = self.get_clock().now().to_msg()
        self.markers_pub.publish(build_markers(self.robot, q, self.frame_id, stamp))
        self.last_markers_s = time.monotonic()

    def on_joint_states(self, msg: JointState) -> None:
        try:
            state = joint_state_to_arrays(msg, self.robot.joint_names)
            self.q = self.robot.check_q(state.position, 'joint_states.position')
        except (MessageError, ModelError) as err:
            self.get_logger().error(f'rejected joint_states: {err}', throttle_duration_sec=2.0)
            now_s = time.monotonic()
            if now_s - self.last_diag_s >= 0.5:
                self.last_diag_s = now_s
                status = Status(name='description_publisher', level=Level.ERROR,
                                message=f'rejected joint_states: {err}',
                                hardware_id=self.robot.name)
                stamp_ns = self.get_clock().now().nanoseconds
                self.diag_pub.publish(statuses_to_diagnostic_array([status], stamp_ns))
            return
        if time.monotonic() - self.last_markers_s >= self.min_period_s:
            self.publish_markers(self.q)


def print_help(args=None) -> int:
    """Usage with every parameter and its default; exit code 0."""
    return node_help('exo_description', 'description_publisher', __doc__.split('\n\n')[0],
                     [(name, default, text) for name, (default, text, _) in PARAMETERS.items()])


def main(args=None) -> None:
    if wants_help(args):
        raise SystemExit(print_help(args))
    spin(DescriptionPublisher, 'description_publisher', args, start_errors=(ModelError,), exit_code=1)


if __name__ == '__main__':
    main()
