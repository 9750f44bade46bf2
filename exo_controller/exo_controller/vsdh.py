"""VSDH multi-joint controller, paper 001 Sec. 3, Eqs. 15-19 and 51.

Frames: base frame W of the robot model (rehab4: y up); B is the end point (wrist), x = p_WB.

    tau = -C q_dot - J_x(q)^T K dx - lambda J_phi(q)^T + G_hat(q),   dx = x(q) - x_d   # Eq. 19
    tau = -C q_dot - J_x(q)^T K dx + G_hat(q)                                         # Eq. 51

(Eq. 51 as printed omits G_hat "assuming that the gravity term is fully compensated": the
suite adds it, as in Eq. 19.) The plane constraint (Eqs. 15-18): n = p_WB0 x p_WB' (normal of
the plane O-B-B' through the base origin O, start B and target B'), phi(q) = n . x(q),
J_phi = n^T J_x; the distance of B to the plane is phi / |n| (Eq. 16).

The stiffness K: paper 001 gives four values per gain set, (k11..k44), while J_x^T K dx needs a
3x3 K. Three values are read as the diagonal Cartesian stiffness of Eq. 19 [N/m]; n values (the
paper's sets) as a diagonal stiffness on the joint side, tau_K = -diag(K) J_x^T dx [N m/m]. The
two agree for K = k I.

The multiplier lambda, three readings (`lambda_mode`):

- ``'constant'``: lambda = lambda_d as printed (Sec. 4.3: 50). A constant times J_phi^T is a
  constant-direction push, not a constraint: it drives the end point *off* the plane.
- ``'penalty'``: lambda = lambda_d * phi(q): a spring of stiffness lambda_d |n|^2 [N/m] along the
  normal. With |n| = 0.31 m^2 for Sec. 4.1 and lambda_d = 50 it is 4.7 N/m, far weaker than the
  inertial coupling, so B leaves the plane about as much as without it.

  Measured on rehab4, Sec. 4.1 with the paper's Eq. 19 gains over 5 s (test_vsdh.py): largest
  plane distance 0.39 m (constant), 66 mm (penalty), 68 mm (no term), 3e-11 m (constraint).
- ``'constraint'`` (default): Arimoto's reading, lambda(t) is the constraint force. Each cycle
  it is solved from the model so that phi obeys phi_ddot + 2 zeta w phi_dot + w^2 phi = 0:
  with tau = tau_0 - lambda J_phi^T and q_ddot = M^-1 (tau - h),
  phi_ddot = J_phi M^-1 (tau_0 - h) - lambda J_phi M^-1 J_phi^T + n . (J_x_dot q_dot), so

      lambda = [J_phi M^-1 (tau_0 - h) + n . (J_x_dot q_dot) + 2 zeta w phi_dot + w^2 phi]
               / (J_phi M^-1 J_phi^T).

  It is the only one of the three that keeps B in the plane O-B-B' (to integration accuracy,
  since phi(0) = phi_dot(0) = 0 at the start and the decay law pulls back any model or
  sampling error); that plane is the point of the term (paper 001, Constraint 2: the most
  comfortable path is the straight line B B', which lies in it), hence the default.
  J_x_dot q_dot is the end point's drift acceleration (pinocchio classical acceleration at
  q_ddot = 0).

Sampled-data damping (`sample_period_s`): held over a control period, -C q_dot destabilises
modes of almost no inertia (rehab4 near q2 = 90 deg, where the q1 and q3 axes align and their
relative mode carries only the gimbal links, ~6e-4 kg m^2: c T / h > 2 at 1 kHz for c > 1.2).
With a period given, the damping term is the one that decays each mode over the period as
-C q_dot would (`safety.sampled_damping`); it equals -C q_dot in the limit T -> 0. None (the
default) is the continuous law as printed.

Spring saturation (`spring_saturation_m` > 0, off by default): the spring acts on dx clipped
to that length, so a far target does not ask for K |dx| at once (paper 001 Sec. 4.1 starts
0.63 m away: with a stiffness that settles to 1 mm in 5 s that is hundreds of newtons, beyond
the joints' effort limits, and a clamped torque would break the plane constraint). Near the
target (|dx| below the saturation) it is Eq. 19 unchanged.

Posture (`posture_gain` > 0, off by default): Eq. 19 leaves the arm's self-motion (the elbow
swinging about the line O-B, which the plane term does not fix since phi depends on B only)
to the damping alone; on Sec. 4.1 it ends with q3 near -70 deg, outside rehab4's [-45, 75] deg.
A joint spring toward `posture` (default: the middle of the joint ranges), projected into the
dynamically consistent null space of J_x, steers the self-motion without accelerating B (and
the constraint force is solved after it, so the plane is kept).

Target: fixed x_d (`set_goal`), or a moving x_d(t) passed to `step` (e.g. the end point of a
reference trajectory's current sample) with the plane built from the start point and the
trajectory's final end point.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import pinocchio as pin

from .errors import ControllerInputError
from .pd_gravity import joint_gains
from .safety import capped_stiffness, check_vector, mass_factor, mass_modes, sampled_damping

__all__ = ['LAMBDA_MODES', 'PlaneConstraint', 'Vsdh', 'VsdhTerms']

LAMBDA_MODES = ('constraint', 'penalty', 'constant', 'none')


class PlaneConstraint:
    """Plane O-B-B' through the origin, the start point and the target (paper 001, Eqs. 15-17)."""

    def __init__(self, p_start, p_target, min_normal: float = 1e-9) -> None:
        self.p_start = check_vector(p_start, 3, 'p_start')
        self.p_target = check_vector(p_target, 3, 'p_target')
        self.normal = np.cross(self.p_start, self.p_target)            # Eq. 15
        self.normal_norm = float(np.linalg.norm(self.normal))
        if self.normal_norm < min_normal:
            raise ControllerInputError(
                f'start {self.p_start.tolist()} and target {self.p_target.tolist()} are collinear '
                f'with the origin (|n|={self.normal_norm:.3g} < {min_normal}): the plane O-B-B\' '
                'is undefined')

    def phi(self, x) -> float:
        """phi = n . x (Eq. 17), [m^3]."""
        return float(self.normal @ x)

    def distance(self, x) -> float:
        """Signed distance of x to the plane (Eq. 16) [m]."""
        return float(self.normal @ x) / self.normal_norm


