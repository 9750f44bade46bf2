"""hardware_bridge: joint/cable commands in, measured states out; sim loopback or CAN drives.

Starts DISABLED: nothing moves until the `hardware_bridge/enable` service is called. Every
command is validated (`exo_hardware.commands`) and a rejected one never reaches the backend;
it is reported as a diagnostics ERROR. A command watchdog holds the actuators when no valid
command arrived for `command_timeout` [s] (quick stop in torque mode). SIGINT, SIGTERM and node
destruction close the backend (CAN: every drive to Switch on disabled, bus released).

Defaults of the robot-dependent parameters come from `config/hardware_bridge_<robot>.yaml`;
parameters given on the command line or in a params file win.

A cable-driven robot takes `cable_command` (tension per cable) and publishes `cable_states`;
its `joint_states` come from the sim (mode sim), or in mode can from the emulated arm when
`emulate` is true (a real cable4 has no joint encoders in the drive table, so mode can on real
hardware publishes cable_states only). With `emulate` and every drive in CST, the emulated
drives are coupled to the sim's arm (`sim.emulator_dynamics`), so torque moves it as the sim
loopback would. With `emulate`, the emulated arm starts at `initial_positions` (the emulated
drives as if homed there); real drives report their own encoder positions and the parameter is
ignored.

Commands: the first filled field of position, velocity, effort is the interface, the others are
feed-forward (`exo_hardware.commands`); e.g. EPOS4s in PPM or CSP take position + velocity.
A valid command is applied by the next bridge cycle (the newest one when several arrived).

Protection of its own (`exo_hardware.supervisor`, docs/bridge_safety.md): every cycle, in sim
and CAN alike, the supervisor checks the measured state (positions inside the URDF limits
minus a margin, velocities, efforts or tensions, end-point speed, runaway) and forecasts the
velocity an effort command would reach before applying it. A breach is a stop of category 1
(quick stop, then disable once at rest) and latches FAULT with the limit, the joint and the
value, until reset_fault then enable. An effort or tension command lives `command_deadline`
from its header stamp (else its arrival): a dead one is never applied, and when the last one
dies the bridge holds the arm itself until fresh commands come (sim: position hold at the
measured posture with gravity feed-forward; CST drives: gravity torque; cables: a tension hold).
`joint_states` / `cable_states` are stamped with the instant of the measurement (CAN: when the
TPDOs arrived), not of the publish.

Services (std_srvs/Trigger, `~/enable`, `~/disable`, `~/quick_stop`, `~/reset_fault`) answer
success only when the bridge ends in the state they promise (ENABLED, DISABLED, QUICK_STOP,
DISABLED), else success=False with the reason. Restart inhibit: after a quick stop (service,
watchdog or hold failure) or a fault, enable is refused until reset_fault, which moves
QUICK_STOP -> DISABLED and FAULT -> DISABLED; nothing re-enables by itself.

A lifecycle node (see `HardwareBridge`): configure opens the backend, activate enables,
deactivate disables, cleanup closes; `autostart` (default) configures at start.
"""
from __future__ import annotations

import collections
import dataclasses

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
from exo_msgs_py.errors import ExoError
from exo_msgs_py.conversions import Level, Status, arrays_to_joint_state, \
    statuses_to_diagnostic_array
from exo_msgs_py.cli import node_help, ros_parameter, wants_help
from exo_msgs_py.node import ignore_stop_signals, init as ros_init
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.executors import ExternalShutdownException
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from exo_hardware.backend import ActuatorCommand, ActuatorSample, Backend, BridgeState
from exo_hardware.commands import CommandGate, CommandValidator, cable_limits, joint_limits
from exo_hardware.errors import CommandError, ConfigError, HardwareError
from exo_hardware.position_lead import PositionLead
from exo_hardware.supervisor import Breach, StopCategory1, Supervisor, SupervisorConfig, \
    cable_hold_tensions, cable_tensions, joint_hold_torque, supervisor_limits
from exo_hardware.watchdog import CommandDeadline, CommandWatchdog, default_deadline_s

PACKAGE = 'exo_hardware'
_APPLY_DELAY_MIN_SAMPLES = 20
_REJECTION_SHOWN_S = 2.0
_MIN_DIAG_GAP_S = 0.05
_MAX_SAMPLE_AGE_S = 0.5
_COMMAND_STATUS_MAX_GAP_S = 1.0
_CABLE_HOLD_HZ = 2.0            # bandwidth of the bridge's own cable tension hold
_CABLE_PRETENSION = 0.1         # of tension_max, around which the hold's tensions are sought


@dataclasses.dataclass(frozen=True)
class _Pending:
    """A valid command waiting for the cycle that applies it."""

    cmd: ActuatorCommand
    born_ns: int
    stamp_ns: int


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


