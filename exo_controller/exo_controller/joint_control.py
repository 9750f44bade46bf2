"""The joint controller's per-cycle logic, without ROS: `JointControlLoop`.

The `joint_controller` node only converts messages and calls this class; an offline replay
calls it the same way with recorded inputs. One time base for everything: `now_s`, seconds on
a monotonic clock (the node uses its steady clock).

Each `step(now_s, state=None, reference=None)` first takes the new inputs given (a
`StateInput`; a `TrajectoryInput`, `GoalInput` or `RejectedInput`), then:

1. no valid joint state ever received -> no command, diagnostics ERROR;
2. picks the mode: *track* (the law on the reference) or *hold* (the safe law: hold the
   latched measured position with gravity compensation, `safety.HoldLaw`). Hold when
   - there is no reference yet (level OK: nothing to do),
   - the state is stale (older than `command_timeout_s` by receive time) or the last state
     input was invalid (non-finite, wrong size/joints) -> ERROR; the law resumes when a fresh
     valid state arrives,
   - the reference was rejected (malformed, non-finite, wrong joints, collinear VSDH plane)
     or is stale -> ERROR, until a new valid reference arrives.
   A trajectory is stale when its time origin (header stamp) already lay more than
   `command_timeout_s` in the past when it arrived (an old plan, e.g. a transient-local
   leftover, is never started half-way), and, if `reference_timeout_s > 0` (streaming
   references), when no reference arrived for that long. After its last point a trajectory
   holds that point with the law (a planned stop, not a fault);
3. torque laws: law torque -> per-joint VSD softening (track mode) -> clamp to the URDF
   effort limits (WARN naming the joints) -> HTF smoothing of every step, and an HTF ramp at
   each change of mode and from zero at the first command or after a state fault, so a joint
   never jumps (VSDH: HTF acts on the torque without the plane term and the constraint force
   is solved for the smoothed torque, so a ramp does not push the end point off the plane); `position` law: reference streamed at `stream_rate_hz`, clamped to the joint
   and velocity limits.
"""
from __future__ import annotations

import enum
import math
from pathlib import Path
from dataclasses import dataclass, fields, replace
from collections.abc import Mapping as MappingABC
from typing import Any, Callable, Mapping, Optional, Sequence, Tuple, Union

import numpy as np
import yaml

from exo_msgs_py.conversions import Level, Status

from .computed_torque import ComputedTorque
from .errors import ControllerError, ControllerInputError
from .htf import HtfSmoother
from .pd_gravity import PdGravity, joint_gains
from .position_stream import PositionStream
from .prediction import StatePredictor
from .timing import LoopTiming
from .reference import JointTrajectoryReference
from .safety import HoldLaw, check_vector
from .vsd import VirtualSpringDamper, VsdParams
from .vsdh import LAMBDA_MODES, Vsdh

__all__ = ['Law', 'Mode', 'LoopParams', 'PARAMETERS', 'StateInput', 'TrajectoryInput', 'GoalInput',
           'RejectedInput', 'JointCommand', 'JointControlLoop', 'config_dir', 'load_defaults',
           'load_loop_params']

STATUS_NAME = 'joint_controller'


class Law(str, enum.Enum):
    VSDH = 'vsdh'
    PD_GRAVITY = 'pd_gravity'
    COMPUTED_TORQUE = 'computed_torque'
    POSITION = 'position'


class Mode(str, enum.Enum):
    TRACK = 'track'
    HOLD = 'hold'


# the members the cycle uses, looked up once: reading an enum member off its class costs about
# 0.1 us in Python 3.11, and a cycle reads a dozen
_TRACK, _HOLD = Mode.TRACK, Mode.HOLD
_MODE_VALUES = {mode: mode.value for mode in Mode}
_OK, _WARN, _ERROR = Level.OK, Level.WARN, Level.ERROR


