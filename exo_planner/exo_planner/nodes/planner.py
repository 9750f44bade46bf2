"""`planner` node: turns goals into joint trajectories (ZD, SNDF, polynomial-nullspace).

Subscribes `joint_states` (the latest is the start), `goal_path` (nav_msgs/Path, pose stamps
are the times), `goal_joint` (JointState positions by name), `goal_point` (PointStamped).
Publishes `joint_trajectory` (positions, velocities, accelerations, time_from_start; QoS PLAN),
`planned_path` (the plan's end-point path) and `diagnostics` (status and metrics).
Service `~/plan_circle` (std_srvs/Trigger): ZD-track the circle of the `circle.*` parameters
(by default through the current end point; paper 000's test path).
A goal that cannot be planned (no or stale joint state, NaN, unknown joint, outside limits,
unreachable, a goal_point or goal_path in a frame other than `frame_id` (base_link; an empty
frame_id means it), path not followable within the limits, infeasible tensions) is logged
with its reason and reported as a diagnostics ERROR; no trajectory is published for it. A
planned goal is logged once (INFO) with its method, points and duration.
Which method serves which goal: see `exo_planner.planner_core`.
"""
from __future__ import annotations

import time
from pathlib import Path as FsPath
from typing import Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from exo_msgs_py import qos, realtime, topics
from exo_msgs_py.cli import node_help, wants_help
from exo_msgs_py.node import spin
from exo_msgs_py.conversions import (Level, Status, arrays_to_path, arrays_to_trajectory,
                                     joint_state_to_arrays, ns_to_time, path_to_arrays,
                                     point_stamped_to_array, restamp_path,
                                     statuses_to_diagnostic_array)
from exo_msgs_py.errors import ExoError
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from ..errors import PlannerError, PlannerInputError
from ..planner_core import CircleConfig, PlannerConfig, PlannerCore
from ..zd import ZDOptions

__all__ = ['PlannerNode', 'main', 'PARAMETERS']

# name: (default, description); defaults mirror config/planner.yaml
PARAMETERS = {
    'robot': ('industrial6', 'exo_description robot name or URDF path'),
    'method': ('zd', 'zd | sndf | poly_nullspace: how point goals are planned (paths use ZD)'),
    'frame_id': ('base_link', 'frame of planned_path and of accepted goal_path/goal_point'),
    'gamma': (100.0, 'ZD gain [1/s] (paper 000, Eq. 6)'),
    'activation': ('linear', 'ZD activation: linear | power_sigmoid | sinh'),
    'activation_p': (3.0, 'power_sigmoid exponent p'),
    'activation_xi': (4.0, 'power_sigmoid / sinh steepness xi'),
    'pe_constraint': (True, 'add the potential-energy row (off = the paper baseline)'),
    'rate_hz': (100.0, 'output sample rate of joint_trajectory [Hz]'),
    'substeps': (10, 'RK4 steps per output sample'),
    'limit_gain': (20.0, 'rate [1/s] at which a joint may approach its limit per rad of distance'),
    'limit_margin_rad': (0.0, 'distance kept from the URDF joint limits [rad]'),
    'velocity_scale': (1.0, 'fraction of the URDF velocity limits ZD may use'),
    'duration_s': (0.0, 'point-to-point duration [s]; 0 = from the velocity limits'),
    'min_duration_s': (1.0, 'shortest automatic point-to-point duration [s]'),
    'p2p_velocity_scale': (0.5, 'fraction of the velocity limits an automatic duration uses'),
    'zero_end_velocity': (False, 'SNDF: zero speed at both ends (shifted density)'),
    'poly.samples': (200, 'feasibility samples of the polynomial (paper 002: 200)'),
    'poly.k_min': (-400.0, 'lower bound of the nullspace parameter k'),
    'poly.k_max': (400.0, 'upper bound of the nullspace parameter k'),
    'poly.max_evaluations': (300, 'candidate k vectors the search may evaluate'),
    'poly.margin_target': (10.0, 'tension margin [N] worth moving k away from 0 for; once met the '
                                 'plan stays nearest the plain polynomial (< 0: maximise margin)'),
    'feasibility.t_min': (-1.0, 'cable tension lower bound [N]; < 0 = the robot\'s own'),
    'feasibility.t_max': (-1.0, 'cable tension upper bound [N]; < 0 = the robot\'s own'),
    'max_start_offset_m': (0.01, 'largest distance [m] of a path start from the end point'),
    'start_delay_s': (0.5, 'a plan is due this long after it is published [s] (its header stamp), '
                           'so that a controller has it before its first point'),
    'dds_realtime_priority': (20, 'SCHED_FIFO priority of the DDS threads only (0 = off): at '
                                  'normal priority, beside the real-time loops, a plan\'s '
                                  'repair was starved and reached the controller late'),
    'joint_state_timeout_s': (2.0, 'a start joint state older than this is stale [s]; 0 = never'),
    'circle.radius_m': (0.10, 'radius of the ~/plan_circle circle [m]'),
    'circle.plane': ('xy', 'plane of the circle: xy | xz | yz'),
    'circle.period_s': (10.0, 'period of the circle [s]'),
    'circle.duration_s': (10.0, 'duration of the circle plan [s]'),
    'circle.phase_rad': (0.0, 'phase of the start point on the circle [rad]'),
    'circle.centre': ([0.0], '[x, y, z] centre [m]; other lengths = through the end point'),
}

