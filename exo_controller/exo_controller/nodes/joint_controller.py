"""joint_controller node: runs one control law for an arm on every joint state (and on a timer
at `rate_hz` between states).

Subscribes `joint_states` (STATE), `joint_trajectory` (PLAN), and `goal_point` (GOAL) under law
vsdh only (otherwise a goal is the planner's, and must not disturb the trajectory followed). A
goal_point must be in base_link (an empty frame_id means base_link) and reachable within the
joint limits (the robot's IK); otherwise it is logged, reported as a diagnostics ERROR, and the
arm holds its measured position (the previous reference is dropped) until a valid goal or
trajectory arrives. An accepted goal is logged once (INFO). The node publishes `joint_command`
(COMMAND: effort, or position + velocity for law `position`) and `diagnostics`; before the
first joint state it publishes no command, and logs INFO (waiting) for `state_wait_s`, then one
ERROR. All per-cycle
logic lives in `exo_controller.joint_control.JointControlLoop`; this module declares parameters,
converts messages and wires topics. Defaults come from `config/joint_controller_<robot>.yaml`
(installed to share/exo_controller/config); any parameter given at start overrides them.
Deadlines use a monotonic clock (receive times); trajectory header stamps are ROS time and are
mapped onto it at receipt.
"""
from __future__ import annotations

import array
import math
import time
from typing import Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from exo_msgs_py import qos, realtime, topics
from exo_msgs_py.cli import node_help, ros_parameter, wants_help
from exo_msgs_py.node import spin
from exo_msgs_py.conversions import (Level, Status, arrays_to_joint_state, joint_state_to_arrays,
                                     point_stamped_to_array, statuses_to_diagnostic_array,
                                     trajectory_to_arrays)
from exo_msgs_py.errors import ExoError, MessageError

from exo_description import UnreachableError

from exo_controller.errors import ControllerError
from exo_controller.joint_control import (PARAMETERS, RUNTIME_FIXED, GoalInput, JointControlLoop,
                                          Law, LoopParams, RejectedInput, StateInput,
                                          TrajectoryInput, config_dir, load_defaults)

# parameter -> description (every parameter of the node, declared in one place)
DESCRIPTIONS = {
    'law': 'control law: vsdh, pd_gravity, computed_torque or position',
    'pd_gravity.kp': 'PD+gravity proportional gains per joint [N m/rad] (paper 002 Eq. 11)',
    'pd_gravity.kd': 'PD+gravity derivative gains per joint [N m s/rad]',
    'computed_torque.kp': 'computed-torque proportional gains per joint [1/s^2] (paper 002 Eq. 11)',
    'computed_torque.kd': 'computed-torque derivative gains per joint [1/s]',
    'computed_torque.ki': 'computed-torque integral gains per joint [1/s^3] (0 = off; < kp kd)',
    'computed_torque.integral_limit': 'computed-torque anti-windup: |integral of the error| '
                                      'per joint [rad s]',
    'vsdh.damping': 'VSDH joint damping C per joint [N m s/rad] (paper 001 Eq. 19)',
    'vsdh.stiffness': 'VSDH stiffness K: 3 values Cartesian [N/m] or one per joint (joint side)',
    'vsdh.lambda_mode': 'VSDH plane term: constraint (default), penalty, constant, none (Eq. 51)',
    'vsdh.lambda_gain': 'lambda_d for lambda_mode constant or penalty (paper 001: 50)',
    'vsdh.plane_omega': 'constraint mode: natural frequency of the plane-distance decay [rad/s] '
                        '(0 = 0.3 * rate_hz)',
    'vsdh.plane_zeta': 'constraint mode: damping ratio of the plane-distance decay',
    'vsdh.spring_saturation': 'the spring acts on dx clipped to this length [m] (0 = off)',
    'vsdh.posture_gain': 'null-space joint spring toward the middle of the joint ranges, per '
                         'joint [N m/rad] (0 = off, Eq. 19 as printed)',
    'hold.kp': 'safe law: position gains per joint holding the latched position [N m/rad]',
    'hold.kd': 'safe law: damping per joint [N m s/rad]',
    'htf_steps': 'HTF ramp length N in cycles (paper 001 Eq. 9: 2, 4, 6, 8, 10; 0 = off)',
    'htf_step_threshold': 'torque change per cycle [N m] that counts as a step to smooth',
    'vsd.enabled': 'virtual spring-damper softening on/off per joint (paper 001 Eqs. 1-5)',
    'vsd.j_m': 'VSD virtual motor inertia J_m [kg m^2]',
    'vsd.b_m': 'VSD virtual motor damping B_m [N m s/rad]',
    'vsd.k_s': 'VSD virtual spring stiffness k_s [N m/rad]',
    'vsd.b_s': 'VSD virtual damper B_s [N m s/rad]',
    'rate_hz': 'control loop rate [Hz]',
    'command_timeout': 'a joint state older than this [s] (receive time), or a trajectory that '
                       'started longer ago than this when it arrived, puts the arm into hold',
    'reference_timeout': 'streaming references: hold if no reference arrived for this long [s] '
                         '(0 = off: a trajectory is in force until its end, then its last point '
                         'is held)',
    'stream_rate_hz': 'law position: set-point rate to the drives [Hz] (paper 000: 20)',
    'delay_compensation': 'predict each joint state to the instant the command will act '
                          '(model + commanded torques + friction below), so the loop delay '
                          'does not destabilise the law',
    'delay_budget': 'unpredicted loop delay [s] the gains are sized for: damping acts over at '
                    'least this long, no joint-space spring mode is faster than 0.5/budget '
                    'rad/s (0 = gains as configured)',
    'command_delay': 'delay from a command to its application [s] used by the prediction '
                     '(< 0: as the bridge measures it, from its diagnostics)',
    'max_prediction': 'longest prediction [s]: a joint state further behind the command is '
                      'not extrapolated; no command is sent until a fresh one (the bridge '
                      'holds the arm by its command deadline)',
    'friction.viscous': "the arm's viscous joint friction per joint [N m s/rad], for the "
                        'prediction',
    'friction.coulomb': "the arm's Coulomb joint friction per joint [N m], for the prediction",
}