@dataclass(frozen=True)
class LoopParams:
    """Everything the loop needs besides the robot; gains are per joint (n,) or scalars."""

    law: str = 'computed_torque'
    pd_kp: Sequence[float] = (100.0,)
    pd_kd: Sequence[float] = (10.0,)
    ct_kp: Sequence[float] = (100.0,)
    ct_kd: Sequence[float] = (20.0,)
    ct_ki: Sequence[float] = (0.0,)
    ct_integral_limit_rad_s: float = 0.05
    vsdh_damping: Sequence[float] = (2.0,)
    vsdh_stiffness: Sequence[float] = (400.0, 400.0, 400.0)
    lambda_mode: str = 'constraint'
    lambda_gain: float = 50.0
    plane_omega_rad_s: float = 0.0      # 0: 0.3 * rate_hz (the plane decay per sample period)
    spring_saturation_m: float = 0.05
    posture_gain: Sequence[float] = (0.0,)
    plane_zeta: float = 1.0
    hold_kp: Sequence[float] = (50.0,)
    hold_kd: Sequence[float] = (5.0,)
    htf_steps: int = 10
    htf_step_threshold_nm: float = 0.5
    vsd_enabled: Sequence[bool] = (False,)
    vsd_j_m: float = 0.05
    vsd_b_m: float = 0.3
    vsd_k_s: float = 10.0
    vsd_b_s: float = 1.012
    rate_hz: float = 200.0
    command_timeout_s: float = 0.25
    reference_timeout_s: float = 0.0
    stream_rate_hz: float = 20.0
    delay_compensation: bool = True
    delay_budget_s: float = 0.04
    command_delay_s: float = -1.0       # < 0: as the bridge measures it
    max_prediction_s: float = 0.06
    friction_viscous: Sequence[float] = (0.0,)
    friction_coulomb: Sequence[float] = (0.0,)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> 'LoopParams':
        """From a flat mapping of node parameter names (`PARAMETERS`) or field names."""
        known = {f.name for f in fields(cls)}
        conv = {}
        for k, v in values.items():
            name = PARAMETERS.get(k, k)
            if name not in known:
                raise ControllerInputError(f'unknown joint controller parameter {k!r}')
            conv[name] = tuple(v) if isinstance(v, (list, tuple, np.ndarray)) else v
        return cls(**conv)


# node parameter name -> LoopParams field (the node's YAML uses the dotted names)
PARAMETERS = {
    'law': 'law',
    'pd_gravity.kp': 'pd_kp', 'pd_gravity.kd': 'pd_kd',
    'computed_torque.kp': 'ct_kp', 'computed_torque.kd': 'ct_kd',
    'computed_torque.ki': 'ct_ki', 'computed_torque.integral_limit': 'ct_integral_limit_rad_s',
    'vsdh.damping': 'vsdh_damping', 'vsdh.stiffness': 'vsdh_stiffness',
    'vsdh.lambda_mode': 'lambda_mode', 'vsdh.lambda_gain': 'lambda_gain',
    'vsdh.plane_omega': 'plane_omega_rad_s', 'vsdh.plane_zeta': 'plane_zeta',
    'vsdh.spring_saturation': 'spring_saturation_m', 'vsdh.posture_gain': 'posture_gain',
    'hold.kp': 'hold_kp', 'hold.kd': 'hold_kd',
    'htf_steps': 'htf_steps', 'htf_step_threshold': 'htf_step_threshold_nm',
    'vsd.enabled': 'vsd_enabled', 'vsd.j_m': 'vsd_j_m', 'vsd.b_m': 'vsd_b_m',
    'vsd.k_s': 'vsd_k_s', 'vsd.b_s': 'vsd_b_s',
    'rate_hz': 'rate_hz', 'command_timeout': 'command_timeout_s',
    'reference_timeout': 'reference_timeout_s', 'stream_rate_hz': 'stream_rate_hz',
    'delay_compensation': 'delay_compensation', 'delay_budget': 'delay_budget_s',
    'command_delay': 'command_delay_s', 'max_prediction': 'max_prediction_s',
    'friction.viscous': 'friction_viscous', 'friction.coulomb': 'friction_coulomb',
}


@dataclass(frozen=True, init=False)
class StateInput:
    """A measured joint state in robot joint order: q [rad], v [rad/s] (None if not measured)."""

    q: Any
    v: Any
    received_s: float
    names: Optional[Sequence[str]] = None
    stamp_s: Optional[float] = None      # measurement time (loop time base); None: received_s

    def __init__(self, q: Any, v: Any, received_s: float, names: Optional[Sequence[str]] = None,
                 stamp_s: Optional[float] = None) -> None:
        # one per joint state: a dict update, not the frozen dataclass's setattr per field
        self.__dict__.update(q=q, v=v, received_s=received_s, names=names, stamp_s=stamp_s)


@dataclass(frozen=True)
class TrajectoryInput:
    """A trajectory whose time 0 is at `start_s` (loop time base), received at `received_s`."""

    trajectory: JointTrajectoryReference
    start_s: float
    received_s: float

    @classmethod
    def from_arrays(cls, arrays, received_s: float, clock_offset_s: float = 0.0) -> 'TrajectoryInput':
        """From validated `TrajectoryArrays`: time 0 at the header stamp mapped onto the loop's
        time base (`stamp + clock_offset_s`), or at `received_s` when the stamp is zero.

        The node passes clock_offset_s = monotonic now - ROS now; a replay whose loop time is
        the bag's ROS time passes 0.
        """
        start = received_s if arrays.stamp_ns == 0 else arrays.stamp_ns * 1e-9 + clock_offset_s
        return cls(JointTrajectoryReference.from_arrays(arrays), start, received_s)


