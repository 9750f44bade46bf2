"""Safety supervisor of the hardware_bridge: limits checked on the measured state every cycle.

Independent of the controller: it sees only what the backend measured (joints; for a cable
robot also the tensions) and the command about to be applied. Checks, per joint:

- position: inside the URDF limits minus `position_margin_rad`, tripping only on motion *into*
  the margin band (a joint resting in the band, or leaving it, is fine: the bound a joint is
  held to is where it was when supervision started, ratcheted outward as it leaves the band);
- velocity: |v| <= URDF velocity limit * `velocity_factor` (`confirm_cycles` consecutive
  samples, so one sample of differentiation jitter on a CAN feedback does not trip);
- velocity forecast: an effort (or tension) command is applied only if the velocity it would
  reach after `forecast_s` (rigid-body model, measured q and v; the bridge uses two cycles)
  stays within `forecast_factor` (1.0) times the limit, with the joint friction the
  bridge knows (the sim's own; none for real drives); at the torques a drive can make, an arm passes its velocity limit
  within one bridge cycle, so a check on the measured velocity alone comes too late, while a
  horizon of a cycle or two is what a command acts before the next check (a longer one trips
  on the brief torque transients of light joints in normal tracking);
- effort / tension within the URDF effort limits / [0, tension_max];
- end-point speed |J(q) v| <= `end_point_speed_max_m_s` (0 = off; `reduced_speed` caps it at
  0.25 m/s, the reduced speed of ISO 10218-1);
- runaway: |effort| >= `saturation_fraction` of the limit for `runaway_cycles` consecutive
  cycles while |v| grows.

A breach is returned as a `Breach` naming the limit, the joint, the measured value and the bound
(e.g. ``velocity limit: joint_5 at 3.12 rad/s > 2.50 rad/s``). `StopCategory1` sequences the
reaction (quick stop, then disable once at rest or after `stop_timeout_s`); the bridge latches
FAULT until reset_fault.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .backend import ActuatorSample
from .errors import ConfigError

__all__ = ['REDUCED_SPEED_M_S', 'SupervisorConfig', 'SupervisorLimits', 'Breach', 'Supervisor',
           'StopCategory1', 'supervisor_limits', 'cable_hold_tensions', 'cable_tensions',
           'joint_hold_torque']

#: ISO 10218-1 reduced speed (T1) of the tool centre point [m/s].
REDUCED_SPEED_M_S = 0.25
_EFFORT_TOLERANCE = 0.01        # measured torque/tension quantisation above the limit
_VELOCITY_GROWTH_RAD_S = 1e-3


@dataclass(frozen=True)
class SupervisorConfig:
    """Tuning of the supervisor; every value is checked, a bad one raises ConfigError."""

    position_margin_rad: float = 0.02
    position_tolerance_rad: float = 0.005
    velocity_factor: float = 1.0
    end_point_speed_max_m_s: float = 0.0
    reduced_speed: bool = False
    saturation_fraction: float = 0.95
    runaway_cycles: int = 5
    confirm_cycles: int = 2
    forecast_s: float = 0.01
    forecast_factor: float = 1.0
    stop_timeout_s: float = 1.0
    rest_velocity_rad_s: float = 0.02

    def __post_init__(self) -> None:
        def bad(name: str, bound: str) -> ConfigError:
            return ConfigError(f'supervisor.{name}={getattr(self, name)!r} must be {bound}')
        for name in ('position_margin_rad', 'position_tolerance_rad', 'end_point_speed_max_m_s',
                     'forecast_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise bad(name, 'finite and >= 0')
        for name in ('velocity_factor', 'stop_timeout_s', 'rest_velocity_rad_s'):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise bad(name, 'finite and > 0')
        if not (isinstance(self.forecast_factor, (int, float)) and
                1.0 <= self.forecast_factor <= 3.0):
            raise bad('forecast_factor', 'in [1, 3] (a multiple of the velocity limit)')
        if self.velocity_factor > 2.0:
            raise bad('velocity_factor', '<= 2.0 (a multiple of the URDF velocity limit)')
        if not 0.5 <= self.saturation_fraction <= 1.0:
            raise bad('saturation_fraction', 'in [0.5, 1.0]')
        for name in ('runaway_cycles', 'confirm_cycles'):
            v = getattr(self, name)
            if not (isinstance(v, int) and 1 <= v <= 1000):
                raise bad(name, 'an integer in [1, 1000]')

    @property
    def end_point_speed_cap_m_s(self) -> float:
        """The end-point speed cap in force [m/s]; 0 = off."""
        caps = [c for c in (self.end_point_speed_max_m_s,
                            REDUCED_SPEED_M_S if self.reduced_speed else 0.0) if c > 0]
        return min(caps) if caps else 0.0


@dataclass(frozen=True)
class SupervisorLimits:
    """Limits in URDF order (joints) and cable order; inf where a limit is not given."""

    joint_names: tuple
    position_min: np.ndarray
    position_max: np.ndarray
    velocity_max: np.ndarray
    effort_max: np.ndarray
    cable_names: tuple = ()
    tension_max: np.ndarray = field(default_factory=lambda: np.zeros(0))


def supervisor_limits(robot, config: SupervisorConfig) -> SupervisorLimits:
    """Limits from the robot's URDF (and cable geometry), velocity scaled by the config."""
    vel = np.asarray(robot.velocity_limit, dtype=float)
    eff = np.asarray(robot.effort_limit, dtype=float)
    cables = bool(getattr(robot, 'is_cable_driven', False))
    return SupervisorLimits(
        joint_names=tuple(robot.joint_names),
        position_min=np.asarray(robot.lower, dtype=float),
        position_max=np.asarray(robot.upper, dtype=float),
        velocity_max=np.where(vel > 0, vel, np.inf) * config.velocity_factor,
        effort_max=np.where(eff > 0, eff, np.inf),
        cable_names=tuple(robot.cable_names) if cables else (),
        tension_max=np.asarray(robot.tension_max, dtype=float) if cables else np.zeros(0))


