"""hardware_bridge: joint/cable commands in, measured states out, over a sim loopback or CAN drives.

Starts DISABLED: nothing moves until the `hardware_bridge/enable` service is called. Every
command is validated (`exo_hardware.commands`) and a rejected one never reaches the backend;
it is reported as a diagnostics ERROR. A command watchdog holds the actuators when no valid
command arrived for `command_timeout` [s] (quick stop in torque mode). SIGINT, SIGTERM and node
destruction close the backend (CAN: every drive to Switch on disabled, bus released).

Defaults of the robot-dependent parameters come from `config/hardware_bridge_<robot>.yaml`;
parameters given on the command line or in a params file win.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Optional

import numpy as np
import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from exo_msgs_py import qos, topics
from exo_msgs_py.conversions import Level, Status, arrays_to_joint_state, \
    statuses_to_diagnostic_array
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from exo_hardware.backend import ActuatorCommand, Backend, BridgeState
from exo_hardware.commands import CommandGate, CommandValidator, cable_limits, joint_limits
from exo_hardware.errors import CommandError, ConfigError, HardwareError
from exo_hardware.watchdog import CommandWatchdog

PACKAGE = 'exo_hardware'
_REJECTION_SHOWN_S = 2.0
_MIN_DIAG_GAP_S = 0.05


def config_dir() -> Path:
    """exo_hardware's config folder: next to the sources, else the installed share/ folder."""
    here = Path(__file__).resolve().parent.parent.parent / 'config'
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(PACKAGE)) / 'config'


def flatten(tree: dict, prefix: str = '') -> dict:
    """{'can': {'interface': 'x'}} -> {'can.interface': 'x'} (ROS parameter names)."""
    out = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(flatten(value, f'{name}.'))
        else:
            out[name] = value
    return out


def robot_defaults(robot: str) -> dict:
    """Flattened parameters of `hardware_bridge_<robot>.yaml` ({} when there is no such file)."""
    path = config_dir() / f'hardware_bridge_{robot}.yaml'
    if not path.is_file():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    for key in ('hardware_bridge', '/**'):
        if key in data:
            data = data[key]
            break
    return flatten(data.get('ros__parameters', {}))


# name -> (default, description); robot defaults (YAML) replace the default values.
PARAMETERS = {
    'mode': ('sim', "backend: 'sim' (physics loopback) or 'can' (EPOS4 drives over CANopen)"),
    'rate_hz': (100.0, 'bridge cycle rate [Hz]: supervision, SYNC (can), joint_states'),
    'command_timeout': (0.25, 'no valid command for this long [s] -> hold (quick stop in torque mode)'),
    'can.interface': ('virtual', "python-can interface: 'socketcan' for a real bus, 'virtual' here"),
    'can.channel': ('exo_can0', "CAN channel, e.g. 'can0'"),
    'can.bitrate': (1000000, 'CAN bitrate [bit/s]'),
    'can.heartbeat_ms': (100, 'heartbeat period [ms] of the drives and the master'),
    'emulate': (False, 'run emulated EPOS4 drives in this process (only with can.interface virtual)'),
    'drive_table': ('', "drive table YAML; '' = config/epos4_<robot>.yaml of this package"),
    'initial_positions': (Parameter.Type.DOUBLE_ARRAY,
                          'sim: joint positions [rad] at start (URDF order); empty = zeros clipped'),
    'sim.physics_hz': (2000.0, 'sim: integration rate [Hz], >= 1000'),
    'sim.damping': (0.5, 'sim: viscous joint damping [N m s/rad]'),
    'sim.coulomb': (0.1, 'sim: Coulomb joint friction [N m]'),
    'sim.servo_hz': (20.0, 'sim: bandwidth [Hz] of the drive-like position/velocity servo loops'),
    'sim.profile_acceleration': (10.0, 'sim: acceleration limit [rad/s^2] of the servo reference '
                                       '(also the quick-stop deceleration)'),
    'diagnostics_period': (1.0, 'period [s] of the diagnostics summary'),
}


