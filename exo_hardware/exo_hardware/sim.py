"""Sim loopback: the arm's rigid-body dynamics stand in for drives and motors.

Integrates ``M(q) qdd + C(q, qd) qd + g(q) = tau_act + tau_fric`` (pinocchio ABA, the same
model as `robot.forward_dynamics`) with semi-implicit Euler at `physics_hz` (>= 1 kHz, several
substeps per bridge cycle). Friction per joint: viscous ``-b qd`` (implicit) and Coulomb
``-c sign(qd)`` applied as a velocity-limited impulse, so a joint sticks instead of chattering.
Joint limits are inelastic hard stops: q is clamped and the velocity into the stop is zeroed.

Actuation follows what a drive offers, per command (see `ActuatorCommand`):
- effort: the torque itself (cyclic synchronous torque);
- position: a stiff PID servo ``tau = M(q) (Kp e + Kd de + Ki int e) + tau_ff`` with a triple
  pole at ``-w`` (``w = 2 pi servo_hz``: Kp = 3 w^2, Kd = 3 w, Ki = w^3), saturated at the
  effort limit with conditional integration (anti wind-up); the reference moves to the target
  at most at the URDF velocity limit (a drive's profile velocity), so a far target is reached
  along a ramp instead of saturating every joint;
- velocity: the same PID on a reference that integrates the commanded velocity;
- cable robots (`cable4`): tension per cable, clamped to [0, tension_max] (cables only pull),
  joint torque ``tau = cable_jacobian(q) @ T`` (paper 002).

States: DISABLED and FAULT hold the arm still (brakes on: zero velocity, no torque), so nothing
moves until `enable()`. ENABLED without a command yet holds the position at enable (position
servo; for cables the winches hold their lengths). QUICK_STOP decelerates at
profile_acceleration to standstill and holds there (cable robots: held like the brakes).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable, Optional, Sequence

import numpy as np
import pinocchio as pin
from exo_msgs_py.conversions import Level, Status

from .backend import ActuatorCommand, ActuatorSample, Backend, BridgeState
from .errors import BridgeStateError, CommandError, ConfigError

__all__ = ['SimConfig', 'SimBackend', 'emulator_dynamics']


@dataclass(frozen=True)
class SimConfig:
    """Physics of the loopback. damping [N m s/rad] and coulomb [N m] are per joint or scalar.

    servo_hz: bandwidth of the drive-like loops; profile_acceleration [rad/s^2]: how fast the
    servo reference may accelerate (the drive's profile acceleration, also the quick-stop
    deceleration); max_step_s: longest interval one poll integrates (the rest is dropped and
    reported as lost time).
    """

    physics_hz: float = 2000.0
    damping: object = 0.5
    coulomb: object = 0.1
    servo_hz: float = 20.0
    profile_acceleration: float = 10.0
    max_step_s: float = 0.2

    def __post_init__(self) -> None:
        if not (math.isfinite(self.physics_hz) and self.physics_hz >= 1000.0):
            raise ConfigError(f'sim.physics_hz={self.physics_hz} must be >= 1000')
        if not (math.isfinite(self.servo_hz) and 0.0 < self.servo_hz <= self.physics_hz / 20):
            raise ConfigError(f'sim.servo_hz={self.servo_hz} must be in (0, physics_hz/20]')
        if not (math.isfinite(self.profile_acceleration) and self.profile_acceleration > 0):
            raise ConfigError(f'sim.profile_acceleration={self.profile_acceleration} must be > 0')
        if not (math.isfinite(self.max_step_s) and self.max_step_s > 0):
            raise ConfigError(f'sim.max_step_s={self.max_step_s} must be > 0')


def _clip(x, lo, hi) -> np.ndarray:
    """np.clip's values (minimum of maximum) without its dispatch overhead (2.5 us vs 1 us)."""
    return np.minimum(np.maximum(x, lo), hi)