_ROBOT_DEFAULT = 'rehab4'
BASE_FRAME = 'base_link'        # the URDF root of every exo_description robot
_ROBOT_DESCRIPTION = 'robot name (exo_description)'
# node-side parameters (not JointControlLoop's): name -> (default, description)
NODE_PARAMETERS = {
    'diagnostics_rate_hz': (5.0, 'diagnostics publishing rate [Hz] (changes are published at '
                                 'once)'),
    'realtime_priority': (50, 'SCHED_FIFO priority of every thread of this process (1..99; '
                              '0 = off)'),
    'autostart': (True, 'configure and activate at start (a plain `ros2 run` commands at once); '
                        'false: start unconfigured and wait for the lifecycle transitions'),
    'state_wait_s': (5.0, 'start-up: no joint state yet is logged as INFO (waiting) for this '
                          'long, then as ERROR [s]'),
}


# gains and limits `ros2 param set` may change while the node runs; the rest shape the loop
TUNABLE = frozenset(name for name, field_name in PARAMETERS.items()
                    if name in DESCRIPTIONS and field_name not in RUNTIME_FIXED)


def _plain(value):
    """A parameter value as LoopParams takes it (ROS arrays arrive as array.array)."""
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        return tuple(value)
    return value


def _ros_value(name: str, value):
    """A default as the ROS parameter type the node declares (lists of floats, floats)."""
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list) and value and isinstance(value[0], (int, float)) \
            and not isinstance(value[0], bool):
        return [float(x) for x in value]
    if isinstance(value, int) and not isinstance(value, bool) and name != 'htf_steps':
        return float(value)
    return value


def parameter_table(robot_name: str) -> list:
    """Every parameter as (name, default, description), defaults from the robot's YAML file.

    The node declares exactly these, and `--help` prints them.
    """
    defaults = LoopParams()
    file_defaults = load_defaults(robot_name)
    table = [('robot', robot_name, _ROBOT_DESCRIPTION)]
    for name, desc in DESCRIPTIONS.items():
        table.append((name, _ros_value(name, file_defaults.get(
            name, getattr(defaults, PARAMETERS[name]))), desc))
    table += [(name, default, desc) for name, (default, desc) in NODE_PARAMETERS.items()]
    return table