_ROBOT_DEFAULT = 'rehab4'
_ROBOT_DESCRIPTION = 'robot name (exo_description): industrial6, rehab4, cable4'
# name -> (default, description); robot defaults (YAML) replace the default values.
PARAMETERS = {
    'mode': ('sim', "backend: 'sim' (physics loopback) or 'can' (EPOS4 drives over CANopen)"),
    'rate_hz': (100.0, 'bridge cycle rate [Hz]: supervision, SYNC (can), joint_states'),
    'command_timeout': (0.25, 'no valid command for this long [s] -> hold '
                               '(quick stop in torque mode)'),
    'can.interface': ('virtual', "python-can interface: 'socketcan' for a real bus, "
                                 "'virtual' here"),
    'can.channel': ('exo_can0', "CAN channel, e.g. 'can0'"),
    'can.bitrate': (1000000, 'CAN bitrate [bit/s]'),
    'can.heartbeat_ms': (100, 'heartbeat period [ms] of the drives and the master'),
    'can.mode': ('', "operation mode of every drive (PPM, CSP, CSV, CST); '' = the drive table's"),
    'emulate': (False, 'run emulated EPOS4 drives in this process '
                       '(only with can.interface virtual)'),
    'drive_table': ('', "drive table YAML; '' = config/epos4_<robot>.yaml of this package"),
    'initial_positions': (Parameter.Type.DOUBLE_ARRAY,
                          'joint positions [rad] at start (URDF order) of the sim arm (mode '
                          'sim) or of the emulated arm (mode can, emulate true: the emulated '
                          'drives start there as if homed there); empty = zeros clipped into '
                          'the limits. Ignored with real drives (emulate false): their '
                          'encoders say where the arm is'),
    'sim.physics_hz': (2000.0, 'sim: integration rate [Hz], >= 1000'),
    'sim.damping': (0.5, 'sim: viscous joint damping [N m s/rad]'),
    'sim.coulomb': (0.1, 'sim: Coulomb joint friction [N m]'),
    'sim.servo_hz': (20.0, 'sim: bandwidth [Hz] of the drive-like position/velocity servo loops'),
    'sim.profile_acceleration': (10.0, 'sim: acceleration limit [rad/s^2] of the servo reference '
                                       '(also the quick-stop deceleration)'),
    'diagnostics_period': (1.0, 'period [s] of the diagnostics summary'),
    'command_deadline': (0.0, 'lifetime [s] of an effort or tension command from its header '
                              'stamp (else its arrival); then the bridge holds the arm itself. '
                              '0 = max(5 bridge periods, 0.05 s)'),
    'hold_coast_s': (0.1, 'after a command deadline in torque mode the arm first coasts this '
                          'long [s] (gravity and Coriolis compensated: it keeps the velocity it '
                          'has, no acceleration), then holds where it is; a controller stall '
                          'shorter than deadline + coast does not stop a tracked motion. 0 = '
                          'hold at once'),
    'position_lead_s': (0.1, 'cyclic position drives (CSP): in every cycle the last position '
                             'command is advanced along its velocity by its age beyond the '
                             'usual one, up to this long [s], so a late command or a stalled '
                             'controller does not leave the arm behind its reference '
                             '(docs/bridge_safety.md); 0 = off'),
    'autostart': (True, 'configure at start: build and open the backend (the drives boot), '
                        'DISABLED, lifecycle inactive; false: start unconfigured and wait for '
                        'the lifecycle configure transition. Activation (enable) is never '
                        'automatic'),
    'realtime_priority': (50, 'SCHED_FIFO priority of every thread (1..99), memory locked; '
                              '0 = off. Not permitted -> WARN and normal scheduling'),
    'supervisor.position_margin_rad': (0.02, 'margin [rad] inside the URDF position limits; '
                                             'motion into it trips'),
    'supervisor.velocity_factor': (1.0, '|velocity| limit = URDF velocity limit times this'),
    'supervisor.end_point_speed_max_m_s': (0.0, 'end-point speed cap [m/s]; 0 = off'),
    'supervisor.reduced_speed': (False, 'cap the end-point speed at 0.25 m/s '
                                        '(ISO 10218-1 reduced speed, T1)'),
    'supervisor.runaway_cycles': (5, 'cycles at >= 95 % of the effort limit with growing '
                                     '|velocity| that trip'),
    'supervisor.forecast_cycles': (2, 'horizon of the velocity forecast under an effort '
                                      'command before it is applied, in bridge cycles; 0 = off'),
    'supervisor.forecast_factor': (1.0, 'the forecast trips at this multiple of the velocity '
                                        'limit'),
    'supervisor.stop_timeout_s': (1.0, 'stop category 1: disable at rest, or this long [s] '
                                       'after the quick stop at the latest'),
}


