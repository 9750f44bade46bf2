"""Validation of joint and cable commands before they reach any backend.

A command arrives as the fields of a sensor_msgs/JointState (names and three value lists, an
empty list meaning "not given") and leaves as an `ActuatorCommand` in the backend's actuator
order, or raises `CommandError` naming the field and the bound it broke. Rejected: empty or
duplicate or unknown or missing names, no field given, wrong lengths, non-finite values,
positions outside [lower, upper], |velocity| above the velocity limit, |effort| above the
effort limit, cable tensions outside [0, tension_max], cable position/velocity fields, and
interfaces the backend does not follow. Names are reordered only when they are a permutation
of the expected set.

Interface rule (docs/contract.md: "the fields that are filled say the interface"): the first
filled field of position, velocity, effort is the command's interface, the servo loop it
selects; the fields after it are feed-forward (a position command may carry velocity and
effort, a velocity command effort). The backend must follow the interface; feed-forward goes
through with the command and the backend uses what it can (CSP: 0x60B1 / 0x60B2 offsets, PPM:
ignored). Every filled field is validated the same way, feed-forward included: a NaN or an
out-of-limit feed-forward rejects the whole command.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from .backend import COMMAND_FIELDS, ActuatorCommand, BridgeState
from .errors import CommandError

__all__ = ['CommandLimits', 'CommandValidator', 'CommandGate', 'joint_limits', 'cable_limits']

_POSITION_TOLERANCE = 1e-9


@dataclass(frozen=True)
class CommandLimits:
    """Bounds per actuator, in the order of `names` (inf where a bound does not apply).

    `kind` is 'joint' (rad, rad/s, N m) or 'cable' (effort = tension [N] only).
    """

    names: tuple
    kind: str
    position_min: np.ndarray
    position_max: np.ndarray
    velocity_max: np.ndarray
    effort_min: np.ndarray
    effort_max: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.names)
        if n == 0:
            raise ValueError('CommandLimits.names is empty')
        if self.kind not in ('joint', 'cable'):
            raise ValueError(f'{self.kind=} but joint or cable is required')
        for f in ('position_min', 'position_max', 'velocity_max', 'effort_min', 'effort_max'):
            arr = np.asarray(getattr(self, f), dtype=float)
            if arr.shape != (n,) or np.any(np.isnan(arr)):
                raise ValueError(f'{f} has shape {arr.shape} (or NaN) but ({n},) is required')
            object.__setattr__(self, f, arr)


def joint_limits(robot) -> CommandLimits:
    """Limits from the URDF: position [lower, upper], |velocity| <= limit, |effort| <= limit.

    A non-positive URDF velocity or effort limit means "not given" and is not enforced.
    """
    vel = np.asarray(robot.velocity_limit, dtype=float)
    eff = np.asarray(robot.effort_limit, dtype=float)
    vel = np.where(vel > 0, vel, np.inf)
    eff = np.where(eff > 0, eff, np.inf)
    return CommandLimits(names=tuple(robot.joint_names), kind='joint',
                         position_min=np.asarray(robot.lower, dtype=float),
                         position_max=np.asarray(robot.upper, dtype=float),
                         velocity_max=vel, effort_min=-eff, effort_max=eff)


def cable_limits(robot) -> CommandLimits:
    """Tension within [0, tension_max] per cable (cables only pull); no position/velocity."""
    m = len(robot.cable_names)
    inf = np.full(m, np.inf)
    return CommandLimits(names=tuple(robot.cable_names), kind='cable', position_min=-inf,
                         position_max=inf, velocity_max=inf, effort_min=np.zeros(m),
                         effort_max=np.asarray(robot.tension_max, dtype=float))


class CommandValidator:
    """Turns raw command fields into an `ActuatorCommand`, or raises `CommandError`.

    `interfaces` are the servo loops the backend follows (see `Backend.interfaces`): a command
    whose interface (first filled field) is among them is accepted with its feed-forward.
    """

    def __init__(self, limits: CommandLimits,
                 interfaces: Sequence[str] = COMMAND_FIELDS) -> None:
        self.limits = limits
        allowed = set(interfaces)
        if limits.kind == 'cable':
            allowed &= {'effort'}
        unknown = allowed - set(COMMAND_FIELDS)
        if unknown or not allowed:
            raise ValueError(f'interfaces {sorted(interfaces)} must be a non-empty subset of '
                             f'{COMMAND_FIELDS}')
        self.interfaces = frozenset(allowed)
        self._index = {n: i for i, n in enumerate(limits.names)}
        self._quantity = ({'position': 'position [rad]', 'velocity': 'velocity [rad/s]',
                           'effort': 'effort [N m]'} if limits.kind == 'joint' else
                          {'position': 'position', 'velocity': 'velocity',
                           'effort': 'tension [N]'})

    @property
    def names(self) -> tuple:
        return self.limits.names

    def _order(self, names: Sequence[str]) -> np.ndarray:
        names = list(names)
        what = 'cable' if self.limits.kind == 'cable' else 'joint'
        if not names:
            raise CommandError('name', f'is empty; {what} names are required',
                               f'{list(self.names)}')
        seen = {}
        for i, n in enumerate(names):
            if not isinstance(n, str):
                raise CommandError(f'name[{i}]', f'{n!r} is not a string')
            if n in seen:
                raise CommandError(f'name[{i}]', f'duplicate {what} name {n!r} '
                                                 f'(first at name[{seen[n]}])')
            seen[n] = i
        unknown = [n for n in names if n not in self._index]
        if unknown:
            raise CommandError('name', f'unknown {what} names {unknown}', f'{list(self.names)}')
        missing = [n for n in self.names if n not in seen]
        if missing:
            raise CommandError('name', f'missing {what} names {missing}; every {what} must be '
                                       'commanded', f'{list(self.names)}')
        return np.array([seen[n] for n in self.names], dtype=int)

    def _vector(self, values, n: int, field: str) -> Optional[np.ndarray]:
        try:
            arr = np.asarray(values, dtype=float)
        except (TypeError, ValueError) as err:
            raise CommandError(field, f'is not numeric ({err})') from err
        if arr.size == 0:
            return None
        if arr.ndim != 1 or arr.shape[0] != n:
            raise CommandError(field, f'has {arr.size} values but one per name is required',
                               f'{n} values')
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise CommandError(f'{field}[{bad[0]}]', f'{arr[bad[0]]} is not finite')
        return arr

    def _check_range(self, arr: np.ndarray, lo: np.ndarray, hi: np.ndarray, field: str,
                     tol: float = 0.0) -> None:
        out = np.flatnonzero((arr < lo - tol) | (arr > hi + tol))
        if out.size:
            i = int(out[0])
            name = self.names[i]
            raise CommandError(f'{field}[{name}]',
                               f'{self._quantity[field]} {arr[i]:.6g} is out of range',
                               f'[{lo[i]:.6g}, {hi[i]:.6g}]')

    def validate(self, names: Sequence[str], position=(), velocity=(), effort=()
                 ) -> ActuatorCommand:
        """Validate the fields of one command; returns it in the limits' actuator order."""
        order = self._order(names)
        n = len(names)
        raw = {'position': position, 'velocity': velocity, 'effort': effort}
        given = {}
        for f in COMMAND_FIELDS:
            arr = self._vector(raw[f], n, f)
            if arr is not None:
                given[f] = arr[order]
        if not given:
            raise CommandError('position/velocity/effort', 'no field is given; fill the ones '
                               'that say the interface', f'one of {sorted(self.interfaces)}')
        interface = next(f for f in COMMAND_FIELDS if f in given)
        if interface not in self.interfaces:
            extra = [f for f in given if f != interface]
            also = f' (with {"/".join(extra)} as feed-forward)' if extra else ''
            raise CommandError(interface, f'this {self.limits.kind} backend does not follow '
                                          f'{interface} commands{also}',
                               f'interfaces {sorted(self.interfaces)}')
        lim = self.limits
        if 'position' in given:
            self._check_range(given['position'], lim.position_min, lim.position_max, 'position',
                              _POSITION_TOLERANCE)
            given['position'] = np.clip(given['position'], lim.position_min, lim.position_max)
        if 'velocity' in given:
            self._check_range(given['velocity'], -lim.velocity_max, lim.velocity_max, 'velocity')
        if 'effort' in given:
            self._check_range(given['effort'], lim.effort_min, lim.effort_max, 'effort')
        return ActuatorCommand(names=lim.names, **{f: given.get(f) for f in COMMAND_FIELDS})