@dataclass(frozen=True)
class Breach:
    """One broken limit: which, where, the measured value and the bound, with their unit."""

    limit: str
    joint: str
    value: float
    bound: float
    unit: str
    relation: str = '>'

    @property
    def message(self) -> str:
        return (f'{self.limit}: {self.joint} at {self.value:.2f} {self.unit} {self.relation} '
                f'{self.bound:.2f} {self.unit}')

    def __str__(self) -> str:
        return self.message


class Supervisor:
    """Checks one measured sample per cycle against `limits`; keeps the little state it needs.

    `robot` (an exo_description Robot) is needed for the end-point speed cap and the velocity
    forecast; without it those checks are off. Call `rearm` whenever supervision (re)starts
    (enable): it re-seats the position bounds at the measured posture and clears counters.
    """

    def __init__(self, limits: SupervisorLimits, config: SupervisorConfig = SupervisorConfig(),
                 robot=None, friction_viscous=0.0, friction_coulomb=0.0) -> None:
        self.limits = limits
        self.config = config
        self.robot = robot
        # the arm's known joint friction (sim: its own) for the forecast; 0 = none known
        self._viscous = np.asarray(friction_viscous, dtype=float)
        self._coulomb = np.asarray(friction_coulomb, dtype=float)
        n = len(limits.joint_names)
        self._band_lo = limits.position_min + config.position_margin_rad
        self._band_hi = limits.position_max - config.position_margin_rad
        self._allowed_lo = self._band_lo.copy()
        self._allowed_hi = self._band_hi.copy()
        self._over = np.zeros(n, dtype=int)
        self._end_over = 0
        self._sat = np.zeros(n, dtype=int)
        self._sat_v0 = np.zeros(n)
        self._cable_sat = 0
        self._cable_sat_v0 = 0.0
        self.checks = 0

    def rearm(self, joints: Optional[ActuatorSample]) -> None:
        """Start supervising from the measured posture (a joint already in the band may stay)."""
        if joints is not None and np.all(np.isfinite(joints.position)):
            q = np.asarray(joints.position, dtype=float)
            self._allowed_lo = np.minimum(self._band_lo, q)
            self._allowed_hi = np.maximum(self._band_hi, q)
        else:
            self._allowed_lo = self._band_lo.copy()
            self._allowed_hi = self._band_hi.copy()
        self._over[:] = 0
        self._end_over = 0
        self._sat[:] = 0
        self._cable_sat = 0

    def check(self, joints: Optional[ActuatorSample],
              cables: Optional[ActuatorSample] = None) -> Optional[Breach]:
        """The first limit the measured state breaks, or None."""
        self.checks += 1
        lim = self.limits
        if joints is not None:
            q = np.asarray(joints.position, dtype=float)
            v = np.asarray(joints.velocity, dtype=float)
            tau = np.asarray(joints.effort, dtype=float)
            for name, arr in (('position', q), ('velocity', v), ('effort', tau)):
                bad = np.flatnonzero(~np.isfinite(arr))
                if bad.size:
                    return Breach(f'measured {name}', lim.joint_names[bad[0]], float('nan'),
                                  0.0, '', 'is not finite, bound')
            breach = (self._check_position(q) or self._check_velocity(v)
                      or self._check_effort(tau) or self._check_runaway(tau, v)
                      or self._check_end_point(q, v))
            if breach is not None:
                return breach
        if cables is not None and lim.cable_names:
            return self._check_cables(np.asarray(cables.effort, dtype=float), joints)
        return None

    def _check_position(self, q: np.ndarray) -> Optional[Breach]:
        tol = self.config.position_tolerance_rad
        self._allowed_lo = np.maximum(self._allowed_lo, np.minimum(q, self._band_lo))
        self._allowed_hi = np.minimum(self._allowed_hi, np.maximum(q, self._band_hi))
        low = np.flatnonzero(q < self._allowed_lo - tol)
        if low.size:
            i = int(low[0])
            return Breach('position limit', self.limits.joint_names[i], float(q[i]),
                          float(self._band_lo[i]), 'rad', '<')
        high = np.flatnonzero(q > self._allowed_hi + tol)
        if high.size:
            i = int(high[0])
            return Breach('position limit', self.limits.joint_names[i], float(q[i]),
                          float(self._band_hi[i]), 'rad', '>')
        return None

    def _check_velocity(self, v: np.ndarray) -> Optional[Breach]:
        over = np.abs(v) > self.limits.velocity_max
        self._over = np.where(over, self._over + 1, 0)
        hit = np.flatnonzero(self._over >= self.config.confirm_cycles)
        if hit.size:
            i = int(hit[0])
            return Breach('velocity limit', self.limits.joint_names[i], float(abs(v[i])),
                          float(self.limits.velocity_max[i]), 'rad/s')
        return None

    def _check_effort(self, tau: np.ndarray) -> Optional[Breach]:
        bound = self.limits.effort_max * (1.0 + _EFFORT_TOLERANCE)
        hit = np.flatnonzero(np.abs(tau) > bound)
        if hit.size:
            i = int(hit[0])
            return Breach('effort limit', self.limits.joint_names[i], float(abs(tau[i])),
                          float(self.limits.effort_max[i]), 'N m')
        return None

    def _check_runaway(self, tau: np.ndarray, v: np.ndarray) -> Optional[Breach]:
        cfg = self.config
        saturated = np.abs(tau) >= cfg.saturation_fraction * self.limits.effort_max
        starting = saturated & (self._sat == 0)
        self._sat_v0 = np.where(starting, np.abs(v), self._sat_v0)
        self._sat = np.where(saturated, self._sat + 1, 0)
        hit = np.flatnonzero((self._sat >= cfg.runaway_cycles)
                             & (np.abs(v) > self._sat_v0 + _VELOCITY_GROWTH_RAD_S))
        if hit.size:
            i = int(hit[0])
            return Breach(f'runaway ({cfg.runaway_cycles} cycles at >= '
                          f'{cfg.saturation_fraction:.0%} effort, |velocity| growing to '
                          f'{abs(v[i]):.2f} rad/s)', self.limits.joint_names[i],
                          float(abs(tau[i])), float(cfg.saturation_fraction
                                                    * self.limits.effort_max[i]), 'N m', '>=')
        return None

    def _check_end_point(self, q: np.ndarray, v: np.ndarray) -> Optional[Breach]:
        cap = self.config.end_point_speed_cap_m_s
        if cap <= 0 or self.robot is None:
            return None
        speed = float(np.linalg.norm(self.robot.end_point_jacobian(q) @ v))
        self._end_over = self._end_over + 1 if speed > cap else 0
        if self._end_over >= self.config.confirm_cycles:
            return Breach('end-point speed limit', 'end point', speed, cap, 'm/s')
        return None

    def _check_cables(self, tension: np.ndarray,
                      joints: Optional[ActuatorSample]) -> Optional[Breach]:
        lim = self.limits
        tol = _EFFORT_TOLERANCE * lim.tension_max
        bad = np.flatnonzero(~np.isfinite(tension))
        if bad.size:
            return Breach('measured tension', lim.cable_names[bad[0]], float('nan'), 0.0, '',
                          'is not finite, bound')
        high = np.flatnonzero(tension > lim.tension_max + tol)
        if high.size:
            i = int(high[0])
            return Breach('tension limit', lim.cable_names[i], float(tension[i]),
                          float(lim.tension_max[i]), 'N')
        low = np.flatnonzero(tension < -tol)
        if low.size:
            i = int(low[0])
            return Breach('tension limit', lim.cable_names[i], float(tension[i]), 0.0, 'N', '<')
        cfg = self.config
        saturated = tension >= cfg.saturation_fraction * lim.tension_max
        speed = float(np.max(np.abs(joints.velocity))) if joints is not None else 0.0
        if saturated.any():
            if self._cable_sat == 0:
                self._cable_sat_v0 = speed
            self._cable_sat += 1
        else:
            self._cable_sat = 0
        if self._cable_sat >= cfg.runaway_cycles and speed > self._cable_sat_v0 + \
                _VELOCITY_GROWTH_RAD_S:
            i = int(np.flatnonzero(saturated)[0])
            return Breach(f'runaway ({cfg.runaway_cycles} cycles at >= '
                          f'{cfg.saturation_fraction:.0%} tension, joint speed growing to '
                          f'{speed:.2f} rad/s)', lim.cable_names[i], float(tension[i]),
                          float(cfg.saturation_fraction * lim.tension_max[i]), 'N', '>=')
        return None

    def forecast(self, joints: Optional[ActuatorSample], tau: np.ndarray) -> Optional[Breach]:
        """Breach if joint torques `tau` [N m] would drive a joint past its velocity limit.

        Velocity after `forecast_s` under `tau` from the measured state (rigid-body model,
        friction ignored: conservative); a joint at a hard stop pushed into it stays there.
        """
        h = self.config.forecast_s
        if h <= 0 or self.robot is None or joints is None:
            return None
        q = np.asarray(joints.position, dtype=float)
        v = np.asarray(joints.velocity, dtype=float)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v)) and np.all(np.isfinite(tau))):
            return None
        lim = self.limits
        q_in = np.clip(q, lim.position_min, lim.position_max)
        M = self.robot.mass_matrix(q_in)
        rhs = np.asarray(tau, dtype=float) - self.robot.nonlinear_effects(q_in, v)
        a = np.linalg.solve(M, rhs)
        v_next = v + h * a
        locked = ((q_in <= lim.position_min + 1e-6) & (v_next < 0)) | \
            ((q_in >= lim.position_max - 1e-6) & (v_next > 0))
        if locked.any():              # joints pushed into their hard stops stay there
            free = ~locked
            a = np.zeros_like(a)
            if free.any():
                a[free] = np.linalg.solve(M[np.ix_(free, free)], rhs[free])
            v_next = np.where(locked, 0.0, v + h * a)
        if np.any(self._viscous > 0) or np.any(self._coulomb > 0):
            # known joint friction, as the arm has it: without it a coupled mode of almost no
            # inertia (two aligned shoulder axes) seems to run away under a harmless torque
            m_eff = 1.0 / np.diag(np.linalg.inv(M))
            v_next = v_next / (1.0 + h * self._viscous / m_eff)
            v_next = np.sign(v_next) * np.maximum(np.abs(v_next) - h * self._coulomb / m_eff, 0.0)
        bound = self.config.forecast_factor * lim.velocity_max
        hit = np.flatnonzero(np.abs(v_next) > bound)
        if hit.size:
            i = int(np.argmax(np.abs(v_next) / bound))
            return Breach(f'velocity limit (forecast {h * 1e3:.0f} ms ahead under the command, '
                          f'{self.config.forecast_factor:g}x the limit)',
                          lim.joint_names[i], float(abs(v_next[i])), float(bound[i]), 'rad/s')
        return None

    def summary(self) -> dict:
        """The limits in force, as diagnostics key/values."""
        lim, cfg = self.limits, self.config

        def fmt(arr) -> str:
            return ','.join(f'{x:.4g}' for x in arr)
        out = {'joints': ','.join(lim.joint_names),
               'position_min_rad': fmt(lim.position_min),
               'position_max_rad': fmt(lim.position_max),
               'position_margin_rad': f'{cfg.position_margin_rad:g}',
               'velocity_max_rad_s': fmt(lim.velocity_max),
               'velocity_factor': f'{cfg.velocity_factor:g}',
               'effort_max_nm': fmt(lim.effort_max),
               'end_point_speed_max_m_s': f'{cfg.end_point_speed_cap_m_s:g}',
               'reduced_speed': str(cfg.reduced_speed).lower(),
               'runaway': f'{cfg.runaway_cycles} cycles >= {cfg.saturation_fraction:.0%}',
               'forecast_s': f'{cfg.forecast_s:g}',
               'stop': f'category 1: quick stop, disable at rest or after '
                       f'{cfg.stop_timeout_s:g} s'}
        if lim.cable_names:
            out['cables'] = ','.join(lim.cable_names)
            out['tension_max_n'] = fmt(lim.tension_max)
        return out


