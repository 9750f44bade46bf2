"""`cable_allocator` node: joint torque commands -> cable tension commands (paper 002).

Subscribes `joint_command` (sensor_msgs/JointState, effort [N m] by joint name) and
`joint_states` (measured q, qdot); for every valid command it publishes `cable_command`
(sensor_msgs/JointState, names = robot.cable_names, effort = tension [N]), so tensions follow
the command rate. A watchdog at `rate_hz` covers lost input: when no valid command arrived for
`input_timeout_s`, it publishes the tensions that hold the arm still at the last measured q
(gravity only), or t_min when that is infeasible or no joint state was ever received. A command
the cables cannot make is sent as gravity plus the largest feasible fraction of the rest.

Start-up: until the first joint state arrives (at most `state_wait_s`), a command is not
allocated and that is logged once as INFO ("waiting for the first joint state"); after that long
without one it is an ERROR. Never sent: tensions from a stale command (stamp older than
`input_timeout_s`), a malformed one (unknown or missing names, wrong lengths), a non-finite one,
or one that arrives while `joint_states` is stale. Every published tension lies within [t_min,
t_max]. `diagnostics` reports method, feasible, residual, margin, solve time and the mode
(command, hold, t_min).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState

from exo_msgs_py import qos, realtime, topics
from exo_msgs_py.cli import node_help, wants_help
from exo_msgs_py.node import spin
from exo_msgs_py.conversions import (Level, Status, arrays_to_joint_state, joint_state_to_arrays,
                                     statuses_to_diagnostic_array)
from exo_msgs_py.errors import ExoError, MessageError

from ..errors import ControllerError
from ..tension import AllocationMethod, AllocationResult, TensionAllocator

__all__ = ['CableAllocatorNode', 'main']

_NAME = 'cable_allocator'

# name -> (built-in default, description); config/cable_allocator.yaml overrides the defaults
PARAMETERS = {
    'robot': ('cable4', 'cable-driven robot model (exo_description name)'),
    'method': ('min_norm', 'tension allocation: min_norm, min_sum or safety'),
    't_min': (-1.0, "lower tension bound for every cable [N]; < 0: the robot geometry's "
                    'tension_min_n'),
    't_max': (-1.0, "upper tension bound for every cable [N]; < 0: the robot geometry's "
                    'tension_max_n'),
    'input_timeout_s': (0.2, 'a command older than this is stale; no valid command (or joint '
                             'state) for this long -> hold tensions [s]'),
    'rate_hz': (50.0, 'watchdog rate: how often hold tensions are sent while the input is lost '
                      '[Hz]'),
    'diagnostics_rate_hz': (2.0, 'diagnostics publishing rate [Hz]'),
    'state_wait_s': (5.0, 'start-up: how long to wait for the first joint state before not '
                          'having one is an ERROR (before: INFO) [s]'),
    'realtime_priority': (50, 'SCHED_FIFO priority of every thread of this process (1..99; '
                              '0 = off): the allocator is in the cable arm\'s torque loop, at the '
                              'priority of the controller and the bridge'),
}
_RANGES = {'input_timeout_s': (0.001, 10.0), 'rate_hz': (1.0, 1000.0),
           'diagnostics_rate_hz': (0.1, 100.0), 'state_wait_s': (0.0, 600.0)}


def _config_dir() -> Path:
    here = Path(__file__).resolve().parent.parent.parent / 'config'
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('exo_controller')) / 'config'


class CableAllocatorNode(Node):
    """Thin ROS wrapper around `TensionAllocator`."""

    def __init__(self, **kwargs) -> None:
        super().__init__(_NAME, **kwargs)
        self._declare_parameters()
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self._validate(p)
        from exo_description.model import load_robot
        self.robot = load_robot(p['robot'])
        if not self.robot.is_cable_driven:
            raise ControllerError(f'robot={p["robot"]!r} is not cable driven')
        self.allocator = TensionAllocator(
            self.robot, p['method'],
            t_min=None if p['t_min'] < 0.0 else p['t_min'],
            t_max=None if p['t_max'] < 0.0 else p['t_max'])
        self.timeout_ns = int(p['input_timeout_s'] * 1e9)
        self.state_wait_ns = int(p['state_wait_s'] * 1e9)
        self._started_ns = self._now_ns()
        self._wait_logged = False
        self.cable_names = tuple(self.robot.cable_names)
        self._q: Optional[np.ndarray] = None
        self._qd: Optional[np.ndarray] = None
        self._state_ns: Optional[int] = None       # node clock when the last state arrived
        self._command_ns: Optional[int] = None     # node clock of the last valid command
        self._last: Optional[AllocationResult] = None
        self._mode = 'waiting'
        self._rejected = 0
        self._last_error = ''
        self._pub = self.create_publisher(JointState, topics.CABLE_COMMAND, qos.COMMAND)
        self._diag = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, qos.DIAGNOSTICS)
        # newest samples only: a backlog of torque commands would be allocated late
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_state, qos.LATEST)
        self.create_subscription(JointState, topics.JOINT_COMMAND, self._on_command, qos.LATEST)
        self.create_timer(1.0 / p['rate_hz'], self._on_watchdog)
        self.create_timer(1.0 / p['diagnostics_rate_hz'], self._publish_diagnostics)
        self.get_logger().info(
            f'{self.robot.name}: method={self.allocator.method.value} cables={self.cable_names} '
            f't_min={self.allocator.t_min.tolist()} t_max={self.allocator.t_max.tolist()} N '
            f'input_timeout={p["input_timeout_s"]} s')

    # -- parameters ------------------------------------------------------------------------
    def _declare_parameters(self) -> None:
        for name, default, text in parameter_table():
            d = ParameterDescriptor(description=text, read_only=True)
            low, high = _RANGES.get(name, (None, None))
            if low is not None:
                d.floating_point_range = [FloatingPointRange(from_value=low, to_value=high)]
            self.declare_parameter(name, default, d)

    @staticmethod
    def _validate(p: dict) -> None:
        methods = [m.value for m in AllocationMethod]
        if p['method'] not in methods:
            raise ControllerError(f'method={p["method"]!r} is not one of {methods}')
        if p['t_min'] >= 0.0 and p['t_max'] >= 0.0 and p['t_max'] <= p['t_min']:
            raise ControllerError(f't_max={p["t_max"]} must exceed t_min={p["t_min"]}')
        for key in ('input_timeout_s', 'rate_hz', 'diagnostics_rate_hz'):
            if not p[key] > 0.0:
                raise ControllerError(f'{key}={p[key]} must be > 0')
        if not p['state_wait_s'] >= 0.0:
            raise ControllerError(f"state_wait_s={p['state_wait_s']} must be >= 0")
        prio = p['realtime_priority']
        if isinstance(prio, bool) or not isinstance(prio, int) or not 0 <= prio <= 99:
            raise ControllerError(f'realtime_priority={prio!r} must be an integer in 0..99 '
                                  '(0 = off)')

    # -- callbacks -------------------------------------------------------------------------
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _on_state(self, msg: JointState) -> None:
        try:
            arrays = joint_state_to_arrays(msg, self.robot.joint_names, required=('position',))
        except MessageError as err:
            self._reject(f'joint_states rejected: {err}')
            return
        self._q = arrays.position
        self._qd = arrays.velocity if arrays.velocity is not None else np.zeros(self.robot.nq)
        self._state_ns = self._now_ns()

    def _on_command(self, msg: JointState) -> None:
        now = self._now_ns()
        try:
            arrays = joint_state_to_arrays(msg, self.robot.joint_names, required=('effort',))
            if arrays.stamp_ns != 0:
                age = now - arrays.stamp_ns
                if age > self.timeout_ns:
                    raise MessageError('header.stamp', f'command is {age * 1e-9:.3f} s old, '
                                       f'older than input_timeout_s={self.timeout_ns * 1e-9} s')
                if age < -self.timeout_ns:
                    raise MessageError('header.stamp',
                                       f'command is {-age * 1e-9:.3f} s in the future')
            if self._state_ns is None and now - self._started_ns <= self.state_wait_ns:
                self._wait_for_first_state()
                return
            if self._state_ns is None or now - self._state_ns > self.timeout_ns:
                raise MessageError('joint_states', 'no fresh joint state; cannot allocate')
            result = self.allocator.allocate(self._q, arrays.effort, qd=self._qd)
        except (ExoError, ValueError) as err:
            self._reject(f'joint_command rejected: {err}')
            return
        self._command_ns = now
        self._send(result, 'command', now)

    def _on_watchdog(self) -> None:
        now = self._now_ns()
        if self._command_ns is not None and now - self._command_ns <= self.timeout_ns:
            return
        mode, result = 't_min', None
        if self._q is not None:
            try:
                result = self.allocator.hold(self._q)
            except (ExoError, ValueError) as err:
                self._reject(f'hold tensions failed: {err}')
            if result is not None and result.feasible:
                mode = 'hold'
        if mode == 't_min':
            t = self.allocator.t_min.copy()
            result = AllocationResult(
                tensions_n=t, feasible=False,
                residual_nm=float('inf') if result is None else result.residual_nm,
                margin_n=0.0, method=self.allocator.method.value, solve_time_s=0.0,
                status='no joint state' if result is None else f'hold infeasible ({result.status})')
        if self._mode == 'waiting':
            self.get_logger().info(f'no input yet: sending {mode} tensions')
        elif self._mode not in ('hold', 't_min'):
            self.get_logger().warning(f'input lost for more than {self.timeout_ns * 1e-9} s: '
                                      f'sending {mode} tensions')
        self._send(result, mode, now)

    # -- output ----------------------------------------------------------------------------
    def _send(self, result: AllocationResult, mode: str, now: int) -> None:
        t = np.clip(result.tensions_n, self.allocator.t_min, self.allocator.t_max)
        if not np.all(np.isfinite(t)):
            t = self.allocator.t_min.copy()
        self._pub.publish(arrays_to_joint_state(self.cable_names, effort=t, stamp_ns=now))
        self._last = result
        self._mode = mode

    def _wait_for_first_state(self) -> None:
        """Start-up: a command before the first joint state is not allocated; INFO, not ERROR."""
        self._rejected += 1
        self._last_error = 'waiting for the first joint state; command not allocated'
        if not self._wait_logged:
            self._wait_logged = True
            self.get_logger().info(f'waiting for the first joint state on {topics.JOINT_STATES} '
                                   f'(ERROR after state_wait_s={self.state_wait_ns * 1e-9:g} s); '
                                   'joint_command is not allocated until then')
        self._publish_diagnostics(Level.WARN, self._last_error)

    def _reject(self, reason: str) -> None:
        self._rejected += 1
        self._last_error = reason
        self.get_logger().error(reason, throttle_duration_sec=1.0)
        self._publish_diagnostics(Level.ERROR, reason)

    def _publish_diagnostics(self, level: Optional[Level] = None, message: str = '') -> None:
        r = self._last
        if level is None:
            if r is None:
                level, message = Level.WARN, 'waiting for input'
            elif self._mode in ('hold', 't_min'):
                level, message = Level.WARN, f'input lost: sending {self._mode} tensions'
            elif not r.feasible and r.scale < 1.0:
                level, message = Level.WARN, (f'infeasible command: gravity plus {r.scale:.3f} of '
                                              'the rest sent')
            elif not r.feasible:
                level, message = Level.WARN, 'infeasible command: nearest admissible tensions sent'
            else:
                level, message = Level.OK, 'allocating'
        values = {'method': self.allocator.method.value, 'mode': self._mode,
                  'rejected': self._rejected, 'last_error': self._last_error}
        if r is not None:
            values.update({'feasible': r.feasible, 'scale': f'{r.scale:.4f}',
                           'residual_nm': f'{r.residual_nm:.3e}',
                           'margin_n': f'{r.margin_n:.4f}',
                           'solve_time_s': f'{r.solve_time_s:.6f}', 'status': r.status,
                           'tensions_n': ' '.join(f'{x:.3f}' for x in r.tensions_n)})
        status = Status(name=f'{self.get_name()}: tension allocation', level=level,
                        message=message, hardware_id=self.robot.name,
                        values={k: str(v) for k, v in values.items()})
        self._diag.publish(statuses_to_diagnostic_array([status], self._now_ns()))


def _load_defaults() -> dict:
    import yaml
    path = _config_dir() / 'cable_allocator.yaml'
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except OSError:
        return {}
    node = data.get(_NAME, data.get('/**', {}))
    return dict(node.get('ros__parameters', {}))


def parameter_table() -> list:
    """Every parameter as (name, default, description), defaults from cable_allocator.yaml."""
    defaults = _load_defaults()
    table = []
    for name, (default, text) in PARAMETERS.items():
        value = defaults.get(name, default)
        table.append((name, float(value) if isinstance(default, float) else value, text))
    return table


def print_help(args=None) -> int:
    """Usage with every parameter and its default; exit code 0."""
    path = _config_dir() / 'cable_allocator.yaml'
    note = f'defaults from {path}' if path.is_file() else 'built-in defaults'
    return node_help('exo_controller', _NAME, __doc__.split('\n\n')[0], parameter_table(), note)


def main(args=None) -> None:
    if wants_help(args):
        raise SystemExit(print_help(args))
    def build() -> CableAllocatorNode:
        node = CableAllocatorNode()     # then SCHED_FIFO for its threads, DDS included
        realtime.apply_logged(node.get_logger(), node.get_parameter('realtime_priority').value)
        return node
    spin(build, _NAME, args, start_errors=(ExoError, ValueError), exit_code=1)


if __name__ == '__main__':
    main()