@dataclass(frozen=True)
class GoalInput:
    """A Cartesian goal point (3,) [m] for VSDH."""

    point: Any
    received_s: float


@dataclass(frozen=True)
class RejectedInput:
    """A reference or state message that failed validation at the edge (e.g. MessageError)."""

    what: str          # 'reference' or 'state'
    reason: str
    received_s: float


@dataclass(frozen=True, init=False)
class JointCommand:
    """What to publish on joint_command; the filled fields say the interface."""

    names: tuple
    effort: Optional[np.ndarray] = None
    position: Optional[np.ndarray] = None
    velocity: Optional[np.ndarray] = None
    mode: Mode = Mode.TRACK

    def __init__(self, names: tuple, effort: Optional[np.ndarray] = None,
                 position: Optional[np.ndarray] = None, velocity: Optional[np.ndarray] = None,
                 mode: Mode = Mode.TRACK) -> None:
        # one per cycle: a dict update, not the frozen dataclass's setattr per field
        self.__dict__.update(names=names, effort=effort, position=position, velocity=velocity,
                             mode=mode)


class _Values(MappingABC):
    """A status's values; an entry given as (function, argument) is formatted, function(argument),
    only when read, since most cycles' diagnostics are never published (the node publishes
    changes and a heartbeat)."""

    __slots__ = ('_raw',)

    def __init__(self, **items: Union[str, Tuple[Callable[[Any], str], Any]]) -> None:
        self._raw = items

    @classmethod
    def of(cls, raw: dict) -> '_Values':
        """The values of `raw` (taken, not copied): one cycle's entries, built as a dict."""
        values = object.__new__(cls)
        values._raw = raw
        return values

    def __setitem__(self, key: str, value: Union[str, Tuple[Callable[[Any], str], Any]]) -> None:
        self._raw[key] = value

    def update(self, other: Mapping) -> None:
        self._raw.update(other)

    def __getitem__(self, key: str) -> str:
        value = self._raw[key]
        return value[0](value[1]) if type(value) is tuple else value

    def __iter__(self):
        return iter(self._raw)

    def __len__(self) -> int:
        return len(self._raw)

    def __repr__(self) -> str:
        return repr(dict(self.items()))


# the formatters of the lazily formatted status values
_f3, _f4 = '{:.3f}'.format, '{:.4f}'.format


def _max_abs(effort: np.ndarray) -> str:
    return f'{float(np.abs(effort).max()):.3f}'


def _plane_distance(out) -> str:
    return f'{out.plane_distance_m:.3e}'


def _goal_error(out) -> str:
    return f'{float(np.linalg.norm(out.dx)):.3e}'


def _checked(values, n: int, field: str) -> np.ndarray:
    """`check_vector` (a finite float copy of shape (n,)) with its checks in plain floats for the
    valid input of every cycle; an invalid one gets `check_vector`'s own error."""
    return _checked_list(values, n, field)[0]


def _checked_list(values, n: int, field: str) -> tuple:
    """`_checked`'s array and the same values as a list of floats. A finite sum means finite
    entries; a non-finite one (NaN, inf or an overflow) takes the per-entry test."""
    arr = np.array(values, dtype=float)
    if arr.shape == (n,):
        values = arr.tolist()
        if math.isfinite(sum(values)) or all(map(math.isfinite, values)):
            return arr, values
    arr = check_vector(arr, n, field)
    return arr, arr.tolist()


def _clamped(values: list, bounds: list) -> tuple:
    """`safety.clamp_effort`'s min(max(tau, -limit), limit) in plain floats with numpy's
    comparisons (a NaN passes through, as there), and which entries it changed: (the list, a
    tuple of bools, or None if it changed none). Unchanged entries are the same objects."""
    out, key = [], []
    for t, (lo, hi) in zip(values, bounds):
        c = lo if not t >= lo and t == t else t
        if c > hi:
            c = hi
        out.append(c)
        key.append(c is not t)
    return out, (tuple(key) if True in key else None)


_new = object.__new__


def _status(level: Level, message: str, values: Mapping) -> Status:
    """Status(STATUS_NAME, level, message, values=values) without the frozen dataclass's
    per-field object.__setattr__ calls (the every-cycle status; the same object in every
    respect)."""
    status = _new(Status)
    status.__dict__.update(name=STATUS_NAME, level=level, message=message, hardware_id='',
                           values=values)
    return status


def _robot_array(values, n: int, field_name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.size == 1:
        arr = np.full(n, float(arr.reshape(-1)[0]))
    return joint_gains(arr, n, field_name)


def config_dir() -> Path:
    """This package's config folder: the source tree, else the installed share folder."""
    here = Path(__file__).resolve().parent.parent / 'config'
    if here.is_dir():
        return here
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('exo_controller')) / 'config'