class CommandGate:
    """The only way commands reach a backend: validated first, written only when ENABLED.

    `submit` raises CommandError (the backend is not touched) or returns the command written,
    or None when the backend is not ENABLED (the command is counted as ignored and kept as
    `last_ignored`, so the caller may apply a still-fresh one right after enable). The bridge
    uses the two halves apart: `check` at arrival, `apply` in the cycle that applies it.
    """

    def __init__(self, validator: CommandValidator, backend) -> None:
        if tuple(validator.names) != tuple(backend.names):
            raise ValueError(f'validator names {validator.names} differ from backend names '
                             f'{backend.names}')
        self.validator = validator
        self.backend = backend
        self.accepted = 0
        self.rejected = 0
        self.ignored = 0
        self.last_ignored: Optional[ActuatorCommand] = None

    def submit(self, names: Sequence[str], position=(), velocity=(), effort=()
               ) -> Optional[ActuatorCommand]:
        """Validate and apply at once (`check` then `apply`)."""
        return self.apply(self.check(names, position, velocity, effort))

    def check(self, names: Sequence[str], position=(), velocity=(), effort=()
              ) -> ActuatorCommand:
        """Validate only (counted as rejected when it raises); the bridge applies it later."""
        try:
            return self.validator.validate(names, position, velocity, effort)
        except CommandError:
            self.rejected += 1
            raise

    def apply(self, cmd: ActuatorCommand, count: bool = True) -> Optional[ActuatorCommand]:
        """Write a validated command if the backend is ENABLED; else keep it as last_ignored.

        `count=False` re-applies a command already counted (the bridge's position lead)."""
        if self.backend.state is not BridgeState.ENABLED:
            if count:
                self.ignored += 1
                self.last_ignored = cmd
            return None
        self.backend.write(cmd)
        if count:
            self.accepted += 1
        return cmd