class StopCategory1:
    """Stop category 1 (IEC 60204-1): quick stop under power, then power off once at rest.

    `begin` at the breach; `step` every cycle returns True when it is time to disable: every
    |v| below `rest_velocity_rad_s` for two cycles, or `stop_timeout_s` after the breach.
    """

    def __init__(self, config: SupervisorConfig = SupervisorConfig()) -> None:
        self.config = config
        self.active = False
        self.started_s = 0.0
        self._rest = 0

    def begin(self, now_s: float) -> None:
        self.active = True
        self.started_s = now_s
        self._rest = 0

    def step(self, now_s: float, velocity: Optional[np.ndarray]) -> bool:
        """True once the axes are at rest or the time is up (then the sequence ends)."""
        if not self.active:
            return False
        if velocity is not None and np.all(np.abs(velocity) <= self.config.rest_velocity_rad_s):
            self._rest += 1
        else:
            self._rest = 0
        if self._rest >= 2 or now_s - self.started_s >= self.config.stop_timeout_s:
            self.active = False
            return True
        return False


def joint_hold_torque(robot, q: np.ndarray, v: np.ndarray, q_hold: np.ndarray,
                      bandwidth_hz: float = 2.0) -> np.ndarray:
    """Joint torque [N m] that holds the arm at `q_hold`: gravity plus a soft, critically damped
    PD weighted by the mass matrix, ``g(q) + M(q) (w^2 (q_hold - q) - 2 w v)`` (w = 2 pi
    bandwidth_hz), so every mode, a light wrist or two aligned shoulder axes included, settles at
    w: the bridge's own hold in torque mode when effort commands stop coming."""
    q = np.asarray(q, dtype=float)
    w = 2.0 * math.pi * bandwidth_hz
    return robot.gravity_torque(q) + robot.mass_matrix(q) @ (
        w * w * (np.asarray(q_hold, dtype=float) - q) - 2.0 * w * np.asarray(v, dtype=float))


def cable_hold_tensions(robot, q: np.ndarray, v: np.ndarray, q_hold: np.ndarray,
                        bandwidth_hz: float = 2.0, pretension: float = 0.1) -> np.ndarray:
    """Cable tensions [N] that hold a cable robot at `q_hold`: `joint_hold_torque` turned into
    tensions by `cable_tensions`."""
    q = np.asarray(q, dtype=float)
    return cable_tensions(robot, q, joint_hold_torque(robot, q, v, q_hold, bandwidth_hz),
                          pretension)


def cable_tensions(robot, q: np.ndarray, tau: np.ndarray, pretension: float = 0.1) -> np.ndarray:
    """Cable tensions [N] for joint torques `tau` [N m]: closest to `pretension` * tension_max
    (least squares through the cable Jacobian), clipped into [0, tension_max]."""
    q = np.asarray(q, dtype=float)
    t_max = np.asarray(robot.tension_max, dtype=float)
    t0 = pretension * t_max
    J = robot.cable_jacobian(q)
    t = t0 + np.linalg.pinv(J) @ (tau - J @ t0)
    return np.clip(t, 0.0, t_max)