def load_defaults(robot: str) -> dict:
    """Flat {dotted name: value} from config/joint_controller_<robot>.yaml ({} if none)."""
    path = config_dir() / f'joint_controller_{robot}.yaml'
    if not path.is_file():
        return {}
    doc = yaml.safe_load(path.read_text()) or {}
    params = next(iter(doc.values())).get('ros__parameters', {}) if doc else {}
    flat = {}

    def walk(prefix, node):
        for k, v in node.items():
            name = f'{prefix}{k}'
            if isinstance(v, dict):
                walk(name + '.', v)
            else:
                flat[name] = v
    walk('', params)
    return flat


# LoopParams fields that shape the loop rather than tune it: read-only at runtime
RUNTIME_FIXED = frozenset({'law', 'rate_hz', 'lambda_mode', 'vsd_enabled', 'delay_compensation',
                           'stream_rate_hz'})
_PARAMETER_OF = {field_name: name for name, field_name in PARAMETERS.items()}


def load_loop_params(robot: str, **overrides) -> LoopParams:
    """LoopParams from config/joint_controller_<robot>.yaml, with `overrides` (field names)."""
    return replace(LoopParams.from_mapping(load_defaults(robot)), **overrides)


class JointControlLoop:
    """Reference selection, staleness, hold, law, VSD, clamp and HTF for one arm."""

    def __init__(self, robot, params: LoopParams = LoopParams()) -> None:
        self.robot = robot
        self.n = n = robot.nq
        self.names = tuple(robot.joint_names)
        try:
            self.law = Law(params.law)
        except ValueError:
            raise ControllerInputError(
                f'law={params.law!r} is not one of {[x.value for x in Law]}') from None
        for name in ('rate_hz', 'command_timeout_s'):
            val = getattr(params, name)
            if not (isinstance(val, (int, float)) and math.isfinite(val) and val > 0.0):
                raise ControllerInputError(f'{name}={val} must be finite and > 0')
        if not (math.isfinite(params.reference_timeout_s) and params.reference_timeout_s >= 0.0):
            raise ControllerInputError(f'reference_timeout_s={params.reference_timeout_s} must be >= 0')
        if not (math.isfinite(params.max_prediction_s) and params.max_prediction_s > 0.0):
            raise ControllerInputError(f'max_prediction={params.max_prediction_s} must be > 0 [s]')
        if not (math.isfinite(params.delay_budget_s) and params.delay_budget_s >= 0.0):
            raise ControllerInputError(f'delay_budget={params.delay_budget_s} must be >= 0 [s]')
        if not math.isfinite(params.command_delay_s):
            raise ControllerInputError(f'command_delay={params.command_delay_s} must be finite')
        self.params = params
        self._law_name = self.law.value
        self._vsdh_law, self._position_law = self.law is Law.VSDH, self.law is Law.POSITION
        self._idle_message = {m: f'{m.value}ing with {self.law.value}' for m in Mode}
        self.period_s = period = 1.0 / params.rate_hz
        # damping held over the loop's unpredicted delay as well as its period (see prediction.py)
        damping_period = max(period, params.delay_budget_s)
        self.max_frequency_rad_s = max_freq = (0.5 / params.delay_budget_s
                                               if params.delay_budget_s > 0 else None)
        self.hold_law = HoldLaw(robot, _robot_array(params.hold_kp, n, 'hold.kp'),
                                _robot_array(params.hold_kd, n, 'hold.kd'), damping_period,
                                max_freq)
        self.vsdh: Optional[Vsdh] = None
        self.tracker = None
        if self.law is Law.VSDH:
            if params.lambda_mode not in LAMBDA_MODES:
                raise ControllerInputError(f'lambda_mode={params.lambda_mode!r} is not one of {LAMBDA_MODES}')
            stiff = np.asarray(params.vsdh_stiffness, dtype=float)
            if stiff.size == 1:
                stiff = np.full(3, float(stiff.reshape(-1)[0]))
            omega = params.plane_omega_rad_s or 0.3 * params.rate_hz
            self.vsdh = Vsdh(robot, _robot_array(params.vsdh_damping, n, 'vsdh.damping'), stiff,
                             params.lambda_mode, params.lambda_gain, omega, params.plane_zeta,
                             sample_period_s=damping_period,
                             spring_saturation_m=params.spring_saturation_m,
                             posture_gain=_robot_array(params.posture_gain, n, 'vsdh.posture_gain'),
                             max_frequency_rad_s=max_freq)
        elif self.law is Law.PD_GRAVITY:
            self.tracker = PdGravity(robot, _robot_array(params.pd_kp, n, 'pd_gravity.kp'),
                                     _robot_array(params.pd_kd, n, 'pd_gravity.kd'),
                                     sample_period_s=damping_period,
                                     max_frequency_rad_s=max_freq)
        elif self.law is Law.COMPUTED_TORQUE:
            self.tracker = ComputedTorque(robot, _robot_array(params.ct_kp, n, 'computed_torque.kp'),
                                          _robot_array(params.ct_kd, n, 'computed_torque.kd'),
                                          _robot_array(params.ct_ki, n, 'computed_torque.ki'),
                                          params.ct_integral_limit_rad_s)
        self.stream = PositionStream(robot, params.stream_rate_hz) if self.law is Law.POSITION else None
        vsd_on = np.asarray(params.vsd_enabled, dtype=bool).reshape(-1)
        if vsd_on.size == 1:
            vsd_on = np.full(n, bool(vsd_on[0]))
        if vsd_on.size != n:
            raise ControllerInputError(f'vsd_enabled has {vsd_on.size} values but the robot has {n} joints')
        self.vsd = VirtualSpringDamper(n, VsdParams(j_m=params.vsd_j_m, b_m=params.vsd_b_m,
                                                    k_s=params.vsd_k_s, b_s=params.vsd_b_s),
                                       enabled=vsd_on)
        self._vsd_any = bool(vsd_on.any())
        self.htf = HtfSmoother(n, int(params.htf_steps), params.htf_step_threshold_nm)
        self._effort_limit = np.asarray(robot.effort_limit, dtype=float).tolist()
        self._effort_bounds = [(-lim, lim) for lim in self._effort_limit]
        self._max_dt_s = 10.0 / params.rate_hz
        self._clamp_message: dict = {}
        self.predictor = None
        if params.delay_compensation and self.law is not Law.POSITION:
            self.predictor = StatePredictor(
                robot, max_horizon_s=params.max_prediction_s,
                viscous_friction=_robot_array(params.friction_viscous, n, 'friction.viscous'),
                coulomb_friction=_robot_array(params.friction_coulomb, n, 'friction.coulomb'))
        self.timing = LoopTiming()
        # state
        self._q: Optional[np.ndarray] = None
        self._v: Optional[np.ndarray] = None
        self._q_list: Optional[list] = None      # _q and _v as lists (the predictor's form)
        self._v_list: Optional[list] = None
        self._state_s: float = -math.inf
        self._stamp_s: float = -math.inf
        self._observed_stamp_s: float = -math.inf
        self._state_error: Optional[str] = None
        self._ref: Optional[Union[TrajectoryInput, GoalInput]] = None
        self._ref_error: Optional[str] = None
        self._plane_pending = False
        self._notice: Optional[str] = None       # an ignored input, reported once as WARN
        self._plane_target: Optional[np.ndarray] = None
        self._mode: Optional[Mode] = None
        self._q_hold: Optional[np.ndarray] = None
        self._last_step_s: Optional[float] = None
        self._last_output: Optional[np.ndarray] = None
        self._was_state_fault = True
        self._tracked_ref = None
        self._clamped = False
        self._command_delay_s: Optional[float] = None
        self._timing_s = -math.inf
        self._timing_values: dict = {}
        self._delay_warning: Optional[str] = None

    # -- runtime tuning ------------------------------------------------------------------
    def retune(self, params: LoopParams) -> list:
        """Take new gains and limits between two cycles; returns the changed field names.

        Every value is checked as at start (a bad one raises ControllerInputError naming it and
        nothing changes); the fields of `RUNTIME_FIXED` cannot change. The reference, the goal's
        plane, the prediction's history and the timing figures are kept; the output ramps from
        the last torque to the new law's along HTF, so a new gain makes no torque step.
        """
        changed = [f.name for f in fields(LoopParams)
                   if getattr(params, f.name) != getattr(self.params, f.name)]
        fixed = [name for name in changed if name in RUNTIME_FIXED]
        if fixed:
            raise ControllerInputError(f'{_PARAMETER_OF.get(fixed[0], fixed[0])} is read-only at '
                                       'runtime (restart the node to change it)')
        if not changed:
            return []
        fresh = JointControlLoop(self.robot, params)
        self.params = params
        self.max_frequency_rad_s = fresh.max_frequency_rad_s
        self.hold_law = fresh.hold_law
        if self.vsdh is not None:
            fresh.vsdh.x_d, fresh.vsdh.plane = self.vsdh.x_d, self.vsdh.plane
            self.vsdh = fresh.vsdh
        if self.tracker is not None:
            integral = getattr(self.tracker, 'integral', None)
            self.tracker = fresh.tracker
            if integral is not None and hasattr(self.tracker, 'integral'):
                self.tracker.integral = np.clip(integral, -params.ct_integral_limit_rad_s,
                                                params.ct_integral_limit_rad_s)
        if any(name.startswith('vsd_') for name in changed):
            self.vsd = fresh.vsd
        if self.predictor is not None:
            self.predictor.retune(fresh.predictor)
        self.htf = fresh.htf
        if self._last_output is not None:
            self.htf.ramp_from(self._last_output)
        return changed

    # -- inputs --------------------------------------------------------------------------
    def set_state(self, state: StateInput) -> None:
        try:
            if state.names is not None and tuple(state.names) != self.names:
                raise ControllerInputError(f'state joint names {list(state.names)} are not '
                                           f'{list(self.names)}')
            q, q_list = _checked_list(state.q, self.n, 'joint_states.position')
            if state.v is None:
                if self.law is not Law.POSITION:
                    raise ControllerInputError('joint_states.velocity is empty; torque laws need it')
                v = np.zeros(self.n)
                v_list = v.tolist()
            else:
                v, v_list = _checked_list(state.v, self.n, 'joint_states.velocity')
        except ControllerError as err:
            self._state_error = str(err)
            return
        self._q, self._v, self._state_s, self._state_error = q, v, float(state.received_s), None
        self._q_list, self._v_list = q_list, v_list
        self._stamp_s = float(state.received_s if state.stamp_s is None else state.stamp_s)

    def set_reference(self, ref: Union[TrajectoryInput, GoalInput, RejectedInput]) -> None:
        if isinstance(ref, RejectedInput):
            if ref.what == 'state':
                self._state_error = ref.reason
            else:
                self._ref, self._ref_error = None, f'reference rejected: {ref.reason}'
            return
        try:
            if isinstance(ref, TrajectoryInput):
                traj = ref.trajectory
                if traj.n != self.n:
                    raise ControllerInputError(f'trajectory has {traj.n} joints but the robot has {self.n}')
                if traj.joint_names is not None and tuple(traj.joint_names) != self.names:
                    raise ControllerInputError(f'trajectory joint names {list(traj.joint_names)} '
                                               f'are not {list(self.names)}')
                lateness = ref.received_s - (ref.start_s + traj.start_s)
                if lateness > self.params.command_timeout_s:
                    raise ControllerInputError(
                        f'stale trajectory: it started {lateness:.3f} s before it arrived '
                        f'(command_timeout {self.params.command_timeout_s} s)')
                if self.law is Law.VSDH:
                    p_end = self.robot.end_point(traj.positions[-1])
                    self._plane_target = p_end
                    self.vsdh.set_goal(p_end)
            elif isinstance(ref, GoalInput):
                if self.law is not Law.VSDH:
                    # a goal for the planner, not for this law: the current reference stays
                    self._notice = (f'goal_point ignored: it is used by law vsdh only, not '
                                    f'{self.law.value}')
                    return
                point = check_vector(ref.point, 3, 'goal_point')
                self._plane_target = point
                self.vsdh.set_goal(point)
            else:
                raise ControllerInputError(f'unknown reference type {type(ref).__name__}')
        except ControllerError as err:
            self._ref, self._ref_error = None, str(err)
            return
        self._ref, self._ref_error = ref, None
        self._plane_pending = self.law is Law.VSDH and self.vsdh.uses_plane

    def ramp_in(self, tau_from=None) -> None:
        """Ramp the output in from `tau_from` (default 0) along HTF, e.g. after drive enable."""
        self.htf.ramp_from(np.zeros(self.n) if tau_from is None else tau_from)

    # -- the cycle -----------------------------------------------------------------------
    def step(self, now_s: float, state: Optional[StateInput] = None,
             reference: Optional[Union[TrajectoryInput, GoalInput, RejectedInput]] = None):
        """One control cycle at `now_s`; returns (JointCommand or None, [Status])."""
        if state is not None:
            self.set_state(state)
        if reference is not None:
            self.set_reference(reference)
        last_step = self._last_step_s
        dt = (self.period_s if last_step is None
              else min(max(now_s - last_step, 1e-6), self._max_dt_s))
        self._last_step_s = now_s
        # the status values in publishing order, those with a figure formatted when read
        values = {'law': self._law_name}
        if self._q is None:
            msg = self._state_error or 'no joint state received yet'
            return None, [Status(STATUS_NAME, _ERROR, f'no valid joint state: {msg}; '
                                 'publishing nothing', values=_Values.of(values))]
        params = self.params
        problems = []
        level = _OK
        if self._notice is not None:
            problems.append(self._notice)
            level, self._notice = _WARN, None
        state_age = now_s - self._state_s
        state_fault = None
        if self._state_error is not None:
            state_fault = f'invalid joint state: {self._state_error}'
        elif state_age > params.command_timeout_s:
            state_fault = ('stale joint state: older than command_timeout '
                           f'{params.command_timeout_s} s')
        values['state_age_s'] = (_f3, state_age)
        ref_fault = self._ref_error
        if ref_fault is None and self._ref is not None and params.reference_timeout_s > 0.0:
            age = now_s - self._ref.received_s
            if age > params.reference_timeout_s:
                ref_fault = ('stale reference: none received for reference_timeout '
                             f'{params.reference_timeout_s} s')
                self._ref, self._ref_error = None, ref_fault
        q = self._q
        v = self._v if state_fault is None else np.zeros(self.n)
        command_delay = self.command_delay_s
        stamp = self._stamp_s
        self.timing.add(now_s - stamp, command_delay)
        delay_warning = self._delay_check(now_s, values)
        if self.predictor is not None and state_fault is None:
            if now_s - stamp > params.max_prediction_s:
                # e.g. this process was stopped: its torques did not act as the history says,
                # so no extrapolation that far; the bridge holds the arm by its command deadline
                return None, [Status(STATUS_NAME, _WARN,
                                     f"joint state {1e3 * (now_s - stamp):.0f} ms old: beyond "
                                     f'max_prediction {1e3 * params.max_prediction_s:.0f} '
                                     'ms, no command until a fresh state',
                                     values=_Values.of(values))]
            # a command delay beyond max_prediction (a bridge that stalled) is predicted only
            # that far: refusing to command would leave no fresh delay to measure
            new_stamp = stamp != self._observed_stamp_s
            self._observed_stamp_s = stamp
            q, v, horizon = self.predictor.update(self._q_list, self._v_list, stamp,
                                                  now_s + command_delay, command_delay,
                                                  new_stamp)
            values['prediction_s'] = (_f4, horizon)
        if delay_warning is not None:
            problems.append(delay_warning)
            level = max(level, _WARN)
        mode = _TRACK
        if state_fault is not None:
            mode = _HOLD
            problems.append(state_fault)
            level = _ERROR
        if ref_fault is not None:
            mode = _HOLD
            problems.append(ref_fault)
            level = _ERROR
        elif self._ref is None:
            mode = _HOLD
            problems.append('no reference: holding position')
        target = None
        if mode is _TRACK:
            try:
                target = self._target(now_s, q)
            except ControllerError as err:
                self._ref, self._ref_error = None, f'reference rejected: {err}'
                mode, level = _HOLD, _ERROR
                problems.append(self._ref_error)
        entering = mode is not self._mode
        if mode is _HOLD and (entering or self._q_hold is None):
            self._q_hold = q.copy()
        if self._position_law:
            cmd, extra_level = self._position_command(now_s, mode, target, entering, problems)
        else:
            cmd, extra_level = self._torque_command(now_s, dt, q, v, mode, target, entering,
                                                    state_fault is not None, problems, values)
        if extra_level > level:
            level = extra_level
        if cmd is not None:
            mode = cmd.mode
        values['mode'] = _MODE_VALUES[mode]
        self._mode = mode
        self._was_state_fault = state_fault is not None
        message = '; '.join(problems) if problems else self._idle_message[mode]
        return cmd, [_status(level, message, _Values.of(values))]

    def _target(self, now_s: float, q: np.ndarray):
        """The law's reference at `now_s`: (q_d, v_d, a_d) or a VSDH target point."""
        ref = self._ref
        if self._vsdh_law:
            if self._plane_pending:
                self.vsdh.set_goal(self.vsdh.x_d, p_start=self.robot.end_point(q),
                                   plane_target=self._plane_target)
                self._plane_pending = False
            if isinstance(ref, TrajectoryInput):
                s = ref.trajectory.sample(now_s - ref.start_s)
                return self.robot.end_point(s.q)
            return None
        if not isinstance(ref, TrajectoryInput):
            raise ControllerInputError(f'law {self.law.value} needs a joint_trajectory')
        s = ref.trajectory.sample(now_s - ref.start_s)
        return s.q, s.v, s.a

    def _position_command(self, now_s, mode, target, entering, problems):
        if entering:
            self.stream.reset()
        if mode is _HOLD:
            q_d, v_d = self._q_hold, np.zeros(self.n)
        else:
            q_d, v_d = target[0], target[1]
        out = self.stream.step(now_s, q_d, v_d)
        if out is None:
            return None, _OK
        lvl = _OK
        if np.any(out.clamped):
            lvl = _WARN
            problems.append('position/velocity clamped to the joint limits on '
                            f'{[self.names[i] for i in np.flatnonzero(out.clamped)]}')
        return JointCommand(self.names, position=out.position, velocity=out.velocity,
                            mode=mode), lvl

    def _torque_command(self, now_s, dt, q, v, mode, target, entering, state_fault, problems,
                        values):
        level = _OK
        if self._last_output is None:
            self.htf.ramp_from(np.zeros(self.n))
        elif entering or (self._was_state_fault and not state_fault):
            self.htf.ramp_from(self._last_output)
        smoothed = False
        if mode is _HOLD:
            tau = self.hold_law.step(now_s, q, v, self._q_hold)
        elif self._vsdh_law:
            # HTF on the torque without the plane term, the constraint force solved after it
            tau = self.vsdh.step(now_s, q, v, target, tau0_filter=self.htf.step)
            smoothed = True
            last = self.vsdh.last
            if last is not None and self.vsdh.plane is not None:
                values['plane_distance_m'] = (_plane_distance, last)
            values['goal_error_m'] = (_goal_error, last)
        else:
            if (entering or self._ref is not self._tracked_ref) and hasattr(self.tracker, 'reset'):
                self.tracker.reset()
            self._tracked_ref = self._ref
            tau = self.tracker.step(now_s, q, v, *target)
        tau_list = tau.tolist()
        if not (math.isfinite(sum(tau_list)) or all(map(math.isfinite, tau_list))):
            problems.append('law produced a non-finite torque: holding')
            self._ref, self._ref_error = None, 'law produced a non-finite torque'
            self._q_hold = q.copy()
            tau = self.hold_law.step(now_s, q, v, self._q_hold)
            mode, level, entering = _HOLD, _ERROR, True
            tau_list = tau.tolist()
        if mode is _TRACK and self._vsd_any:
            if entering:
                self.vsd.reset(q, v, tau if self._last_output is None else self._last_output)
            tau = self.vsd.step(tau, q, v, dt)
            tau_list = tau.tolist()
        clamped_list, key = _clamped(tau_list, self._effort_bounds)
        if key is not None:
            tau = np.array(clamped_list)
            self._clamped = True
            if level < _WARN:
                level = _WARN
            message = self._clamp_message.get(key)
            if message is None:     # one per set of clamped joints (a clamp lasts many cycles)
                message = self._clamp_message[key] = (
                    'effort clamped to the URDF limits on '
                    f'{[name for name, c in zip(self.names, key) if c]}')
            problems.append(message)
        else:
            self._clamped = False
        out = np.array(tau) if smoothed else self.htf.step(tau, clamped_list)
        self._last_output = out
        if self.predictor is not None:
            self.predictor.record(now_s, out)
        values['max_abs_effort_nm'] = (_max_abs, out)
        return JointCommand(self.names, effort=out, mode=mode), level

    def _delay_check(self, now_s: float, values: dict) -> Optional[str]:
        """Loop-delay figures every half second; a warning while the unpredicted part of the
        delay (all of it without compensation) exceeds what the gains are sized for."""
        if now_s - self._timing_s >= 0.5:
            self._timing_s = now_s
            st = self.timing.stats()
            unpredicted = st.unpredicted_s if self.predictor is not None else st.loop_delay_p99_s
            self._timing_values = {
                'state_age_median_ms': f'{1e3 * st.state_age_median_s:.1f}',
                'state_age_p99_ms': f'{1e3 * st.state_age_p99_s:.1f}',
                'command_delay_ms': f'{1e3 * st.command_delay_s:.1f}',
                'loop_delay_median_ms': f'{1e3 * st.loop_delay_median_s:.1f}',
                'loop_delay_p99_ms': f'{1e3 * st.loop_delay_p99_s:.1f}',
                'delay_budget_ms': f'{1e3 * self.params.delay_budget_s:.1f}'}
            budget = max(self.params.delay_budget_s, self.period_s)
            self._delay_warning = None
            if st.samples >= 100 and not self._position_law and unpredicted > budget:
                what = ('unpredicted loop delay (p99 - median)' if self.predictor is not None
                        else 'loop delay p99 (no delay compensation)')
                self._delay_warning = (f'{what} {1e3 * unpredicted:.0f} ms exceeds the delay '
                                       f'budget of the gains, {1e3 * budget:.0f} ms')
        values.update(self._timing_values)
        return self._delay_warning

    def set_command_delay(self, delay_s: float) -> None:
        """The bridge-measured delay from a command's stamp to its application [s]."""
        if math.isfinite(delay_s) and delay_s >= 0.0:
            self._command_delay_s = float(delay_s)

    @property
    def command_delay_s(self) -> float:
        """The command delay the prediction uses: configured, else measured, else one period."""
        if self.params.command_delay_s >= 0.0:
            return self.params.command_delay_s
        return self.period_s if self._command_delay_s is None else self._command_delay_s

    @property
    def last_clamped(self) -> bool:
        """Whether the last torque command was clamped at the effort limits."""
        return self._clamped

    @property
    def measured_q(self) -> Optional[np.ndarray]:
        """The newest valid measured joint position (None before the first)."""
        return self._q

    @property
    def mode(self) -> Optional[Mode]:
        """The mode of the last cycle (None before the first command)."""
        return self._mode

    @property
    def reference_error(self) -> Optional[str]:
        """Why the last reference was rejected (None while a valid one is in force)."""
        return self._ref_error