def _per_joint(value, n: int, field: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 \
        else np.asarray(value, dtype=float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ConfigError(f'sim.{field}={value!r} must be finite, >= 0, scalar or {n} values')
    return arr


class SimBackend(Backend):
    """Physics stand-in for the drives of `robot` (an exo_description Robot).

    Actuators are the joints, or the cables when `robot.is_cable_driven` (`actuation` 'joint'
    forces joint torques on a cable robot). `clock` gives the monotonic time stamped on samples
    before the first `poll`. `cycle_s` is the bridge's cycle period: a command written in a
    cycle acts over that cycle's last period, and a longer gap (a stalled bridge) runs on the
    command in force before it, as drives keep their last set-point while their master stalls.
    """

    def __init__(self, robot, config: SimConfig = SimConfig(),
                 initial_positions: Optional[Sequence[float]] = None,
                 clock: Callable[[], float] = time.monotonic,
                 actuation: Optional[str] = None, cycle_s: Optional[float] = None) -> None:
        if cycle_s is not None and not (math.isfinite(cycle_s) and cycle_s > 0):
            raise ConfigError(f'{cycle_s=} must be > 0 (the bridge cycle period [s])')
        self._cycle_s = cycle_s
        self.robot = robot
        self.config = config
        cables = bool(getattr(robot, 'is_cable_driven', False))
        actuation = actuation or ('cable' if cables else 'joint')
        if actuation not in ('joint', 'cable') or (actuation == 'cable' and not cables):
            raise ConfigError(f'{actuation=} must be joint, or cable for a cable-driven robot')
        self.cable_driven = actuation == 'cable'
        n = robot.nq
        self._n = n
        self._joint_names = tuple(robot.joint_names)
        self.names = tuple(robot.cable_names) if self.cable_driven else self._joint_names
        self.interfaces = frozenset({'effort'}) if self.cable_driven else \
            frozenset({'position', 'velocity', 'effort'})
        self._lower = np.asarray(robot.lower, dtype=float)
        self._upper = np.asarray(robot.upper, dtype=float)
        self._lower_list, self._upper_list = self._lower.tolist(), self._upper.tolist()
        eff = np.asarray(robot.effort_limit, dtype=float)
        self._effort_max = np.where(eff > 0, eff, np.inf)
        vel = np.asarray(robot.velocity_limit, dtype=float)
        self._slew = np.where(vel > 0, vel, 1.0)
        self._a_max = float(config.profile_acceleration)
        if self.cable_driven:
            self._tension_max = np.asarray(robot.tension_max, dtype=float)
        self._damping = _per_joint(config.damping, n, 'damping')
        self._coulomb = _per_joint(config.coulomb, n, 'coulomb')
        w = 2.0 * math.pi * config.servo_hz
        self._kp, self._kd, self._ki = 3 * w * w, 3 * w, w ** 3
        self._w_ref = w / 3.0
        self._model = robot.model
        self._data = robot.model.createData()
        if initial_positions is None or len(initial_positions) == 0:
            q0 = np.clip(np.zeros(n), self._lower, self._upper)
        else:
            q0 = robot.check_q(initial_positions, field='initial_positions')
            out = np.flatnonzero((q0 < self._lower) | (q0 > self._upper))
            if out.size:
                i = int(out[0])
                raise ConfigError(f'initial_positions[{i}]={q0[i]} is outside '
                                  f'[{self._lower[i]}, {self._upper[i]}] ({self._joint_names[i]})')
        self._q = q0.astype(float)
        self._v = np.zeros(n)
        self._tau = np.zeros(n)
        self._tension = np.zeros(len(self.names)) if self.cable_driven else None
        self._cable_cache: Optional[tuple] = None
        self._clock = clock
        self._t: Optional[float] = None
        self._state = BridgeState.DISABLED
        self._opened = False
        self._closed = False
        self._fault_reason = ''
        self._cmd: Optional[ActuatorCommand] = None
        self._cmd_in_force: Optional[ActuatorCommand] = None   # the one of the last poll
        self._q_hold = self._q.copy()
        self._q_ref = self._q.copy()
        self._v_ref = np.zeros(n)
        self._integral = np.zeros(n)
        self._substeps_total = 0
        self._lost_s = 0.0
        self._at_stop = np.zeros(n, dtype=bool)
        self._tril = np.tril_indices(n, -1)

    # -- Backend -----------------------------------------------------------------------------
    def open(self) -> None:
        if self._closed:
            raise BridgeStateError('sim backend is closed; build a new one', 'sim')
        self._opened = True
        self._state = BridgeState.DISABLED

    def enable(self) -> None:
        if self._state is BridgeState.FAULT:
            raise BridgeStateError(f'in FAULT ({self._fault_reason}); call reset_fault first',
                                   'sim')
        if self._closed:
            raise BridgeStateError('sim backend is closed', 'sim')
        if self._state is not BridgeState.ENABLED:
            self._cmd = self._cmd_in_force = None
            self._q_hold = self._q.copy()
            self._restart_reference()
            self._state = BridgeState.ENABLED

    def disable(self) -> None:
        if self._state is not BridgeState.FAULT:
            self._state = BridgeState.DISABLED
        self._cmd = self._cmd_in_force = None
        self._v[:] = 0.0

    def quick_stop(self) -> None:
        if self._state is BridgeState.ENABLED:
            self._state = BridgeState.QUICK_STOP
            if self._cmd is not None and self._cmd.interface == 'effort':
                self._restart_reference()
            self._cmd = self._cmd_in_force = None

    def reset_fault(self) -> None:
        if self._state is BridgeState.FAULT:
            self._state = BridgeState.DISABLED
            self._fault_reason = ''

    def write(self, cmd: ActuatorCommand) -> None:
        if self._state is not BridgeState.ENABLED:
            return
        if cmd.names != self.names:
            raise CommandError('names', f'{cmd.names} differ from the actuators {self.names}')
        prev = self._cmd.interface if self._cmd is not None else 'position'
        if prev == 'effort' and cmd.interface != 'effort':
            self._restart_reference()
        self._cmd = cmd

    def read(self) -> ActuatorSample:
        if not self.cable_driven:
            return self.read_joints()
        J, lengths = self._cable_terms()
        return ActuatorSample(names=self.names, position=lengths.copy(),
                              velocity=-(J.T @ self._v), effort=self._tension.copy(),
                              stamp_s=self._stamp())

    def _cable_terms(self) -> tuple:
        """cable_jacobian(q) and cable_lengths(q) at the current q, computed once per posture."""
        key = self._q.tobytes()
        if self._cable_cache is None or self._cable_cache[0] != key:
            lengths, J = self.robot.cable_lengths_and_jacobian(self._q)
            self._cable_cache = (key, J, lengths)
        return self._cable_cache[1], self._cable_cache[2]

    @property
    def joint_names(self) -> tuple:
        return self._joint_names

    def read_joints(self) -> ActuatorSample:
        return ActuatorSample(names=self._joint_names, position=self._q.copy(),
                              velocity=self._v.copy(), effort=self._tau.copy(),
                              stamp_s=self._stamp())

    def poll(self, now_s: float) -> list:
        if self._t is None:
            self._t = now_s
            dt = 0.0
        else:
            dt = now_s - self._t
        if dt > self.config.max_step_s:
            self._lost_s += dt - self.config.max_step_s
            dt = self.config.max_step_s
        substeps = 0
        new = self._cmd
        if (self._cycle_s is not None and dt > 1.5 * self._cycle_s
                and new is not self._cmd_in_force):
            old = self._cmd = self._cmd_in_force
            substeps += self.step(dt - self._cycle_s)
            self._cmd, dt = new, self._cycle_s
            if old is not None and old.interface == 'effort' and \
                    new is not None and new.interface != 'effort':
                self._restart_reference()       # the servo takes over where the gap left it
        if dt > 0:
            substeps += self.step(dt)
        self._cmd_in_force = self._cmd
        self._t = now_s
        values = {'state': self._state.name, 'substeps': str(substeps),
                  'physics_hz': f'{self.config.physics_hz:g}',
                  'lost_time_s': f'{self._lost_s:.3f}'}
        stops = ([self._joint_names[i] for i in np.flatnonzero(self._at_stop)]
                 if self._at_stop.any() else [])
        if stops:
            values['at_hard_stop'] = ','.join(stops)
        if self._state is BridgeState.FAULT:
            return [Status('sim', Level.ERROR, f'fault: {self._fault_reason}', 'sim', values)]
        if stops:
            return [Status('sim', Level.WARN, f'at hard stop: {", ".join(stops)}', 'sim', values)]
        return [Status('sim', Level.OK, self._state.name.lower(), 'sim', values)]

    @property
    def state(self) -> BridgeState:
        return self._state

    def close(self) -> None:
        if self._closed:
            return
        if self._state is not BridgeState.FAULT:
            self._state = BridgeState.DISABLED
        self._cmd = self._cmd_in_force = None
        self._v[:] = 0.0
        self._closed = True

    # -- sim specifics -------------------------------------------------------------------------
    @property
    def q(self) -> np.ndarray:
        """Joint positions [rad] (copy)."""
        return self._q.copy()

    @property
    def v(self) -> np.ndarray:
        """Joint velocities [rad/s] (copy)."""
        return self._v.copy()

    def inject_fault(self, reason: str) -> None:
        """Latch FAULT (tests, demos): the arm is held until reset_fault + enable."""
        self._state = BridgeState.FAULT
        self._fault_reason = reason
        self._cmd = self._cmd_in_force = None

    def step(self, dt_s: float) -> int:
        """Advance the physics by `dt_s` [s] in ceil(dt_s * physics_hz) equal substeps."""
        if not (dt_s >= 0 and math.isfinite(dt_s)):
            raise ValueError(f'{dt_s=} must be finite and >= 0')
        n_sub = max(1, int(math.ceil(dt_s * self.config.physics_hz - 1e-9)))
        h = dt_s / n_sub
        self._substeps_total += n_sub
        moving = self._state in (BridgeState.ENABLED, BridgeState.QUICK_STOP)
        if self.cable_driven:
            free = self._state is BridgeState.ENABLED and self._cmd is not None
        else:
            free = moving
        if not free or h == 0.0:
            self._v[:] = 0.0
            self._tau[:] = 0.0
            if self.cable_driven:
                self._tension[:] = 0.0
            self._at_stop[:] = False
            return n_sub
        model, data = self._model, self._data
        if self.cable_driven:
            M = None                         # only the servo needs M itself
        else:
            M = np.array(pin.crba(model, data, self._q))    # upper triangle filled
            M[self._tril] = M.T[self._tril]
        # diagonal of M^-1 (effective inertia per joint) without inverting M: pinocchio's
        # O(n) Minverse algorithm fills the upper triangle of data.Minv
        m_eff = 1.0 / pin.computeMinverse(model, data, self._q).diagonal()
        if self.cable_driven:
            J = self._cable_terms()[0]
            self._tension = _clip(self._cmd.effort, 0.0, self._tension_max)
            tau_cables = J @ self._tension
        q, v = self._q, self._v
        visc = (1.0 / (1.0 + h * self._damping / m_eff)).tolist()
        dv_coulomb = (h * self._coulomb / m_eff).tolist()
        lower, upper = self._lower_list, self._upper_list
        q_f, v_f = q.tolist(), v.tolist()
        at_stop = [False] * self._n
        # per joint in plain floats: the same IEEE operations as numpy's elementwise ones (so the
        # same bits), without numpy's per-call overhead on 4-7 element vectors (7 vs 18 us for
        # two substeps of cable4)
        for _ in range(n_sub):
            tau = tau_cables if self.cable_driven else self._servo(q, v, M, h)
            a = pin.aba(model, data, q, v, tau).tolist()
            for i in range(self._n):
                v_i = (v_f[i] + h * a[i]) * visc[i]
                v_i = 0.0 if abs(v_i) <= dv_coulomb[i] else v_i - math.copysign(dv_coulomb[i], v_i)
                q_i = q_f[i] + h * v_i
                if q_i < lower[i]:
                    q_i, v_i, at_stop[i] = lower[i], max(v_i, 0.0), True
                elif q_i > upper[i]:
                    q_i, v_i, at_stop[i] = upper[i], min(v_i, 0.0), True
                q_f[i], v_f[i] = q_i, v_i
            q, v = np.array(q_f), np.array(v_f)
        self._q, self._v, self._tau = q, v, tau
        self._at_stop = np.array(at_stop)
        return n_sub

    def _servo(self, q: np.ndarray, v: np.ndarray, M: np.ndarray, h: float) -> np.ndarray:
        """Actuator torque [N m] of the drive's loop for the current command, saturated.

        The reference (q_ref, v_ref, a_ref) moves toward the target within the velocity limit
        and `profile_acceleration`; position targets are approached along
        ``v = v_d + sign(e) min(sqrt(2 a |e|), w_r |e|)``, velocity targets directly; the PID
        then tracks the reference with the acceleration as feed-forward.
        """
        cmd = self._cmd
        feed_forward = 0.0
        if self._state is BridgeState.QUICK_STOP:
            mode, v_d = 'velocity', 0.0
        elif cmd is None:
            mode, q_d, v_d = 'position', self._q_hold, 0.0
        else:
            mode = cmd.interface
            q_d = cmd.position
            v_d = cmd.velocity if cmd.velocity is not None else 0.0
            feed_forward = cmd.effort if cmd.effort is not None else 0.0
        if mode == 'effort':
            return _clip(feed_forward, -self._effort_max, self._effort_max)
        a_max = self._a_max
        if mode == 'position':
            e = q_d - self._q_ref
            shaped = np.sign(e) * np.minimum(np.sqrt(2.0 * a_max * np.abs(e)),
                                             self._w_ref * np.abs(e))
            v_goal = _clip(v_d + shaped, -self._slew, self._slew)
        else:
            v_goal = _clip(v_d, -self._slew, self._slew)
        a_ref = _clip((v_goal - self._v_ref) / h, -a_max, a_max)
        self._v_ref = self._v_ref + a_ref * h
        q_ref = self._q_ref + self._v_ref * h
        clipped = (q_ref < self._lower) | (q_ref > self._upper)
        if clipped.any():
            q_ref = _clip(q_ref, self._lower, self._upper)
            self._v_ref = np.where(clipped, 0.0, self._v_ref)
            a_ref = np.where(clipped, 0.0, a_ref)
        self._q_ref = q_ref
        err = q_ref - q
        acc = a_ref + self._kp * err + self._kd * (self._v_ref - v) + self._ki * self._integral
        tau = M @ acc + feed_forward
        unsaturated = np.abs(tau) < self._effort_max
        self._integral = self._integral + np.where(unsaturated, err * h, 0.0)
        return _clip(tau, -self._effort_max, self._effort_max)

    def _restart_reference(self) -> None:
        """Servo reference at the measured state, integral preset to carry gravity (bumpless).

        Steady state of the PID is ``tau = M Ki I = g(q)``, so ``I = M^-1 g(q) / Ki``.
        """
        self._q_ref = self._q.copy()
        self._v_ref = self._v.copy()
        if self.cable_driven:
            self._integral = np.zeros(self._n)
            return
        g = pin.computeGeneralizedGravity(self._model, self._data, self._q)
        M = pin.crba(self._model, self._data, self._q)
        M = np.triu(M) + np.triu(M, 1).T
        self._integral = np.linalg.solve(M, g) / self._ki

    def _stamp(self) -> float:
        return self._t if self._t is not None else self._clock()


def emulator_dynamics(robot, config: SimConfig = SimConfig(),
                      initial_positions: Optional[Sequence[float]] = None,
                      powered: Optional[Callable[[], bool]] = None,
                      measured: Optional[Callable[[], Optional[np.ndarray]]] = None):
    """A `dynamics(dt_s, effort) -> (position, velocity)` callback for `emulator.EmulatedBus`.

    Couples emulated CST drives to this sim's arm, so a torque (or cable tension) command moves
    the emulated arm as the sim loopback would. Arrays are in actuator order (joints, or cables
    for a cable robot: length [m], rate [m/s]). `powered()` says whether every drive's power
    stage is on; while it is not, the arm is held (brakes) at its posture, which the emulated
    drives adopt (so `initial_positions` is where they start). For joint robots `measured()`
    may return the drives' own positions (or None) to re-seat the sim after the drives moved by
    themselves (quick stop, fault reaction), so no jump follows.
    """
    sim = SimBackend(robot, config, initial_positions=initial_positions)
    sim.open()
    sim.enable()

    def dynamics(dt_s: float, effort) -> tuple:
        on = powered() if powered is not None else True
        if not on:
            if measured is not None and not sim.cable_driven:
                q = measured()
                if q is not None and np.all(np.isfinite(q)):
                    sim._q = np.clip(np.asarray(q, dtype=float), sim._lower, sim._upper)
            sim._v[:] = 0.0
            sim._cmd = None
        else:
            sim.write(ActuatorCommand(sim.names, effort=np.asarray(effort, dtype=float)))
            if dt_s > 0:
                sim.step(float(dt_s))
        s = sim.read()
        return s.position, s.velocity

    dynamics.sim = sim
    return dynamics