class HardwareBridge(LifecycleNode):
    """The bridge node: one backend, validated commands, watchdog, states and diagnostics out.

    A managed (lifecycle) node: configure builds and opens the backend (the drives boot) and
    starts the cycle, DISABLED; activate enables; deactivate disables; cleanup closes the
    backend; shutdown closes it from any state. With `autostart` (the default) it configures
    itself at start, so a plain `ros2 run` comes up as before; activation is never automatic.
    The enable and disable services stay as the short path: in `inactive` they take the
    activate / deactivate transition, so the lifecycle state and the drives agree.
    """

    def __init__(self, backend: Optional[Backend] = None) -> None:
        super().__init__('hardware_bridge')
        self.backend: Optional[Backend] = None
        self._closed = False
        self._given_backend = backend
        self._entities: list = []
        self._configure_error: Optional[BaseException] = None
        self._service_response = None
        self._following = False
        try:
            self._declare_parameters()
            if self._params['autostart'] and \
                    self.trigger_configure() is not TransitionCallbackReturn.SUCCESS:
                raise self._configure_error or HardwareError('configure failed (see the log)')
        except BaseException:
            self.destroy_node()
            raise

    # -- lifecycle -----------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Build and open the backend (the drives boot), start the cycle: DISABLED."""
        self._configure_error = None
        try:
            self._setup(self._given_backend)
        except Exception as err:  # noqa: BLE001 - a failed transition, reported, never a crash
            self._configure_error = err
            self.get_logger().error(f'configure failed: {type(err).__name__}: {err}')
            self._teardown()
            return TransitionCallbackReturn.FAILURE
        _apply_realtime(self)
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Enable the drives (restart inhibit: refused after a quick stop or fault)."""
        response = self._enable(self._service_response or Trigger.Response())
        return TransitionCallbackReturn.SUCCESS if response.success else \
            TransitionCallbackReturn.FAILURE

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disable the drives; succeeds when they end unpowered (DISABLED, or FAULT). When the
        bridge itself left ENABLED (quick stop, watchdog, supervisor), only the state follows."""
        if self._following:
            return TransitionCallbackReturn.SUCCESS
        response = self._transition('disable', self.backend.disable, BridgeState.DISABLED,
                                    self._service_response or Trigger.Response())
        return TransitionCallbackReturn.SUCCESS if response.success or \
            self.state is BridgeState.FAULT else TransitionCallbackReturn.FAILURE

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Close the backend (drives to Switch on disabled, bus released), stop the cycle."""
        return self._teardown()

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        return self._teardown()

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.get_logger().error('lifecycle error: closing the backend')
        return self._teardown()

    def _teardown(self) -> TransitionCallbackReturn:
        """Close the backend and destroy the configured topics, services and timer."""
        ok = TransitionCallbackReturn.SUCCESS
        try:
            self.close()
        except HardwareError:
            ok = TransitionCallbackReturn.FAILURE
        for entity in reversed(self._entities):
            for destroy in (self.destroy_timer, self.destroy_service, self.destroy_subscription,
                            self.destroy_publisher):
                if destroy(entity):
                    break
        self._entities = []
        self.backend = None
        return ok

    def _lifecycle_label(self) -> str:
        return self._state_machine.current_state[1]

    def _setup(self, backend: Optional[Backend]) -> None:
        self._emulated_arm_sim = None
        self._closed = False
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
        self._period_s = 1.0 / p['rate_hz']
        self.deadline = CommandDeadline(p['command_deadline'] or
                                        default_deadline_s(self._period_s))
        sup = SupervisorConfig(
            position_margin_rad=p['supervisor.position_margin_rad'],
            velocity_factor=p['supervisor.velocity_factor'],
            end_point_speed_max_m_s=p['supervisor.end_point_speed_max_m_s'],
            reduced_speed=bool(p['supervisor.reduced_speed']),
            runaway_cycles=int(p['supervisor.runaway_cycles']),
            forecast_s=int(p['supervisor.forecast_cycles']) * self._period_s,
            forecast_factor=p['supervisor.forecast_factor'],
            stop_timeout_s=p['supervisor.stop_timeout_s'])
        # the sim arm's (and the emulated drives' arm's) own friction; real drives: none known
        friction = ((p['sim.damping'], p['sim.coulomb'])
                    if p['mode'] == 'sim' or p['emulate'] else (0.0, 0.0))
        self.supervisor = Supervisor(supervisor_limits(self.robot, sup), sup, self.robot,
                                     *friction)
        self._stop = StopCategory1(sup)
        self._latched: Optional[dict] = None
        self._supervisor_trips = 0
        self._last_breach: Optional[dict] = None
        self._pending: Optional[_Pending] = None
        self._joints: Optional[ActuatorSample] = None
        self._effort_born_ns: Optional[int] = None
        self._hold: Optional[str] = None
        self._hold_q: Optional[np.ndarray] = None
        self._coast_s = float(p['hold_coast_s'])
        self._lead = PositionLead(limits.position_min, limits.position_max,
                                  p['position_lead_s'] if self.backend.cyclic_position else 0.0)
        self._coast_until_s = 0.0
        self._holds = 0
        self._superseded = 0
        self._ignored_born_ns: Optional[int] = None
        self._apply_delays_s: collections.deque = collections.deque(maxlen=200)
        self._publish_times_s: collections.deque = collections.deque(maxlen=201)
        self._last_command_status_s = -math.inf
        self.backend.open()

        keep = self._entities.append
        self._pub_joints = self.create_publisher(JointState, topics.JOINT_STATES, qos.STATE)
        keep(self._pub_joints)
        self._pub_cables = (self.create_publisher(JointState, topics.CABLE_STATES, qos.STATE)
                            if self.cable_driven else None)
        if self._pub_cables is not None:
            keep(self._pub_cables)
        self._pub_diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        keep(self._pub_diag)
        cmd_topic = topics.CABLE_COMMAND if self.cable_driven else topics.JOINT_COMMAND
        self._cmd_topic = cmd_topic
        keep(self.create_subscription(JointState, cmd_topic, self._on_command, qos.COMMAND))
        for srv, handler in ((topics.SRV_ENABLE, self._srv_enable),
                             (topics.SRV_DISABLE, self._srv_disable),
                             (topics.SRV_RESET_FAULT, self._srv_reset_fault),
                             (topics.SRV_QUICK_STOP, self._srv_quick_stop)):
            keep(self.create_service(Trigger, '~/' + srv.split('/', 1)[1], handler))

        self._last_rejection: Optional[tuple] = None
        self._command_ages_s: collections.deque = collections.deque(maxlen=200)
        self._ignored_s: Optional[float] = None
        self._last_trip: Optional[tuple] = None
        self._last_cmd: Optional[ActuatorCommand] = None
        self._backend_statuses: dict = {}      # latest per name, for the summary
        self._events: list = []
        self._last_diag_s = -math.inf
        self._last_event_diag_s = -math.inf
        self._cycles = 0
        self._late_cycles = 0
        self._window_start_s = time.monotonic()
        self._window_cycles = 0
        self._achieved_hz = 0.0
        self._last_cycle_s: Optional[float] = None
        self._last_state = self.state
        keep(self.create_timer(self._period_s, self._cycle))
        self.get_logger().info(
            f'hardware_bridge up: robot={self.robot.name} mode={p["mode"]} '
            f'rate_hz={p["rate_hz"]:g} actuators={list(self.backend.names)} '
            f'command topic={cmd_topic} state={self.backend.state.name} (call enable to move)')

    # -- parameters --------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        robot = self.declare_parameter(
            'robot', _ROBOT_DEFAULT, ParameterDescriptor(description=_ROBOT_DESCRIPTION,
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
            try:
                value = self.declare_parameter(name, default, desc).value
            except InvalidParameterTypeException as err:
                raise ConfigError(f'parameter {name}: {err}') from None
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
        deadline = p['command_deadline']
        if not (math.isfinite(deadline) and (deadline == 0 or deadline >= 1.0 / p['rate_hz'])):
            raise ConfigError(f'command_deadline={deadline!r} s must be 0 (auto) or at least '
                              f'one cycle (1/rate_hz = {1.0 / p["rate_hz"]:.4g} s)')
        lead = p['position_lead_s']
        if not isinstance(lead, (int, float)) or not 0.0 <= lead <= 0.5:
            raise ConfigError(f'position_lead_s={lead!r} must be in [0, 0.5] s')
        coast = p['hold_coast_s']
        if not (isinstance(coast, (int, float)) and math.isfinite(coast) and 0 <= coast <= 1.0):
            raise ConfigError(f'hold_coast_s={coast!r} must be in [0, 1] s')
        prio = p['realtime_priority']
        if isinstance(prio, bool) or not isinstance(prio, int) or not 0 <= prio <= 99:
            raise ConfigError(f'realtime_priority={prio!r} must be an integer in 0..99 (0 = off)')
        for key, low in (('supervisor.runaway_cycles', 1), ('supervisor.forecast_cycles', 0)):
            cycles = p[key]
            if isinstance(cycles, bool) or not isinstance(cycles, int) or \
                    not low <= cycles <= 1000:
                raise ConfigError(f'{key}={cycles!r} must be an integer in [{low}, 1000]')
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
            return SimBackend(self.robot, cfg, initial_positions=list(p['initial_positions']),
                              cycle_s=1.0 / p['rate_hz'])
        from exo_hardware.can_backend import CanBackend
        from exo_hardware.epos4 import OperationMode, load_drive_table
        drives = load_drive_table(p['drive_table'] or self.robot.name)
        if p['can.mode']:
            try:
                mode = OperationMode[str(p['can.mode']).upper()]
            except KeyError:
                raise ConfigError(f"can.mode={p['can.mode']!r} must be one of "
                                  f"{[m.name for m in OperationMode]} or ''") from None
            drives = [dataclasses.replace(d, mode=mode) for d in drives]
        # The CAN cycle thread shares the GIL with the executor and canopen's receive thread:
        # a 1 ms hand-over interval (default 5 ms) keeps SYNC, heartbeats and TPDO handling
        # on time, so supervision does not see this process's own scheduling as lost drives.
        sys.setswitchinterval(0.001)
        options: dict = {}
        if p['emulate']:
            emulator = {}
            q0 = self._initial_joint_positions()
            if q0 is not None and [d.name for d in drives] == list(self.robot.joint_names):
                emulator['initial_positions'] = list(q0)
            if all(d.mode == OperationMode.CST for d in drives):
                emulator['dynamics'] = self._emulated_arm()
            options['emulator_options'] = emulator
        elif len(p['initial_positions']):
            self.get_logger().info('initial_positions ignored: real drives (emulate false) '
                                   'report where the arm is')
        if [d.name for d in drives] == list(self.robot.joint_names):
            # the drives never step a position set-point faster than the joint may move
            options['velocity_limit'] = joint_limits(self.robot).velocity_max.tolist()
        return CanBackend(drives, interface=p['can.interface'], channel=p['can.channel'],
                          bitrate=int(p['can.bitrate']), cycle_hz=float(p['rate_hz']),
                          heartbeat_ms=int(p['can.heartbeat_ms']), emulate=bool(p['emulate']),
                          **options)

    def _initial_joint_positions(self) -> Optional[np.ndarray]:
        """`initial_positions` checked against the robot (length, finite, limits), or None."""
        values = list(self._params['initial_positions'])
        if not values:
            return None
        q0 = np.asarray(self.robot.check_q(values, field='initial_positions'), dtype=float)
        lower, upper = np.asarray(self.robot.lower), np.asarray(self.robot.upper)
        out = np.flatnonzero((q0 < lower) | (q0 > upper))
        if out.size:
            i = int(out[0])
            raise ConfigError(f'initial_positions[{i}]={q0[i]} is outside [{lower[i]}, '
                              f'{upper[i]}] ({self.robot.joint_names[i]})')
        return q0

    def _emulated_arm(self):
        """Couple emulated CST drives to the sim's arm (brakes on unless all are powered)."""
        from exo_hardware.cia402 import State
        from exo_hardware.sim import SimConfig, emulator_dynamics
        p = self._params
        powered_states = (State.OPERATION_ENABLED,)
        self_moving = (State.QUICK_STOP_ACTIVE, State.FAULT_REACTION_ACTIVE)

        def emulated():
            backend = self.backend
            return getattr(backend, 'emulator', None) if backend is not None else None

        def powered() -> bool:
            em = emulated()
            return em is not None and all(e.state in powered_states for e in em.drives)

        def measured():
            # the emulated drives move by themselves only while stopping (quick stop, fault
            # reaction); then they are the truth, otherwise the sim's held posture is
            em = emulated()
            if em is None or not any(e.state in self_moving for e in em.drives):
                return None
            return np.array([e.position for e in em.drives])

        cfg = SimConfig(physics_hz=p['sim.physics_hz'], damping=p['sim.damping'],
                        coulomb=p['sim.coulomb'], servo_hz=p['sim.servo_hz'],
                        profile_acceleration=p['sim.profile_acceleration'])
        dynamics = emulator_dynamics(self.robot, cfg, list(p['initial_positions']) or None,
                                     powered=powered, measured=measured)
        self._emulated_arm_sim = dynamics.sim
        return dynamics

    # -- commands ----------------------------------------------------------------------------
    @property
    def state(self) -> BridgeState:
        """The state the bridge reports: FAULT while the supervisor latch holds, else the
        backend's."""
        return BridgeState.FAULT if self._latched is not None else self.backend.state

    def _on_command(self, msg: JointState) -> None:
        now = time.monotonic()
        now_ns = self.get_clock().now().nanoseconds
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp_ns:
            self._command_ages_s.append((now_ns - stamp_ns) * 1e-9)
        try:
            cmd = self.gate.check(msg.name, msg.position, msg.velocity, msg.effort)
        except CommandError as err:
            self._reject(err, now)
            return
        born_ns = CommandDeadline.born_ns(stamp_ns, now_ns)
        if cmd.interface == 'effort' and self.deadline.expired(born_ns, now_ns):
            self.deadline.stale += 1
            self.get_logger().warn(
                f'stale {self._cmd_topic}: stamped {(now_ns - stamp_ns) * 1e-9:.3f} s ago, '
                f'command_deadline {self.deadline.deadline_s:g} s: never applied',
                throttle_duration_sec=1.0)
            return
        if self.backend.state is not BridgeState.ENABLED or self._latched is not None:
            self.gate.apply(cmd)            # counted as ignored, kept for right after enable
            self._ignored_s, self._ignored_born_ns = now, born_ns
            return
        if self._pending is not None:
            self._superseded += 1
        self._pending = _Pending(cmd, born_ns, stamp_ns)
        self.watchdog.feed(now, cmd.interface)

    def _reject(self, err: CommandError, now: float) -> None:
        self._last_rejection = (now, err)
        self.get_logger().error(f'rejected {self._cmd_topic}: {err}', throttle_duration_sec=1.0)
        self._event(self._command_status(now))

    def _command_status(self, now: float) -> Status:
        self._last_command_status_s = now
        g = self.gate
        values = {'topic': self._cmd_topic, 'accepted': g.accepted, 'rejected': g.rejected,
                  'ignored_not_enabled': g.ignored,
                  'command_deadline_s': f'{self.deadline.deadline_s:g}',
                  'stale_commands': self.deadline.stale,
                  'missed_deadlines': self.deadline.missed,
                  'superseded': self._superseded,
                  'holding': self._hold or 'no'}
        if self._command_ages_s:     # header stamp -> callback, last 200 commands
            ages = np.asarray(self._command_ages_s) * 1e3
            values.update(age_median_ms=f'{np.median(ages):.1f}', age_max_ms=f'{ages.max():.1f}')
        # header stamp -> the cycle that applied it, last 200; reported from 20 on, since the
        # controller predicts with it (a median of a few, one late after a stall, misleads it)
        if len(self._apply_delays_s) >= _APPLY_DELAY_MIN_SAMPLES:
            delays = np.asarray(self._apply_delays_s) * 1e3
            values.update(apply_delay_median_ms=f'{np.median(delays):.2f}',
                          apply_delay_p99_ms=f'{np.percentile(delays, 99):.2f}')
        if len(self._publish_times_s) >= 2:
            values['state_publish_period_ms'] = \
                f'{np.median(np.diff(np.asarray(self._publish_times_s))) * 1e3:.2f}'
        if self._last_rejection is not None:
            t, err = self._last_rejection
            values.update(field=err.field, bound=err.bound or '', problem=err.problem)
            if now - t <= _REJECTION_SHOWN_S:
                return Status(self._diag_name('command'), Level.ERROR,
                              f'rejected: {err}', values=values)
        if self._hold is not None:
            return Status(self._diag_name('command'), Level.WARN,
                          f'holding ({self._hold}): the last effort command is older than '
                          f'command_deadline {self.deadline.deadline_s:g} s', values=values)
        return Status(self._diag_name('command'), Level.OK,
                      f'{g.accepted} accepted, {g.rejected} rejected', values=values)

    # -- cycle -------------------------------------------------------------------------------
    def _cycle(self) -> None:
        now = time.monotonic()
        now_ns = self.get_clock().now().nanoseconds
        if self._last_cycle_s is not None and now - self._last_cycle_s > 1.5 * self._period_s:
            self._late_cycles += 1
        self._last_cycle_s = now
        self._cycles += 1
        self._window_cycles += 1
        if self.state is BridgeState.ENABLED:
            # before poll: the sim integrates up to now with what this cycle applies (as a
            # drive takes its set-point at the SYNC), over one period: a longer gap (this process
            # stalled) runs on the command in force before it; the forecast starts from the
            # last sample
            self._apply_commands(now, now_ns, self._joints)
        try:
            polled = list(self.backend.poll(now))
        except HardwareError as err:
            polled = [Status('backend', Level.ERROR, f'poll failed: {err}')]
            self.get_logger().error(f'backend poll: {err}', throttle_duration_sec=1.0)
        for st in polled:
            st = Status(self._diag_name(st.name), st.level, st.message, st.hardware_id,
                        st.values)
            prev = self._backend_statuses.get(st.name)
            self._backend_statuses[st.name] = st
            if st.level >= Level.WARN and (prev is None or (prev.level, prev.message)
                                           != (st.level, st.message)):
                self._event(st)        # faults, EMCY, lost drives: published at once
        joints = self._measured_joints()
        cables = self.backend.read() if self.cable_driven else None
        self._joints = joints
        self._supervise(now, joints, cables)
        state = self.state
        if state is not self._last_state:
            self.get_logger().info(f'state {self._last_state.name} -> {state.name}')
            if state is not BridgeState.ENABLED and self._lifecycle_label() == 'active':
                self._following = True      # a stop the bridge made: lifecycle follows
                try:
                    self.trigger_deactivate()
                finally:
                    self._following = False
            if state is not BridgeState.ENABLED:
                self.watchdog.disarm()
                self._pending, self._effort_born_ns, self._hold = None, None, None
                self._lead.clear()
            self._last_state = state
            self._event(self._bridge_status(now))
        if state is BridgeState.ENABLED:
            trip = self.watchdog.check(now)
            if trip is not None:
                self._watchdog_hold(trip, now)
        self._publish_states(joints, cables)
        if now - self._last_diag_s >= self._params['diagnostics_period']:
            span = now - self._window_start_s
            self._achieved_hz = self._window_cycles / span if span > 0 else 0.0
            self._window_start_s, self._window_cycles = now, 0
            self._publish_diagnostics(now, self._all_statuses(now))
        elif now - self._last_command_status_s >= _COMMAND_STATUS_MAX_GAP_S:
            self._publish_diagnostics(now, [self._command_status(now)], periodic=False)

    def _measured_joints(self) -> Optional[ActuatorSample]:
        joints = self.backend.read_joints()
        if joints is not None and tuple(joints.names) != tuple(self.robot.joint_names):
            joints = None
        if joints is None and self._emulated_arm_sim is not None:
            joints = self._emulated_arm_sim.read_joints()   # emulate: the coupled arm's joints
        return joints

    # -- supervisor --------------------------------------------------------------------------
    def _supervise(self, now: float, joints: Optional[ActuatorSample],
                   cables: Optional[ActuatorSample]) -> None:
        backend_state = self.backend.state
        if self._stop.active:
            velocity = joints.velocity if joints is not None else None
            if self._stop.step(now, velocity) or backend_state not in (
                    BridgeState.ENABLED, BridgeState.QUICK_STOP):
                self._disable_after_stop(now)
            return
        if self._latched is not None:
            return
        if backend_state not in (BridgeState.ENABLED, BridgeState.QUICK_STOP):
            self.supervisor.rearm(joints)      # unpowered: follow the posture, nothing to stop
            return
        breach = self.supervisor.check(joints, cables)
        if breach is not None:
            self._trip(breach, now)

    def _trip(self, breach: Breach, now: float) -> None:
        """Stop category 1 for `breach`: quick stop now, disable once at rest; latch FAULT."""
        self._supervisor_trips += 1
        self._latched = {'message': breach.message, 'limit': breach.limit,
                         'joint': breach.joint, 'value': f'{breach.value:.4g}',
                         'bound': f'{breach.bound:.4g}', 'breach_cycle': self._cycles,
                         'since_s': now}
        self._pending, self._effort_born_ns, self._hold = None, None, None
        self._lead.clear()
        self.watchdog.disarm()
        self.get_logger().error(f'supervisor: {breach.message}: stop category 1 (quick stop, '
                                'then disable); FAULT latched until reset_fault')
        try:
            if self.backend.state is BridgeState.ENABLED:
                self.backend.quick_stop()
            self._latched['quick_stop_cycle'] = self._cycles
            self._stop.begin(now)
        except HardwareError as err:
            self.get_logger().error(f'supervisor quick stop failed: {err}; disabling')
            self._disable_after_stop(now)
        self._last_breach = dict(self._latched)
        self._event(self._supervisor_status(now))
        self._event(self._bridge_status(now))

    def _disable_after_stop(self, now: float) -> None:
        self._stop.active = False
        try:
            self.backend.disable()
        except HardwareError as err:
            self.get_logger().error(f'supervisor disable failed: {err}')
        if self._latched is not None:
            self._latched['disabled_cycle'] = self._cycles
            self._latched['stop_duration_s'] = f'{now - self._latched["since_s"]:.3f}'
            self._last_breach = dict(self._latched)
        self.get_logger().warn(f'supervisor: axes disabled after the quick stop '
                               f'({now - self._latched["since_s"]:.3f} s); state FAULT: '
                               'reset_fault, then enable' if self._latched else
                               'supervisor: axes disabled')
        self._event(self._supervisor_status(now))

    def _supervisor_status(self, now: float) -> Status:
        values = dict(self.supervisor.summary())
        values.update(latched=str(self._latched is not None).lower(),
                      trips=self._supervisor_trips,
                      stopping=str(self._stop.active).lower())
        if self._last_breach is not None:
            for key, value in self._last_breach.items():
                if key != 'since_s':
                    values[f'last_{key}' if key != 'message' else 'last_breach'] = value
        if self._latched is not None:
            return Status(self._diag_name('supervisor'), Level.ERROR,
                          f'FAULT latched: {self._latched["message"]}', values=values)
        return Status(self._diag_name('supervisor'), Level.OK, 'watching', values=values)

    # -- applying commands, holding ------------------------------------------------------------
    def _forecast_trips(self, cmd: ActuatorCommand, joints: Optional[ActuatorSample],
                        now: float) -> bool:
        """For an effort command: trip (and say so) if its forecast passes a velocity limit."""
        if cmd.interface != 'effort':
            return False
        tau = self._joint_torque(cmd.effort, joints)
        breach = self.supervisor.forecast(joints, tau) if tau is not None else None
        if breach is not None:
            self._trip(breach, now)
        return breach is not None

    def _apply_commands(self, now: float, now_ns: int, joints: Optional[ActuatorSample]) -> None:
        """Apply the newest live command; hold the arm when the last effort command died."""
        pending, self._pending = self._pending, None
        if pending is not None and pending.cmd.interface == 'effort' and \
                self.deadline.expired(pending.born_ns, now_ns):
            self.deadline.stale += 1
            pending = None
        if pending is not None:
            cmd = pending.cmd
            if self._forecast_trips(cmd, joints, now):
                return
            self._lead.set(cmd, pending.stamp_ns, now_ns)
            try:
                applied = self.gate.apply(self._lead.at(now_ns) or cmd)
            except HardwareError as err:
                self._event(Status(self._diag_name('backend'), Level.ERROR,
                                   f'write failed: {err}'))
                self.get_logger().error(f'backend write failed: {err}',
                                        throttle_duration_sec=1.0)
                return
            if applied is None:
                return
            self._last_cmd = applied
            if pending.stamp_ns:
                self._apply_delays_s.append((now_ns - pending.stamp_ns) * 1e-9)
            self._effort_born_ns = pending.born_ns if cmd.interface == 'effort' else None
            if self._hold is not None:
                self._hold = None
                self._event(self._command_status(now))
            return
        if self._lead.active and self._hold is None:
            try:
                self._last_cmd = self.gate.apply(self._lead.at(now_ns), count=False) \
                    or self._last_cmd
            except HardwareError as err:
                self.get_logger().error(f'backend write failed: {err}',
                                        throttle_duration_sec=1.0)
            return
        if self._hold is None and self._effort_born_ns is not None and \
                self.deadline.expired(self._effort_born_ns, now_ns):
            self.deadline.missed += 1
            self._start_hold(joints, now)
            self.get_logger().warn(
                f'command deadline: the last effort command is '
                f'{(now_ns - self._effort_born_ns) * 1e-9:.3f} s old (command_deadline '
                f'{self.deadline.deadline_s:g} s): holding ({self._hold}) until fresh commands; '
                f'{self.deadline.missed} missed so far', throttle_duration_sec=1.0)
            self._event(self._command_status(now))
        elif self._hold == 'coast' and now >= self._coast_until_s:
            self._start_hold(joints, now, coast=False)
            self._event(self._command_status(now))
        elif self._hold in ('gravity', 'tension', 'coast'):
            self._write_hold(joints)

    def _joint_torque(self, effort: np.ndarray, joints: Optional[ActuatorSample]
                      ) -> Optional[np.ndarray]:
        if not self.cable_driven:
            return np.asarray(effort, dtype=float)
        if joints is None:
            return None
        return self.robot.cable_jacobian(joints.position) @ np.asarray(effort, dtype=float)

    def _start_hold(self, joints: Optional[ActuatorSample], now: float,
                    coast: bool = True) -> None:
        """The last effort command died: coast for `hold_coast_s`, then hold the arm with what
        the backend can do, where it is then."""
        if coast:
            self._holds += 1
        if coast and joints is not None and self._coast_s > 0.0 and \
                np.all(np.isfinite(joints.velocity)):
            self._hold = 'coast'
            self._coast_until_s = now + self._coast_s
            self._write_hold(joints)
            return
        if joints is None:
            self._hold = 'quick stop'
            self.get_logger().warn('command deadline: no joint measurement to hold on; '
                                   'quick stop')
            try:
                self.backend.quick_stop()
            except HardwareError as err:
                self.get_logger().error(f'quick stop failed: {err}')
            return
        lim = self.gate.validator.limits
        self._hold_q = np.clip(np.asarray(joints.position, dtype=float),
                               np.asarray(self.robot.lower), np.asarray(self.robot.upper))
        if self.cable_driven:
            self._hold = 'tension'
        elif 'position' in self.backend.interfaces:
            self._hold = 'position'
            g = np.clip(self.robot.gravity_torque(self._hold_q), lim.effort_min, lim.effort_max)
            self._write(ActuatorCommand(names=lim.names, position=self._hold_q, effort=g))
            return
        else:
            self._hold = 'gravity'
        self._write_hold(joints)

    def _write_hold(self, joints: Optional[ActuatorSample]) -> None:
        if joints is None:
            return
        q = np.clip(np.asarray(joints.position, dtype=float), np.asarray(self.robot.lower),
                    np.asarray(self.robot.upper))
        lim = self.gate.validator.limits
        v = np.asarray(joints.velocity, dtype=float)
        if self._hold == 'coast':
            tau = self.robot.nonlinear_effects(q, v)     # no acceleration: the arm keeps v
            effort = cable_tensions(self.robot, q, tau) if self.cable_driven else tau
        elif self._hold == 'gravity':
            effort = joint_hold_torque(self.robot, q, v, self._hold_q)
        else:
            effort = cable_hold_tensions(self.robot, q, v, self._hold_q)
        effort = np.clip(effort, lim.effort_min, lim.effort_max)
        self._write(ActuatorCommand(names=lim.names, effort=effort))

    def _write(self, cmd: ActuatorCommand) -> None:
        try:
            self.backend.write(cmd)
        except HardwareError as err:
            self.get_logger().error(f'hold write failed: {err}; quick stop',
                                    throttle_duration_sec=1.0)
            try:
                self.backend.quick_stop()
            except HardwareError as err2:
                self.get_logger().error(f'quick stop failed: {err2}')

    def _watchdog_hold(self, trip, now: float) -> None:
        last = self._last_cmd
        self._lead.clear()
        self._hold = None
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
            try:
                self.backend.quick_stop()
            except HardwareError as err2:
                self.get_logger().error(f'watchdog quick stop failed: {err2}')
                self._event(Status(self._diag_name('watchdog'), Level.ERROR,
                                   f'hold failed: {err}; quick stop failed: {err2}'))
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
        state = self.state
        level = {BridgeState.ENABLED: Level.OK, BridgeState.DISABLED: Level.OK,
                 BridgeState.QUICK_STOP: Level.WARN, BridgeState.FAULT: Level.ERROR}[state]
        values = {'state': state.name, 'lifecycle': self._lifecycle_label(),
                  'mode': self._params['mode'], 'robot': self.robot.name,
                  'rate_hz': f"{self._params['rate_hz']:g}",
                  'achieved_hz': f'{self._achieved_hz:.2f}', 'cycles': self._cycles,
                  'late_cycles': self._late_cycles, 'backend_state': self.backend.state.name}
        text = state.name.lower()
        if self._latched is not None:
            values['supervisor'] = self._latched['message']
            text = f'fault (supervisor): {self._latched["message"]}'
        return Status(self._diag_name('bridge'), level, text, values=values)

    def _all_statuses(self, now: float) -> list:
        return [self._bridge_status(now), self._supervisor_status(now),
                self._command_status(now),
                self._watchdog_status(now)] + list(self._backend_statuses.values())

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

    def _publish_states(self, joints: Optional[ActuatorSample],
                        cables: Optional[ActuatorSample]) -> None:
        now_ns = self.get_clock().now().nanoseconds
        now_s = time.monotonic()
        self._publish_times_s.append(now_s)

        def stamp(sample) -> int:
            # the instant of the measurement (CAN: the TPDOs' arrival), not of this publish:
            # a late executor must not make old feedback look new
            age_s = now_s - sample.stamp_s
            return now_ns - int(age_s * 1e9) if 0.0 <= age_s <= _MAX_SAMPLE_AGE_S else now_ns

        if joints is not None:
            self._pub_joints.publish(arrays_to_joint_state(
                joints.names, joints.position, joints.velocity, joints.effort,
                stamp_ns=stamp(joints)))
        if self._pub_cables is not None and cables is not None:
            self._pub_cables.publish(arrays_to_joint_state(
                cables.names, cables.position, cables.velocity, cables.effort,
                stamp_ns=stamp(cables)))

    def _diag_name(self, part: str) -> str:
        return f'{self.get_name()}: {part}'

    # -- services ----------------------------------------------------------------------------
    # Every answer is the truth about the state reached: success only when the bridge ends in
    # the state the service promises, otherwise the reason. Restart inhibit: after a quick
    # stop (service, watchdog, hold failure) or a fault, enable is refused until reset_fault.
    def _answer(self, response, success: bool, message: str):
        response.success, response.message = success, message
        if success:     # one call site per severity: rclpy refuses a change at one site
            self.get_logger().info(message)
        else:
            self.get_logger().warn(message)
        return response

    def _why_not(self, what: str, after: BridgeState) -> str:
        if after is BridgeState.FAULT:
            reason = self._latched['message'] if self._latched is not None else \
                getattr(self.backend, 'fault_reason', None)
            return (f'the fault stays latched{f" ({reason})" if reason else ""}; call '
                    'reset_fault')
        if what == 'quick_stop':
            return 'not enabled: nothing to stop'
        if after is BridgeState.QUICK_STOP:
            return 'quick stop active: call reset_fault, then enable'
        return f'the backend stayed {after.name}'

    def _transition(self, what: str, action, target: BridgeState, response):
        before = self.state
        try:
            action()
        except HardwareError as err:
            response.success = False
            response.message = f'{what} failed in state {before.name}: {err}'
            self.get_logger().error(response.message)
        else:
            after = self.state
            message = f'{what}: {before.name} -> {after.name}'
            if after is not target:
                message += f' (not {target.name}: {self._why_not(what, after)})'
            self._answer(response, after is target, message)
        self.watchdog.disarm()
        self._last_cmd = None
        self._pending, self._effort_born_ns, self._hold = None, None, None
        self._lead.clear()
        self._event(self._bridge_status(time.monotonic()))
        return response

    def _srv_enable(self, request, response):
        """The short path to `activate`: in lifecycle `inactive` it takes that transition."""
        if self._lifecycle_label() == 'inactive':
            return self._via_lifecycle(self.trigger_activate, response)
        return self._enable(response)

    def _via_lifecycle(self, trigger, response):
        """Take a lifecycle transition whose callback answers `response`."""
        self._service_response = response
        try:
            trigger()
        finally:
            self._service_response = None
        return response

    def _enable(self, response):
        state = self.state
        if state is BridgeState.FAULT:
            why = f' ({self._latched["message"]})' if self._latched is not None else ''
            return self._answer(response, False,
                                f'state FAULT{why}: call reset_fault first, then enable')
        if state is BridgeState.QUICK_STOP:
            return self._answer(response, False, 'state QUICK_STOP: restart inhibited after a '
                                'quick stop; call reset_fault first, then enable')
        if state is BridgeState.ENABLED:
            return self._answer(response, True, 'enable: already ENABLED, nothing changed')
        self.supervisor.rearm(self._measured_joints())
        response = self._transition('enable', self.backend.enable, BridgeState.ENABLED,
                                    response)
        self._apply_fresh_command()
        return response

    def _apply_fresh_command(self) -> None:
        """Right after enable, apply the last valid command if it is younger than command_timeout.

        A controller that already streams (e.g. gravity-compensating torques to CST drives)
        takes over at once instead of the drives' zero-torque hold; the watchdog is armed from
        that command's arrival time.
        """
        cmd, t = self.gate.last_ignored, self._ignored_s
        self.gate.last_ignored = None
        now = time.monotonic()
        if cmd is None or t is None or now - t > self.watchdog.timeout_s:
            return
        if self.backend.state is not BridgeState.ENABLED:
            return
        born_ns = self._ignored_born_ns
        if cmd.interface == 'effort':
            if born_ns is None or self.deadline.expired(born_ns,
                                                        self.get_clock().now().nanoseconds):
                return
            if self._forecast_trips(cmd, self._measured_joints(), now):
                return
        try:
            self.backend.write(cmd)
        except HardwareError as err:
            self.get_logger().error(f'applying the streaming command after enable: {err}')
            return
        self._last_cmd = cmd
        self._effort_born_ns = born_ns if cmd.interface == 'effort' else None
        self.watchdog.feed(t, cmd.interface)

    def _srv_disable(self, request, response):
        """The short path to `deactivate`: in lifecycle `active` it takes that transition."""
        if self._lifecycle_label() == 'active':
            return self._via_lifecycle(self.trigger_deactivate, response)
        return self._transition('disable', self.backend.disable, BridgeState.DISABLED, response)

    def _srv_quick_stop(self, request, response):
        return self._transition('quick_stop', self.backend.quick_stop, BridgeState.QUICK_STOP,
                                response)

    def _srv_reset_fault(self, request, response):
        """QUICK_STOP -> DISABLED, FAULT (backend or supervisor latch) -> DISABLED; never enables."""
        if self._stop.active:
            return self._answer(response, False, 'reset_fault refused: the supervisor stop is '
                                'still under way (quick stop, then disable); call it again in '
                                'a moment')
        state = self.state
        if state is BridgeState.DISABLED:
            return self._answer(response, True, 'reset_fault: no fault to reset: DISABLED -> '
                                'DISABLED')
        if state is BridgeState.ENABLED:
            return self._answer(response, False, 'reset_fault: no fault to reset; state stays '
                                'ENABLED (disable or quick_stop to stop)')
        latched = self._latched

        def reset() -> None:
            if self.backend.state is BridgeState.QUICK_STOP:
                self.backend.disable()       # a backend's reset_fault only leaves FAULT
            elif self.backend.state is BridgeState.FAULT:
                self.backend.reset_fault()
            if latched is not None and self.backend.state is not BridgeState.FAULT:
                self._latched = None
                self.supervisor.rearm(self._measured_joints())

        response = self._transition('reset_fault', reset, BridgeState.DISABLED, response)
        if latched is not None and self._latched is None:
            response.message = (f'reset_fault: FAULT (supervisor: {latched["message"]}) -> '
                                f'{self.state.name}')
            self.get_logger().info(response.message)
            self._event(self._supervisor_status(time.monotonic()))
            self._event(self._bridge_status(time.monotonic()))
        return response

    # -- shutdown ----------------------------------------------------------------------------
    def close(self) -> None:
        """Close the backend once (idempotent); logs the final state."""
        if self._closed or self.backend is None:
            return
        self._closed = True
        try:
            self.backend.close()
        except HardwareError as err:
            self._shutdown_log(f'backend close failed: {err}')
            raise
        self._shutdown_log(f'backend closed: state={self.backend.state.name}'
                           f'{self._drive_states()}')

    def _drive_states(self) -> str:
        """' drives=a:STATE,...' (master's view), ' emulated=...' (the drives' own), if known."""
        out = ''
        try:
            axes = getattr(self.backend, 'axes', None)
            if axes:
                out += ' drives=' + ','.join(f'{a.name}:{a.state.name}' for a in axes)
            em = getattr(self.backend, 'emulator', None)
            if em is not None:
                out += ' emulated=' + ','.join(f'{e.drive.name}:{e.state.name}'
                                               for e in em.drives)
        except Exception as err:  # report, never mask the shutdown
            out += f' drives=unknown ({err})'
        return out

    def _shutdown_log(self, text: str) -> None:
        if self.context.ok():
            self.get_logger().info(text)
        else:   # the context is gone (signal): rosout cannot take it, stdout can
            print(f'[INFO] [{self.get_name()}]: {text}', flush=True)

    def destroy_node(self) -> None:
        try:
            self.close()
        finally:
            super().destroy_node()