_NAME = 'planner'


class PlannerNode(Node):
    """Plans on every goal from the latest joint state; see the module docstring."""

    def __init__(self) -> None:
        super().__init__(_NAME)
        p = self._declare_parameters()
        from exo_description import load_robot
        self.robot = load_robot(p['robot'])
        self.frame_id = p['frame_id']
        self.state_timeout_s = float(p['joint_state_timeout_s'])
        self.start_delay_ns = int(round(float(p['start_delay_s']) * 1e9))
        if not 0 <= self.start_delay_ns <= 10_000_000_000:
            raise PlannerInputError(f"start_delay_s={p['start_delay_s']} must be in [0, 10] s")
        prio = p['dds_realtime_priority']
        if isinstance(prio, bool) or not isinstance(prio, int) or not 0 <= prio <= 99:
            raise PlannerInputError(f'dds_realtime_priority={prio!r} must be an integer in '
                                    '0..99 (0 = off)')
        centre = list(p['circle.centre'])
        config = PlannerConfig(
            method=p['method'],
            zd=ZDOptions(gamma=p['gamma'], activation=p['activation'],
                         activation_p=p['activation_p'], activation_xi=p['activation_xi'],
                         pe_constraint=p['pe_constraint'], rate_hz=p['rate_hz'],
                         substeps=p['substeps'], limit_gain=p['limit_gain'],
                         limit_margin_rad=p['limit_margin_rad'],
                         velocity_scale=p['velocity_scale']),
            duration_s=p['duration_s'], min_duration_s=p['min_duration_s'],
            p2p_velocity_scale=p['p2p_velocity_scale'],
            zero_end_velocity=p['zero_end_velocity'],
            poly_samples=p['poly.samples'], poly_k_min=p['poly.k_min'],
            poly_k_max=p['poly.k_max'], poly_max_evaluations=p['poly.max_evaluations'],
            poly_margin_target=(float('inf') if p['poly.margin_target'] < 0
                                else p['poly.margin_target']),
            max_start_offset_m=p['max_start_offset_m'],
            circle=CircleConfig(radius_m=p['circle.radius_m'], plane=p['circle.plane'],
                                period_s=p['circle.period_s'],
                                duration_s=p['circle.duration_s'],
                                phase_rad=p['circle.phase_rad'],
                                centre=tuple(centre) if len(centre) == 3 else None))
        feasibility = None
        if config.method == 'poly_nullspace' and getattr(self.robot, 'is_cable_driven', False):
            from exo_controller.feasibility import TensionFeasibility
            t_min = p['feasibility.t_min'] if p['feasibility.t_min'] >= 0 else None
            t_max = p['feasibility.t_max'] if p['feasibility.t_max'] >= 0 else None
            feasibility = TensionFeasibility(self.robot, t_min=t_min, t_max=t_max)
        self.core = PlannerCore(self.robot, config, feasibility)
        self._q: Optional[np.ndarray] = None
        self._q_time = 0.0
        self.pub_traj = self.create_publisher(JointTrajectory, topics.JOINT_TRAJECTORY, qos.PLAN)
        self.pub_path = self.create_publisher(Path, topics.PLANNED_PATH, qos.PLAN)
        self.pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                              qos.DIAGNOSTICS)
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, qos.STATE)
        self.create_subscription(Path, topics.GOAL_PATH, self._on_path, qos.GOAL)
        self.create_subscription(JointState, topics.GOAL_JOINT, self._on_joint, qos.GOAL)
        self.create_subscription(PointStamped, topics.GOAL_POINT, self._on_point, qos.GOAL)
        self.create_service(Trigger, '~/plan_circle', self._on_plan_circle)
        self._diag(Level.OK, f'ready: robot {self.robot.name}, method {config.method}; '
                             'waiting for a goal')
        self.get_logger().info(f'planner ready for {self.robot.name} (method {config.method})')

    def _declare_parameters(self) -> dict:
        """Declare every parameter once; values are cast to the type of their default, so an
        integer in a YAML file (gamma: 100) works where a float is meant."""
        values = {}
        for name, (default, text) in PARAMETERS.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=text, read_only=True, dynamic_typing=True))
            raw = self.get_parameter(name).value
            try:
                if isinstance(default, bool):
                    if not isinstance(raw, bool):
                        raise TypeError(f'{raw!r} is not a bool')
                    values[name] = raw
                elif isinstance(default, (int, float, str)):
                    values[name] = type(default)(raw)
                else:
                    values[name] = [float(v) for v in raw]
            except (TypeError, ValueError) as err:
                raise PlannerInputError(f'parameter {name}={raw!r}: expected '
                                        f'{type(default).__name__} ({err})') from err
        return values

    # -- inputs --------------------------------------------------------------------------------
    def _on_state(self, msg: JointState) -> None:
        try:
            arrays = joint_state_to_arrays(msg, self.robot.joint_names)
        except ExoError as err:
            self.get_logger().warn(f'joint_states rejected: {err}', throttle_duration_sec=5.0)
            return
        self._q = arrays.position
        self._q_time = time.monotonic()

    def _start(self) -> np.ndarray:
        if self._q is None:
            raise PlannerError('no joint state received yet on joint_states; '
                               'the start of a plan is the latest joint state')
        age = time.monotonic() - self._q_time
        if self.state_timeout_s > 0 and age > self.state_timeout_s:
            raise PlannerError(f'latest joint state is {age:.1f} s old '
                               f'(joint_state_timeout_s={self.state_timeout_s})')
        return self._q.copy()

    def _check_frame(self, frame_id: str, what: str) -> None:
        """Goals are in the planner's frame (the robot's base_link); empty frame_id means it."""
        if frame_id and frame_id != self.frame_id:
            raise PlannerError(f'{what} is in frame {frame_id!r} but the planner plans in '
                               f'{self.frame_id!r} (an empty frame_id means {self.frame_id!r})')

    def _on_path(self, msg: Path) -> None:
        def plan():
            arrays = path_to_arrays(msg)
            self._check_frame(arrays.frame_id, 'goal_path')
            return self.core.plan_path(self._start(), arrays.times_s, arrays.positions)
        self._handle('goal_path', plan)

    def _on_joint(self, msg: JointState) -> None:
        def plan():
            target = joint_state_to_arrays(msg, self.robot.joint_names).position
            return self.core.plan_joint(self._start(), target)
        self._handle('goal_joint', plan)

    def _on_point(self, msg: PointStamped) -> None:
        def plan():
            self._check_frame(msg.header.frame_id, 'goal_point')
            return self.core.plan_point(self._start(), point_stamped_to_array(msg))
        self._handle('goal_point', plan)

    def _on_plan_circle(self, request, response):
        response.success = self._handle('circle', lambda: self.core.plan_circle(self._start()))
        response.message = self._last_message
        return response

    # -- planning and outputs -----------------------------------------------------------------
    def _handle(self, goal: str, plan_fn) -> bool:
        started = time.monotonic()
        try:
            plan = plan_fn()
        except (ExoError, ValueError) as err:
            return self._reject(goal, str(err))
        except Exception as err:  # a bug must not kill the node; report it
            return self._reject(goal, f'planning failed unexpectedly: {err!r}')
        plan_time = time.monotonic() - started
        values = {'goal': goal, 'method': plan.method, 'status': plan.status.value,
                  'points': str(plan.times_s.size), 'duration_s': f'{plan.duration_s:.4f}',
                  'plan_time_s': f'{plan_time:.3f}'}
        values.update({k: f'{v:.6g}' for k, v in plan.metrics.items()})
        if not plan.ok:
            return self._reject(goal, f'{plan.status.value}: {plan.message}', values)
        try:
            traj = arrays_to_trajectory(plan.joint_names, plan.times_s, plan.positions,
                                        plan.velocities, plan.accelerations)
            path = arrays_to_path(plan.times_s, plan.end_points, self.frame_id)
        except ExoError as err:
            return self._reject(goal, f'plan failed validation: {err}', values)
        # stamped only now: building and checking the messages took 0.25-0.71 s of wall time
        # for a planner starved by the real-time loops, and that came out of the start delay
        stamp_ns = self.get_clock().now().nanoseconds + self.start_delay_ns
        traj.header.stamp = ns_to_time(stamp_ns)
        # a subscriber not yet matched gets the plan (transient local) only when it matches,
        # possibly after its start: such a late plan is rejected as stale by the controller
        matched = self.pub_traj.get_subscription_count()
        values['subscribers'] = str(matched)
        self.pub_traj.publish(traj)
        self.pub_path.publish(restamp_path(path, stamp_ns))
        level = Level.OK if plan.status.value == 'ok' else Level.WARN
        self._last_message = (f'{goal}: planned {plan.method}, {plan.times_s.size} points over '
                              f'{plan.duration_s:.3f} s ({plan.message}); published to '
                              f'{matched} matched subscriber{"" if matched == 1 else "s"}')
        if not matched:
            self._last_message += (' (none yet: one that matches later gets it late and may '
                                   'reject it as stale)')
        self._diag(level, self._last_message, values)
        (self.get_logger().info if matched else self.get_logger().warn)(self._last_message)
        return True

    def _reject(self, goal: str, reason: str, values: Optional[dict] = None) -> bool:
        self._last_message = f'{goal} rejected: {reason}'
        self.get_logger().error(self._last_message, throttle_duration_sec=1.0)
        self._diag(Level.ERROR, self._last_message, dict(values or {}, goal=goal))
        return False

    def _diag(self, level: Level, message: str, values: Optional[dict] = None) -> None:
        status = Status(name=f'{self.get_name()}: plan', level=level, message=message,
                        hardware_id=self.robot.name, values=values or {})
        self.pub_diag.publish(statuses_to_diagnostic_array(
            [status], self.get_clock().now().nanoseconds))

    _last_message = ''


def config_dir() -> FsPath:
    """exo_planner's config folder (source tree, else the installed share)."""
    here = FsPath(__file__).resolve().parent.parent.parent / 'config'
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory
    return FsPath(get_package_share_directory('exo_planner')) / 'config'


def print_help(args=None) -> int:
    """Usage with every parameter and its default; exit code 0."""
    rows = [(name, default, text) for name, (default, text) in PARAMETERS.items()]
    return node_help('exo_planner', _NAME, __doc__.split('\n\n')[0], rows,
                     f'built-in defaults; {config_dir() / "planner.yaml"} holds the same values '
                     'as a --params-file template')


def main(args=None) -> None:
    if wants_help(args):
        raise SystemExit(print_help(args))
    def build() -> PlannerNode:
        node = PlannerNode()
        prio = node.get_parameter('dds_realtime_priority').value
        realtime.apply_logged(node.get_logger(), prio, lock_memory=False,
                              threads=realtime.DDS_THREADS)
        return node
    spin(build, _NAME, args, start_errors=(ExoError,), exit_code=2)


if __name__ == '__main__':
    main()