@dataclass(frozen=True)
class VsdhTerms:
    """The parts of the last VSDH torque, for diagnostics and tests."""

    tau: np.ndarray
    dx: np.ndarray
    lam: float
    phi: float
    plane_distance_m: float


class Vsdh:
    """VSDH controller (Eq. 19; `lambda_mode='none'` is Eq. 51).

    damping C (n,) [N m s/rad]; stiffness K (3,) Cartesian [N/m] or (n,) joint side [N m/m];
    lambda_gain lambda_d for 'constant' and 'penalty'; plane_omega_rad_s, plane_zeta for
    'constraint'.
    """

    def __init__(self, robot, damping, stiffness, lambda_mode: str = 'constraint',
                 lambda_gain: float = 50.0, plane_omega_rad_s: float = 30.0,
                 plane_zeta: float = 1.0, gravity_compensation: bool = True,
                 sample_period_s: Optional[float] = None,
                 spring_saturation_m: float = 0.0, posture_gain=0.0,
                 posture=None, max_frequency_rad_s: Optional[float] = None) -> None:
        n = robot.nq
        self.robot = robot
        self.damping = joint_gains(damping, n, 'damping')
        k = np.asarray(stiffness, dtype=float)
        if k.ndim == 0:
            k = np.full(3, float(k))
        if k.shape not in ((3,), (n,)):
            raise ControllerInputError(f'stiffness has {k.size} values; give 3 (Cartesian) '
                                       f'or {n} (joint side)')
        self.stiffness = joint_gains(k, k.size, 'stiffness')
        self.cartesian_stiffness = k.shape == (3,) and n != 3
        if lambda_mode not in LAMBDA_MODES:
            raise ControllerInputError(f'lambda_mode={lambda_mode!r} is not one of {LAMBDA_MODES}')
        self.lambda_mode = lambda_mode
        for name, val in (('lambda_gain', lambda_gain), ('plane_omega_rad_s', plane_omega_rad_s),
                          ('plane_zeta', plane_zeta)):
            if not np.isfinite(val) or val < 0.0:
                raise ControllerInputError(f'{name}={val} must be finite and >= 0')
        self.lambda_gain = float(lambda_gain)
        self.omega = float(plane_omega_rad_s)
        self.zeta = float(plane_zeta)
        self.gravity_compensation = bool(gravity_compensation)
        if sample_period_s is not None and not (np.isfinite(sample_period_s) and sample_period_s > 0):
            raise ControllerInputError(f'sample_period_s={sample_period_s} must be > 0 or None')
        self.sample_period_s = sample_period_s
        if not (np.isfinite(spring_saturation_m) and spring_saturation_m >= 0.0):
            raise ControllerInputError(f'spring_saturation_m={spring_saturation_m} must be >= 0')
        self.spring_saturation_m = float(spring_saturation_m)
        self.posture_gain = joint_gains(posture_gain, n, 'posture_gain')
        self.max_frequency_rad_s = max_frequency_rad_s
        self._posture_on = bool(np.any(self.posture_gain > 0.0))
        self.posture = (0.5 * (np.asarray(robot.lower) + np.asarray(robot.upper)) if posture is None
                        else check_vector(posture, n, 'posture'))
        self.model = robot.model
        self.data = robot.model.createData()
        self._below_diagonal = np.tri(n, k=-1, dtype=bool)
        self._on_or_below_diagonal = np.tri(n, dtype=bool)
        self.frame_id = robot.end_frame_id
        self.x_d: Optional[np.ndarray] = None
        self.plane: Optional[PlaneConstraint] = None
        self.last: Optional[VsdhTerms] = None

    @property
    def uses_plane(self) -> bool:
        return self.lambda_mode != 'none'

    def set_goal(self, x_d, p_start=None, plane_target=None) -> None:
        """Fix the target x_d (3,) [m]; the plane goes through O, `p_start` and `plane_target`.

        `plane_target` defaults to x_d (fixed target); for a moving target give the final point.
        Without `p_start` no plane is built (call again with it before using a plane mode).
        """
        self.x_d = check_vector(x_d, 3, 'x_d')
        if p_start is not None and self.uses_plane:
            target = self.x_d if plane_target is None else plane_target
            self.plane = PlaneConstraint(p_start, target)

    def _kinematics(self, q, v):
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        pin.updateFramePlacement(self.model, self.data, self.frame_id)
        x = self.data.oMf[self.frame_id].translation.copy()
        drift = pin.getFrameClassicalAcceleration(self.model, self.data, self.frame_id,
                                                  pin.LOCAL_WORLD_ALIGNED).linear.copy()
        jac = pin.computeFrameJacobian(self.model, self.data, q, self.frame_id,
                                       pin.LOCAL_WORLD_ALIGNED)[:3]
        return x, jac, drift

    def step(self, t: float, q, v, x_d=None, tau0_filter=None) -> np.ndarray:
        """Joint torque (n,) [N m]; `x_d` (3,) overrides the stored target for this cycle.

        `tau0_filter` (e.g. an HTF smoother's `step`) is applied to the torque without the
        plane term before the constraint force is solved for it, so smoothing never breaks
        the constraint.
        """
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        target = self.x_d if x_d is None else np.asarray(x_d, dtype=float)
        if target is None:
            raise ControllerInputError('VSDH has no target: call set_goal or pass x_d')
        x, jac, drift = self._kinematics(q, v)
        dx = x - target
        dx_spring = dx
        if self.spring_saturation_m > 0.0:
            norm = float(np.linalg.norm(dx))
            if norm > self.spring_saturation_m:
                dx_spring = dx * (self.spring_saturation_m / norm)
        if self.cartesian_stiffness:
            tau = -jac.T @ (self.stiffness * dx_spring)
        else:
            tau = -self.stiffness * (jac.T @ dx_spring)
        mass = factor = None
        if self._posture_on:
            mass = self._mass(q)
            e = self.posture - q
            if self.max_frequency_rad_s is None:
                spring = self.posture_gain * e
            else:
                factor = mass_factor(mass)
                spring = capped_stiffness(mass, self.posture_gain, self.max_frequency_rad_s,
                                          mass_modes(mass, self.posture_gain, factor)) @ e
            tau += self._null_space(mass, jac) @ spring
        if self.sample_period_s is None:
            tau -= self.damping * v
        else:
            mass = self._mass(q) if mass is None else mass
            tau += sampled_damping(mass, self.damping, v, self.sample_period_s,
                                   mass_modes(mass, self.damping, factor))
        g = pin.computeGeneralizedGravity(self.model, self.data, q)
        if self.gravity_compensation:
            tau += g
        if tau0_filter is not None:
            tau = np.asarray(tau0_filter(tau), dtype=float)
        lam, phi, dist = 0.0, float('nan'), float('nan')
        if self.uses_plane:
            if self.plane is None:
                raise ControllerInputError('VSDH plane mode needs the start point: '
                                           'call set_goal(x_d, p_start)')
            n_vec = self.plane.normal
            j_phi = n_vec @ jac
            phi = float(n_vec @ x)
            dist = phi / self.plane.normal_norm
            if self.lambda_mode == 'constant':
                lam = self.lambda_gain
            elif self.lambda_mode == 'penalty':
                lam = self.lambda_gain * phi
            else:
                lam = self._constraint_force(q, v, tau, j_phi, phi, float(n_vec @ drift), mass)
            tau = tau - lam * j_phi
        self.last = VsdhTerms(tau=tau.copy(), dx=dx, lam=lam, phi=phi, plane_distance_m=dist)
        return tau

    @staticmethod
    def _null_space(mass, jac) -> np.ndarray:
        """Dynamically consistent null-space projector N^T = I - J^T Jbar^T of the end point.

        A torque N^T tau_0 causes no end-point acceleration (Jbar = M^-1 J^T (J M^-1 J^T)^-1).
        """
        minv_jt = np.linalg.solve(mass, jac.T)
        lam = np.linalg.pinv(jac @ minv_jt, rcond=1e-8)
        return np.eye(mass.shape[0]) - jac.T @ (lam @ minv_jt.T)

    def _mass(self, q) -> np.ndarray:
        mass = pin.crba(self.model, self.data, q)      # the upper triangle only
        # np.triu(mass) + np.triu(mass, 1).T, with the masks built once
        return (np.where(self._below_diagonal, 0.0, mass)
                + np.where(self._on_or_below_diagonal, 0.0, mass).T)

    def _constraint_force(self, q, v, tau0, j_phi, phi, phi_drift, mass=None) -> float:
        """lambda such that phi_ddot = -2 zeta w phi_dot - w^2 phi under tau0 - lambda J_phi^T."""
        if mass is None:
            mass = self._mass(q)
        h = pin.nonLinearEffects(self.model, self.data, q, v)
        rhs = np.linalg.solve(mass, np.column_stack([tau0 - h, j_phi]))
        denom = float(j_phi @ rhs[:, 1])
        if denom <= 1e-12 * max(1.0, float(j_phi @ j_phi)):
            return 0.0
        phi_dot = float(j_phi @ v)
        num = float(j_phi @ rhs[:, 0]) + phi_drift \
            + 2.0 * self.zeta * self.omega * phi_dot + self.omega ** 2 * phi
        return num / denom