def _apply_realtime(node: HardwareBridge) -> None:
    """SCHED_FIFO for every thread the built node has (DDS, CAN cycle), logged; WARN if refused."""
    from exo_msgs_py import realtime
    text = realtime.apply(int(node._params['realtime_priority']))
    if text.startswith('WARNING'):
        node.get_logger().warn(f'realtime: {text}')
    else:
        node.get_logger().info(f'realtime: {text}')


def parameter_table(robot: str) -> list:
    """Every parameter as (name, default, description), defaults from the robot's YAML file."""
    defaults = robot_defaults(robot)
    table = [('robot', robot, _ROBOT_DESCRIPTION)]
    for name, (default, description) in PARAMETERS.items():
        value = defaults.get(name, default)
        table.append((name, [] if isinstance(value, Parameter.Type) else value, description))
    return table


def print_help(args=None) -> int:
    """Usage with every parameter and its default (for `-p robot:=NAME` if given); exit code 0."""
    robot = ros_parameter(args, 'robot') or _ROBOT_DEFAULT
    path = config_dir() / f'hardware_bridge_{robot}.yaml'
    note = (f'defaults for robot {robot} from {path}' if path.is_file() else
            f'no {path.name}: built-in defaults for robot {robot}')
    summary = ' '.join(__doc__.split('\n\n')[:2])
    return node_help(PACKAGE, 'hardware_bridge', summary, parameter_table(robot),
                     note + '; another robot: --help --ros-args -p robot:=NAME')


def main(args=None) -> int:
    if wants_help(args):
        return print_help(args)
    ros_init(args)
    node = None
    code = 0
    try:
        node = HardwareBridge()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ExoError as err:        # bad parameters, unknown robot, a drive that would not boot
        print(f'hardware_bridge: {type(err).__name__}: {err}', file=sys.stderr)
        code = 1
    except Exception:
        if rclpy.ok():
            raise
        # a signal shut the context down while the executor was between waits: a clean stop
    finally:
        ignore_stop_signals()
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