class HardwareBridge(Node):
    """The bridge node: one backend, validated commands, watchdog, states and diagnostics out."""

    def __init__(self, backend: Optional[Backend] = None) -> None:
        super().__init__('hardware_bridge')
        self.backend: Optional[Backend] = None
        self._closed = False
        try:
            self._setup(backend)
        except BaseException:
            self.destroy_node()
            raise

    def _setup(self, backend: Optional[Backend]) -> None:
        self._declare_parameters()
        p = self._params
        from exo_description import load_robot
        self.robot = load_robot(p['robot'])
        self.backend = backend if backend is not None else self._build_backend()
        self.cable_driven = bool(getattr(self.robot, 'is_cable_driven', False)) and \
            tuple(self.backend.names) == tuple(getattr(self.robot, 'cable_names', ()))
        limits = cable_limits(self.robot) if self.cable_driven else joint_limits(self.robot)
        if tuple(limits.names) != tuple(self.backend.names):
            raise ConfigError(f'backend actuators {self.backend.names} are neither the joints '
                              f'nor the cables of {self.robot.name}')
        self.gate = CommandGate(CommandValidator(limits, self.backend.interfaces), self.backend)
        self.watchdog = CommandWatchdog(p['command_timeout'])
        self.backend.open()

        self._pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
        self._pub_cables = (self.create_publisher(JointState, topics.CABLE_STATES, qos.STATE)
                            if self.cable_driven else None)
        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        cmd_topic = topics.CABLE_COMMAND if self.cable_driven else topics.JOINT_COMMAND
        self._cmd_topic = cmd_topic
        self.create_subscription(JointState, cmd_topic, self._on_command, qos.COMMAND)
        for srv, handler in ((topics.SRV_ENABLE, self._srv_enable),
                             (topics.SRV_DISABLE, self._srv_disable),
                             (topics.SRV_RESET_FAULT, self._srv_reset_fault),
                             (topics.SRV_QUICK_STOP, self._srv_quick_stop)):
            self.create_service(Trigger, '~/' + srv.split('/', 1)[1], handler)

        self._last_rejection: Optional[tuple] = None
        self._last_trip: Optional[tuple] = None
        self._last_cmd: Optional[ActuatorCommand] = None
        self._backend_statuses: list = []
        self._events: list = []
        self._last_diag_s = -math.inf
        self._last_event_diag_s = -math.inf
        self._cycles = 0
        self._late_cycles = 0
        self._window_start_s = time.monotonic()
        self._window_cycles = 0
        self._achieved_hz = 0.0
        self._last_cycle_s: Optional[float] = None
        self._last_state = self.backend.state
        self._period_s = 1.0 / p['rate_hz']
        self.create_timer(self._period_s, self._cycle)
        self.get_logger().info(
            f'hardware_bridge up: robot={self.robot.name} mode={p["mode"]} '
            f'rate_hz={p["rate_hz"]:g} actuators={list(self.backend.names)} '
            f'command topic={cmd_topic} state={self.backend.state.name} (call enable to move)')

    # -- parameters --------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        robot = self.declare_parameter(
            'robot', 'rehab4', ParameterDescriptor(
                description='robot name (exo_description): industrial6, rehab4, cable4',
                read_only=True)).value
        defaults = robot_defaults(robot)
        unknown = set(defaults) - set(PARAMETERS) - {'robot'}
        if unknown:
            raise ConfigError(f'hardware_bridge_{robot}.yaml has unknown parameters '
                              f'{sorted(unknown)}')
        values = {'robot': robot}
        for name, (default, description) in PARAMETERS.items():
            if name in defaults:
                default = defaults[name]
            numeric = isinstance(PARAMETERS[name][0], float)
            desc = ParameterDescriptor(description=description, read_only=True,
                                       dynamic_typing=numeric)
            value = self.declare_parameter(name, default, desc).value
            if numeric:
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ConfigError(f'{name}={value!r} must be a number') from None
            values[name] = value
        if values['initial_positions'] is None:
            values['initial_positions'] = []
        self._params = values
        self._validate_parameters(values)

    @staticmethod
    def _validate_parameters(p: dict) -> None:
        if p['mode'] not in ('sim', 'can'):
            raise ConfigError(f"mode={p['mode']!r} must be 'sim' or 'can'")
        for key in ('rate_hz', 'command_timeout', 'diagnostics_period'):
            if not (isinstance(p[key], (int, float)) and math.isfinite(p[key]) and p[key] > 0):
                raise ConfigError(f'{key}={p[key]!r} must be a finite number > 0')
        if p['rate_hz'] > 2000:
            raise ConfigError(f"rate_hz={p['rate_hz']} must be <= 2000")
        if p['command_timeout'] < 1.0 / p['rate_hz']:
            raise ConfigError(f"command_timeout={p['command_timeout']} s must be at least one "
                              f"cycle (1/rate_hz = {1.0 / p['rate_hz']:.4g} s)")
        if p['emulate'] and p['can.interface'] != 'virtual':
            raise ConfigError(f"emulate=true needs can.interface 'virtual', not "
                              f"{p['can.interface']!r}: emulated drives never join a real bus")

    def _build_backend(self) -> Backend:
        p = self._params
        if p['mode'] == 'sim':
            from exo_hardware.sim import SimBackend, SimConfig
            cfg = SimConfig(physics_hz=p['sim.physics_hz'], damping=p['sim.damping'],
                            coulomb=p['sim.coulomb'], servo_hz=p['sim.servo_hz'],
                            profile_acceleration=p['sim.profile_acceleration'])
            return SimBackend(self.robot, cfg, initial_positions=list(p['initial_positions']))
        from exo_hardware.can_backend import CanBackend
        table = p['drive_table'] or str(config_dir() / f'epos4_{self.robot.name}.yaml')
        kwargs = dict(drive_table=table, interface=p['can.interface'], channel=p['can.channel'],
                      bitrate=int(p['can.bitrate']), cycle_hz=float(p['rate_hz']),
                      heartbeat_ms=int(p['can.heartbeat_ms']), emulate=bool(p['emulate']))
        extra = self._can_backend_extras(CanBackend)
        return CanBackend(**kwargs, **extra)

    def _can_backend_extras(self, cls) -> dict:
        """Optional CanBackend arguments this bridge can supply (robot, initial positions)."""
        import inspect
        try:
            sig = inspect.signature(cls)
        except (TypeError, ValueError):
            return {}
        extra = {}
        if 'robot' in sig.parameters:
            extra['robot'] = self.robot
        if 'initial_positions' in sig.parameters and len(self._params['initial_positions']):
            extra['initial_positions'] = list(self._params['initial_positions'])
        return extra

    # -- commands ----------------------------------------------------------------------------
    def _on_command(self, msg: JointState) -> None:
        now = time.monotonic()
        try:
            cmd = self.gate.submit(msg.name, msg.position, msg.velocity, msg.effort)
        except CommandError as err:
            self._reject(err, now)
            return
        except HardwareError as err:
            self._event(Status(self._diag_name('backend'), Level.ERROR, f'write failed: {err}'))
            self.get_logger().error(f'backend write failed: {err}', throttle_duration_sec=1.0)
            return
        if cmd is None:
            return
        self._last_cmd = cmd
        self.watchdog.feed(now, cmd.interface)

    def _reject(self, err: CommandError, now: float) -> None:
        self._last_rejection = (now, err)
        self.get_logger().error(f'rejected {self._cmd_topic}: {err}', throttle_duration_sec=1.0)
        self._event(self._command_status(now))

    def _command_status(self, now: float) -> Status:
        g = self.gate
        values = {'topic': self._cmd_topic, 'accepted': g.accepted, 'rejected': g.rejected,
                  'ignored_not_enabled': g.ignored}
        if self._last_rejection is not None:
            t, err = self._last_rejection
            values.update(field=err.field, bound=err.bound or '', problem=err.problem)
            if now - t <= _REJECTION_SHOWN_S:
                return Status(self._diag_name('command'), Level.ERROR,
                              f'rejected: {err}', values=values)
        return Status(self._diag_name('command'), Level.OK,
                      f'{g.accepted} accepted, {g.rejected} rejected', values=values)

    # -- cycle -------------------------------------------------------------------------------
    def _cycle(self) -> None:
        now = time.monotonic()
        if self._last_cycle_s is not None and now - self._last_cycle_s > 1.5 * self._period_s:
            self._late_cycles += 1
        self._last_cycle_s = now
        self._cycles += 1
        self._window_cycles += 1
        try:
            self._backend_statuses = list(self.backend.poll(now))
        except HardwareError as err:
            self._backend_statuses = [Status(self._diag_name('backend'), Level.ERROR, str(err))]
            self.get_logger().error(f'backend poll: {err}', throttle_duration_sec=1.0)
        state = self.backend.state
        if state is not self._last_state:
            self.get_logger().info(f'state {self._last_state.name} -> {state.name}')
            if state is not BridgeState.ENABLED:
                self.watchdog.disarm()
            self._last_state = state
            self._event(self._bridge_status(now))
        if state is BridgeState.ENABLED:
            trip = self.watchdog.check(now)
            if trip is not None:
                self._hold(trip, now)
        self._publish_states()
        if now - self._last_diag_s >= self._params['diagnostics_period']:
            span = now - self._window_start_s
            self._achieved_hz = self._window_cycles / span if span > 0 else 0.0
            self._window_start_s, self._window_cycles = now, 0
            self._publish_diagnostics(now, self._all_statuses(now))

    def _hold(self, trip, now: float) -> None:
        last = self._last_cmd
        try:
            if trip.interface == 'position' and last is not None:
                self.backend.write(ActuatorCommand(names=last.names, position=last.position))
            elif trip.interface == 'velocity' and last is not None:
                self.backend.write(ActuatorCommand(names=last.names,
                                                   velocity=np.zeros(len(last.names))))
            else:
                self.backend.quick_stop()
        except HardwareError as err:
            self.get_logger().error(f'watchdog hold failed: {err}; quick stop')
            self.backend.quick_stop()
        self._last_trip = (now, trip)
        self.get_logger().warn(
            f'command watchdog: no valid command for {trip.silence_s:.3f} s '
            f'(command_timeout {trip.timeout_s:g} s): {trip.action}')
        self._event(self._watchdog_status(now))

    def _watchdog_status(self, now: float) -> Status:
        values = {'command_timeout_s': self.watchdog.timeout_s, 'trips': self.watchdog.trips,
                  'armed': self.watchdog.armed}
        if self._last_trip is not None:
            t, trip = self._last_trip
            values.update(silence_s=f'{trip.silence_s:.4f}', action=trip.action,
                          interface=trip.interface, since_trip_s=f'{now - t:.3f}')
            if not self.watchdog.armed:
                return Status(self._diag_name('watchdog'), Level.WARN,
                              f'command timeout: {trip.action} after {trip.silence_s:.3f} s '
                              'without a valid command', values=values)
        return Status(self._diag_name('watchdog'), Level.OK,
                      'armed' if self.watchdog.armed else 'waiting for a command', values=values)

    def _bridge_status(self, now: float) -> Status:
        state = self.backend.state
        level = {BridgeState.ENABLED: Level.OK, BridgeState.DISABLED: Level.OK,
                 BridgeState.QUICK_STOP: Level.WARN, BridgeState.FAULT: Level.ERROR}[state]
        values = {'state': state.name, 'mode': self._params['mode'], 'robot': self.robot.name,
                  'rate_hz': f"{self._params['rate_hz']:g}",
                  'achieved_hz': f'{self._achieved_hz:.2f}', 'cycles': self._cycles,
                  'late_cycles': self._late_cycles}
        return Status(self._diag_name('bridge'), level, state.name.lower(), values=values)

    def _all_statuses(self, now: float) -> list:
        backend = [Status(self._diag_name(s.name), s.level, s.message, s.hardware_id, s.values)
                   for s in self._backend_statuses]
        return [self._bridge_status(now), self._command_status(now),
                self._watchdog_status(now)] + backend

    def _event(self, status: Status) -> None:
        """Publish an event status now (at most every _MIN_DIAG_GAP_S, else with the next one)."""
        self._events.append(status)
        now = time.monotonic()
        if now - self._last_event_diag_s >= _MIN_DIAG_GAP_S:
            self._last_event_diag_s = now
            events, self._events = self._events, []
            self._publish_diagnostics(now, events, periodic=False)

    def _publish_diagnostics(self, now: float, statuses: list, periodic: bool = True) -> None:
        if periodic:
            self._last_diag_s = now
            statuses = self._events + statuses
            self._events = []
        try:
            msg = statuses_to_diagnostic_array(statuses, self.get_clock().now().nanoseconds)
            self._pub_diag.publish(msg)
        except Exception as err:  # diagnostics must never stop the bridge
            self.get_logger().error(f'diagnostics: {err}', throttle_duration_sec=5.0)

    def _publish_states(self) -> None:
        stamp = self.get_clock().now().nanoseconds
        joints = self.backend.read_joints()
        if joints is not None:
            self._pub_joints.publish(arrays_to_joint_state(
                joints.names, joints.position, joints.velocity, joints.effort, stamp_ns=stamp))
        if self._pub_cables is not None:
            cables = self.backend.read()
            self._pub_cables.publish(arrays_to_joint_state(
                cables.names, cables.position, cables.velocity, cables.effort, stamp_ns=stamp))

    def _diag_name(self, part: str) -> str:
        return f'{self.get_name()}: {part}'

    # -- services ----------------------------------------------------------------------------
    def _transition(self, what: str, action, response):
        before = self.backend.state
        try:
            action()
        except HardwareError as err:
            response.success = False
            response.message = f'{what} failed in state {before.name}: {err}'
            self.get_logger().error(response.message)
        else:
            after = self.backend.state
            response.success = True
            response.message = f'{what}: {before.name} -> {after.name}'
            self.get_logger().info(response.message)
        self.watchdog.disarm()
        self._last_cmd = None
        self._event(self._bridge_status(time.monotonic()))
        return response

    def _srv_enable(self, request, response):
        if self.backend.state is BridgeState.FAULT:
            response.success = False
            response.message = 'state FAULT: call reset_fault first, then enable'
            self.get_logger().warn(response.message)
            return response
        return self._transition('enable', self.backend.enable, response)

    def _srv_disable(self, request, response):
        return self._transition('disable', self.backend.disable, response)

    def _srv_quick_stop(self, request, response):
        return self._transition('quick_stop', self.backend.quick_stop, response)

    def _srv_reset_fault(self, request, response):
        return self._transition('reset_fault', self.backend.reset_fault, response)

    # -- shutdown ----------------------------------------------------------------------------
    def close(self) -> None:
        """Close the backend once (idempotent); logs the final state."""
        if self._closed or self.backend is None:
            return
        self._closed = True
        try:
            self.backend.close()
        except HardwareError as err:
            self.get_logger().error(f'backend close: {err}')
            raise
        finals = getattr(self.backend, 'final_states', None)
        detail = ''
        if callable(finals):
            try:
                detail = ' drives=' + ', '.join(f'{k}:{v}' for k, v in finals().items())
            except Exception as err:  # report, never mask the shutdown
                detail = f' drives=unknown ({err})'
        self.get_logger().info(f'backend closed: state={self.backend.state.name}{detail}')

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            super().destroy_node()


def main(args=None) -> int:
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = HardwareBridge()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (HardwareError, ConfigError) as err:
        print(f'hardware_bridge: {err}', file=sys.stderr)
        code = 1
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the executor was between waits: a clean stop
    finally:
        if node is not None:
            try:
                node.destroy_node()
            except HardwareError as err:
                print(f'hardware_bridge: close failed: {err}', file=sys.stderr)
                code = 1
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