class JointController(LifecycleNode):
    """Thin ROS wrapper around JointControlLoop, as a managed (lifecycle) node.

    configure builds the loop and its topics (the loop runs on every state, diagnostics go
    out); activate publishes joint_command, the torque ramped in along HTF; deactivate stops
    publishing it (the bridge then holds the arm by its command deadline); cleanup drops the
    loop. With `autostart` (the default) it configures and activates itself at start.
    """

    def __init__(self) -> None:
        super().__init__('joint_controller')
        self._entities: list = []
        self._active = False
        self.loop = None
        self._declare()
        if self.get_parameter('autostart').value:
            for trigger in (self.trigger_configure, self.trigger_activate):
                if trigger() is not TransitionCallbackReturn.SUCCESS:
                    raise self._configure_error or ControllerError(
                        'autostart: a lifecycle transition failed (see the log)')

    # -- lifecycle ---------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._configure_error = None
        try:
            self._build()
        except Exception as err:  # noqa: BLE001 - a failed transition, reported, never a crash
            self._configure_error = err
            self.get_logger().error(f'configure failed: {type(err).__name__}: {err}')
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.loop.ramp_in()
        self._active = True
        self.get_logger().info('active: publishing joint_command')
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._active = False
        self.get_logger().info('inactive: no joint_command (the bridge holds the arm by its '
                               'command deadline)')
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._teardown()

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._teardown()

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._teardown()

    def _teardown(self) -> TransitionCallbackReturn:
        self._active = False
        for entity in reversed(self._entities):
            for destroy in (self.destroy_timer, self.destroy_subscription,
                            self.destroy_publisher):
                if destroy(entity):
                    break
        self._entities = []
        self.loop = None
        return TransitionCallbackReturn.SUCCESS

    def _declare(self) -> None:
        robot_name = self.declare_parameter(
            'robot', _ROBOT_DEFAULT, ParameterDescriptor(read_only=True,
                                                         description=_ROBOT_DESCRIPTION)).value
        from exo_description import load_robot
        self.robot = load_robot(robot_name)
        values = {}
        for name, default, desc in parameter_table(robot_name)[1:]:
            tunable = name in TUNABLE
            values[name] = self.declare_parameter(
                name, default, ParameterDescriptor(
                    description=desc + ('' if tunable else ' (read-only: set at start)'),
                    read_only=not tunable, dynamic_typing=name in DESCRIPTIONS)).value
        self._values = {k: _plain(v) for k, v in values.items() if k in DESCRIPTIONS}
        self.params = LoopParams.from_mapping(self._values)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.names = tuple(self.robot.joint_names)
        self._configure_error: Optional[BaseException] = None

    def _build(self) -> None:
        """The loop and its topics and timer (configure)."""
        self.loop = JointControlLoop(self.robot, self.params)
        self._q_seed = None        # the latest measured q, the seed of the goal's IK check
        keep = self._entities.append
        self.cmd_pub = self.create_publisher(JointState, topics.JOINT_COMMAND, qos.COMMAND)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        keep(self.cmd_pub)
        keep(self.diag_pub)
        # depth 1: after a stall only the newest state is worth computing on
        keep(self.create_subscription(JointState, topics.JOINT_STATES, self._on_state,
                                      qos.LATEST))
        keep(self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                                      qos.DIAGNOSTICS))
        keep(self.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY,
                                      self._on_trajectory, qos.PLAN))
        if self.loop.law is Law.VSDH:
            keep(self.create_subscription(PointStamped, topics.GOAL_POINT, self._on_goal,
                                          qos.GOAL))
        self._diag_period_s = 1.0 / max(self.get_parameter('diagnostics_rate_hz').value, 1e-3)
        self._last_diag = (None, None, -1e9)
        self._state_wait_s = float(self.get_parameter('state_wait_s').value)
        if not self._state_wait_s >= 0.0:
            raise ControllerError(f'state_wait_s={self._state_wait_s} must be >= 0')
        self._started_s = time.monotonic()
        self._state_heard = False
        self._wait_logged = None      # None, 'info' or 'error': start-up wait for a state
        self._last_cycle_s = -1e9
        self.timer = self.create_timer(1.0 / self.params.rate_hz, self._on_timer)
        keep(self.timer)
        self.get_logger().info(f'{self.robot.name}: law {self.params.law} at {self.params.rate_hz} Hz, '
                               f'command_timeout {self.params.command_timeout_s} s')

    # -- runtime tuning ----------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        """`ros2 param set` of gains and limits: checked as at start, applied between cycles
        (the executor runs one callback at a time), the torque ramped along HTF."""
        updates = {p.name: _plain(p.value) for p in params if p.name in DESCRIPTIONS}
        if not updates:
            return SetParametersResult(successful=True)
        values = dict(self._values, **updates)
        try:
            candidate = LoopParams.from_mapping(values)
            changed = self.loop.retune(candidate) if self.loop is not None else []
        except (ExoError, TypeError, ValueError) as err:
            self.get_logger().warn(f'parameter change rejected, old values kept: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self._values, self.params = values, candidate
        if changed:
            self.get_logger().info('retuned at runtime: ' + ', '.join(
                f'{name}={updates[name]}' for name in updates))
        return SetParametersResult(successful=True)

    # -- inputs ------------------------------------------------------------------------
    def _reject(self, what: str, err: Exception) -> None:
        self.get_logger().error(f'rejected {what}: {err}', throttle_duration_sec=2.0)
        self.loop.set_reference(RejectedInput(what, str(err), time.monotonic()))

    def _on_state(self, msg: JointState) -> None:
        now = time.monotonic()
        self._state_heard = True
        try:
            arr = joint_state_to_arrays(msg, self.names, required=('position',))
        except ExoError as err:
            self._reject('state', err)
            return
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        # the measurement instant on the loop's monotonic time base (same host clock)
        stamp_s = (None if stamp_ns == 0 else
                   min(now, stamp_ns * 1e-9 + self._monotonic_minus_ros_s()))
        self.loop.set_state(StateInput(arr.position, arr.velocity, now, stamp_s=stamp_s))
        self._q_seed = arr.position
        self._cycle()     # on arrival: every command is made from the newest state

    def _monotonic_minus_ros_s(self) -> float:
        """time.monotonic() - ROS time [s], from the closest of three pairs of adjacent reads.

        Reading the two clocks apart (a monotonic time at arrival, the ROS time after decoding a
        301-point plan) put a preemption between them into the offset: a 70 ms stall there
        shifted a whole ZD circle by 70 ms, 6.4 mm off its plan."""
        best_gap, offset = math.inf, 0.0
        for _ in range(3):
            before = time.monotonic()
            ros_s = self.get_clock().now().nanoseconds * 1e-9
            after = time.monotonic()
            if after - before < best_gap:
                best_gap, offset = after - before, 0.5 * (before + after) - ros_s
        return offset

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        """The bridge's measured command-to-application delay feeds the prediction."""
        for st in msg.status:
            if not st.name.endswith(': command'):
                continue
            for kv in st.values:
                if kv.key == 'apply_delay_median_ms':
                    try:
                        self.loop.set_command_delay(float(kv.value) * 1e-3)
                    except ValueError:
                        pass
                    return

    def _on_trajectory(self, msg: JointTrajectory, info: dict) -> None:
        now, wall_ns = time.monotonic(), time.time_ns()
        try:
            arr = trajectory_to_arrays(msg, self.names)
            ref = TrajectoryInput.from_arrays(arr, now,
                                              clock_offset_s=self._monotonic_minus_ros_s())
        except ExoError as err:
            self._reject('reference', err)
            return
        self.loop.set_reference(ref)
        traj = ref.trajectory
        # where a late plan lost its time: in transit (DDS discovery, repairs) or waiting for
        # this node's executor
        sent_ns = info.get('source_timestamp') or 0
        received_ns = info.get('received_timestamp') or wall_ns
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        timing = (f'published {(received_ns - sent_ns) * 1e-9:.3f} s before it was received, '
                  f'taken {(wall_ns - received_ns) * 1e-9:.3f} s after that, its start '
                  f'{(stamp_ns - self.get_clock().now().nanoseconds) * 1e-9:+.3f} s from now')
        if self.loop.reference_error:
            self.get_logger().error(f'{self.loop.reference_error} ({timing})',
                                    throttle_duration_sec=2.0)
        else:
            self.get_logger().info(f'trajectory of {len(arr.times_s)} points, '
                                   f'{traj.duration_s:.2f} s: {timing}')

    def _on_goal(self, msg: PointStamped) -> None:
        """A VSDH target: in base_link (empty frame_id = base_link) and reachable, else hold."""
        now = time.monotonic()
        try:
            point = point_stamped_to_array(msg)
            frame = msg.header.frame_id
            if frame not in ('', BASE_FRAME):
                raise MessageError('header.frame_id', f'frame {frame!r} is not {BASE_FRAME!r}, '
                                   f'the only frame the controller takes (empty = {BASE_FRAME})')
            q_goal = self.robot.inverse_kinematics(point, q_seed=self._q_seed)
        except UnreachableError as err:
            self._reject_goal(f'goal_point {np.round(point, 4).tolist()} m is not reachable '
                              f'within the joint limits: {err}', now)
            return
        except ExoError as err:
            self._reject_goal(f'goal_point: {err}', now)
            return
        self.loop.set_reference(GoalInput(point, now))
        self.get_logger().info(f'goal_point accepted: {np.round(point, 4).tolist()} m in '
                               f'{BASE_FRAME}, reachable (IK q = '
                               f'{np.round(q_goal, 3).tolist()} rad)')

    def _reject_goal(self, reason: str, now: float) -> None:
        """Every rejected goal is logged (goals are rare; no throttle); the loop then holds."""
        self.get_logger().error(f'rejected {reason}; holding')
        self.loop.set_reference(RejectedInput('reference', reason, now))

    # -- the cycle -------------------------------------------------------------------------
    def _on_timer(self) -> None:
        """Between joint states (a slower bridge, a lost state) the loop still runs at rate_hz."""
        if time.monotonic() - self._last_cycle_s >= 0.75 / self.params.rate_hz:
            self._cycle()

    def _cycle(self) -> None:
        self._last_cycle_s = now = time.monotonic()
        stamp_ns = self.get_clock().now().nanoseconds
        try:
            cmd, statuses = self.loop.step(now)
        except Exception as err:  # never let a cycle kill the node: report and publish nothing
            self.get_logger().error(f'control cycle failed: {err!r}', throttle_duration_sec=2.0)
            cmd, statuses = None, [Status('joint_controller', Level.ERROR,
                                          f'control cycle failed: {err!r}')]
        if cmd is not None and self._active:
            try:
                self.cmd_pub.publish(arrays_to_joint_state(
                    cmd.names, position=cmd.position, velocity=cmd.velocity, effort=cmd.effort,
                    stamp_ns=stamp_ns))
            except ExoError as err:
                self.get_logger().error(f'command not published: {err}', throttle_duration_sec=2.0)
        self._publish_diagnostics(statuses, now, stamp_ns)

    def _publish_diagnostics(self, statuses, now: float, stamp_ns: int) -> None:
        if not statuses:
            return
        head = statuses[0]
        level, message, last_s = self._last_diag
        if head.level == level and head.message == message and now - last_s < self._diag_period_s:
            return
        if not self._state_heard and head.message.startswith('no valid joint state'):
            self._log_state_wait(now, head.message)
        elif head.level >= Level.WARN and head.message != message:
            # one call site per severity: rclpy refuses a severity change at a throttled site
            if head.level >= Level.ERROR:
                self.get_logger().error(head.message, throttle_duration_sec=1.0)
            else:
                self.get_logger().warning(head.message, throttle_duration_sec=1.0)
        self._last_diag = (head.level, head.message, now)
        statuses = [Status(s.name, s.level, s.message, self.robot.name, s.values) for s in statuses]
        self.diag_pub.publish(statuses_to_diagnostic_array(statuses, stamp_ns))

    def _log_state_wait(self, now: float, message: str) -> None:
        """Before any joint state: INFO while within state_wait_s of the start, then one ERROR."""
        waited = now - self._started_s
        if waited <= self._state_wait_s:
            if self._wait_logged is None:
                self._wait_logged = 'info'
                self.get_logger().info(f'waiting for the first joint state on '
                                       f'{topics.JOINT_STATES} (ERROR after state_wait_s='
                                       f'{self._state_wait_s:g} s)')
        elif self._wait_logged != 'error':
            self._wait_logged = 'error'
            self.get_logger().error(f'no joint state on {topics.JOINT_STATES} for {waited:.1f} s '
                                    f'(state_wait_s={self._state_wait_s:g}): {message}')


def print_help(args=None) -> int:
    """Usage with every parameter and its default (for `-p robot:=NAME` if given); exit code 0."""
    robot_name = ros_parameter(args, 'robot') or _ROBOT_DEFAULT
    path = config_dir() / f'joint_controller_{robot_name}.yaml'
    note = (f'defaults for robot {robot_name} from {path}' if path.is_file() else
            f'no {path.name}: built-in defaults for robot {robot_name}')
    return node_help('exo_controller', 'joint_controller', __doc__.split('\n\n')[0],
                     parameter_table(robot_name),
                     note + '; another robot: --help --ros-args -p robot:=NAME')


def main(args=None) -> None:
    if wants_help(args):
        raise SystemExit(print_help(args))

    def build() -> JointController:
        node = JointController()     # then SCHED_FIFO for its threads, DDS included
        realtime.apply_logged(node.get_logger(), node.get_parameter('realtime_priority').value)
        return node
    spin(build, 'joint_controller', args, start_errors=(ExoError,), exit_code=2)


if __name__ == '__main__':
    main()
