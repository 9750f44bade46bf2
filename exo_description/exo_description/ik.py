"""Inverse kinematics of the end point: analytic for the 4-DoF arms, numerical otherwise.

Frames as in `model`: S the shoulder centre (where the three shoulder axes meet), A the elbow and
W the end point (wrist) p_WE, all in the base frame; F the anterior (forward) unit vector and
U = -gravity/|gravity| the up vector of the robot.

4-DoF arms (shoulder x3 meeting at S, the third along the upper arm, elbow at A): the wrist fixes
the elbow up to a circle (|A - S| = l1, |A - W| = l2). Paper 002 (Sec. III-B, Fig. 4) resolves
this single infinity by taking the solution "where the plane formed by the shoulder joint, the
elbow joint and the wrist is perpendicular to the frontal plane": the plane through S and W that
contains F. Two elbows lie in it, on either side of the line SW; we take the lower one (elbow
hanging, the natural posture; if both are at the same height, the outer one, `robot.lateral`).
When SW is along F every plane through it qualifies and we take the vertical one (elbow below
SW). The elbow angle follows from |W - S| alone (Paden-Kahan subproblem 3); given A, the other
joint angles follow from two Paden-Kahan subproblems 2 (two rotations about known axes mapping a
vector to another), solved exactly. If that configuration breaks a joint limit, the elbow is
swung about SW step by step away from the Fig. 4 elbow until a configuration within the limits
is found; if the steps miss a narrow window, damped least squares (below) finishes the search.
No such configuration: UnreachableError.

Other robots (industrial6): position-only damped least squares with active joint limits, from
the caller's seed, the middle of the limits and a few seeded random starts.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Optional

import numpy as np
import pinocchio as pin

from .errors import ModelError, UnreachableError

if TYPE_CHECKING:
    from .model import Robot

__all__ = ['solve_ik', 'arm_ik', 'numerical_ik', 'ArmStructure', 'arm_structure',
           'fig4_elbow']

_POSITION_TOL_M = 1e-9


@dataclass(frozen=True)
class ArmStructure:
    """Zero-configuration geometry of a spherical-shoulder + elbow arm (base frame)."""

    shoulder: np.ndarray      # S (3,)
    axes: np.ndarray          # (4, 3) unit joint axes at q = 0
    elbow0: np.ndarray        # A - S at q = 0
    wrist0: np.ndarray        # W - S at q = 0
    l1: float                 # |A - S|
    l2: float                 # |W - A|
    anterior: np.ndarray      # F
    up: np.ndarray            # U
    lateral: np.ndarray       # outward from the body


def arm_structure(robot: 'Robot') -> Optional[ArmStructure]:
    """The arm geometry if `robot` is a 4-DoF spherical-shoulder + elbow arm, else None."""
    cached = getattr(robot, '_arm_structure', False)
    if cached is not False:
        return cached
    result = None
    if robot.nq == 4 and robot.elbow_frame_id is not None:
        model = robot.model
        data = model.createData()
        q0 = np.zeros(4)
        pin.computeJointJacobians(model, data, q0)
        pin.updateFramePlacements(model, data)
        axes = np.array(data.J[3:, :].T)
        origins = np.array([data.oMi[i].translation for i in range(1, 5)])
        s = origins[0]
        a = np.array(data.oMf[robot.elbow_frame_id].translation)
        w = np.array(data.oMf[robot.end_frame_id].translation)
        ua = a - s
        ok = (np.allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-9)
              and np.allclose(origins[1], s, atol=1e-9) and np.allclose(origins[2], s, atol=1e-9)
              and np.allclose(origins[3], a, atol=1e-9) and np.linalg.norm(ua) > 1e-6
              and np.linalg.norm(np.cross(axes[2], ua)) < 1e-9 * np.linalg.norm(ua)
              and abs(axes[0] @ axes[1]) < 1 - 1e-6 and abs(axes[2] @ axes[3]) < 1 - 1e-6)
        if ok:
            g = robot.gravity
            up = -g / np.linalg.norm(g) if np.linalg.norm(g) > 0 else np.array([0.0, 0.0, 1.0])
            result = ArmStructure(shoulder=s, axes=axes, elbow0=ua, wrist0=w - s,
                                  l1=float(np.linalg.norm(ua)),
                                  l2=float(np.linalg.norm(w - a)),
                                  anterior=np.asarray(robot.anterior, dtype=float), up=up,
                                  lateral=np.asarray(robot.lateral, dtype=float))
    robot._arm_structure = result
    return result


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _sp1(axis: np.ndarray, u: np.ndarray, v: np.ndarray) -> float:
    """Paden-Kahan subproblem 1: theta with Rot(axis, theta) u = v (axis through the origin)."""
    up = u - axis * (axis @ u)
    vp = v - axis * (axis @ v)
    return math.atan2(float(axis @ _cross(up, vp)), float(up @ vp))


def _sp2(w1: np.ndarray, w2: np.ndarray, p: np.ndarray, q: np.ndarray) -> list:
    """Paden-Kahan subproblem 2: all (t1, t2) with Rot(w1, t1) Rot(w2, t2) p = q."""
    c12 = float(w1 @ w2)
    den = c12 * c12 - 1.0
    alpha = (c12 * (w2 @ p) - w1 @ q) / den
    beta = (c12 * (w1 @ q) - w2 @ p) / den
    cross = _cross(w1, w2)
    g2 = (p @ p - alpha ** 2 - beta ** 2 - 2 * alpha * beta * c12) / (cross @ cross)
    if g2 < -1e-10 * max(1.0, p @ p):
        return []
    gammas = [0.0] if g2 <= 0 else [math.sqrt(g2), -math.sqrt(g2)]
    out = []
    for gamma in gammas:
        z = alpha * w1 + beta * w2 + gamma * cross
        out.append((_sp1(w1, z, q), _sp1(w2, p, z)))
    return out


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    return pin.exp3(axis * angle)


def _fit_limits(angle: float, low: float, high: float, tol: float = 1e-12) -> Optional[float]:
    for cand in (angle, angle - 2 * math.pi, angle + 2 * math.pi):
        if low - tol <= cand <= high + tol:
            return min(max(cand, low), high)
    return None


def fig4_elbow(arm: ArmStructure, w: np.ndarray, swivel: float = 0.0) -> Optional[np.ndarray]:
    """Elbow A - S for the wrist w = W - S: the Fig. 4 elbow of paper 002, swung by `swivel` [rad]
    about SW. None if |w| is outside [|l1 - l2|, l1 + l2]."""
    d = float(np.linalg.norm(w))
    l1, l2 = arm.l1, arm.l2
    if d < 1e-9 or d > l1 + l2 + 1e-12 or d < abs(l1 - l2) - 1e-12:
        return None
    n = w / d
    h = (d * d + l1 * l1 - l2 * l2) / (2 * d)
    rho = math.sqrt(max(l1 * l1 - h * h, 0.0))
    e = arm.anterior - (arm.anterior @ n) * n
    if np.linalg.norm(e) < 1e-6:
        e = -arm.up - (-arm.up @ n) * n
        if np.linalg.norm(e) < 1e-6:
            e = np.cross(n, arm.anterior)
    else:
        e = e / np.linalg.norm(e)
        height = float(e @ arm.up)
        if abs(height) > 1e-9:
            e = -e if height > 0 else e
        elif e @ arm.lateral < 0:
            e = -e
    e = e / np.linalg.norm(e)
    f = _cross(n, e)
    return h * n + rho * (math.cos(swivel) * e + math.sin(swivel) * f)


def _arm_solutions(robot: 'Robot', arm: ArmStructure, w: np.ndarray, a: np.ndarray) -> list:
    """All joint vectors within the limits with elbow a and wrist w (both relative to S)."""
    ax = arm.axes
    sols = []
    for t1, t2 in _sp2(ax[0], ax[1], arm.elbow0, a):
        r12 = _rot(ax[0], t1) @ _rot(ax[1], t2)
        v = r12.T @ w - arm.elbow0
        for t3, t4 in _sp2(ax[2], ax[3], arm.wrist0 - arm.elbow0, v):
            q = []
            for i, t in enumerate((t1, t2, t3, t4)):
                fitted = _fit_limits(t, robot.lower[i], robot.upper[i])
                if fitted is None:
                    break
                q.append(fitted)
            if len(q) == 4:
                sols.append(np.array(q))
    return sols


def _elbow_angles(arm: ArmStructure, d: float) -> list:
    """Elbow angles t4 with |a0 + Rot(w4, t4)(w0 - a0)| = d (Paden-Kahan subproblem 3)."""
    a0, u0, w4 = arm.elbow0, arm.wrist0 - arm.elbow0, arm.axes[3]
    u_par = w4 * (w4 @ u0)
    u_perp = u0 - u_par
    c = 0.5 * (d * d - a0 @ a0 - u0 @ u0) - a0 @ u_par
    big_a, big_b = float(a0 @ u_perp), float(a0 @ _cross(w4, u_perp))
    r = math.hypot(big_a, big_b)
    if r < 1e-12 or abs(c) > r * (1 + 1e-12):
        return []
    phi, delta = math.atan2(big_b, big_a), math.acos(max(-1.0, min(1.0, c / r)))
    return [phi + delta, phi - delta]


def arm_ik(robot: 'Robot', p: Any, q_seed: Any = None, swivel_step_rad: float = math.radians(5.0)
           ) -> np.ndarray:
    """Wrist-point IK of a 4-DoF arm (paper 002 Fig. 4 choice, see the module docstring)."""
    arm = arm_structure(robot)
    if arm is None:
        raise ModelError(f'{robot.name} is not a 4-DoF spherical-shoulder + elbow arm')
    p = robot.check_point(p)
    seed = None if q_seed is None else robot.check_q(q_seed, 'q_seed')
    w = p - arm.shoulder
    d = float(np.linalg.norm(w))
    if d > arm.l1 + arm.l2 or d < abs(arm.l1 - arm.l2):
        raise UnreachableError(f'p={p.tolist()}: |p - shoulder| = {d:.4f} m is outside '
                               f'[{abs(arm.l1 - arm.l2):.4f}, {arm.l1 + arm.l2:.4f}] m')
    elbow = [t for t in _elbow_angles(arm, d)
             if _fit_limits(t, robot.lower[3], robot.upper[3], 1e-9) is not None]
    if not elbow:
        raise UnreachableError(f'p={p.tolist()}: |p - shoulder| = {d:.4f} m needs an elbow angle '
                               f'outside [{robot.lower[3]:.4f}, {robot.upper[3]:.4f}] rad')
    n_steps = int(math.ceil(math.pi / swivel_step_rad))
    swivels = [0.0] + [s * k * swivel_step_rad for k in range(1, n_steps + 1) for s in (1, -1)]
    for swivel in swivels:
        a = fig4_elbow(arm, w, swivel)
        if a is None:
            break
        sols = [q for q in _arm_solutions(robot, arm, w, a)
                if np.linalg.norm(robot.end_point(q) - p) < _POSITION_TOL_M * 10]
        if sols:
            ref = seed if seed is not None else 0.5 * (robot.lower + robot.upper)
            return min(sols, key=lambda q: float(np.sum((q - ref) ** 2)))
    try:
        return numerical_ik(robot, p, seed)
    except UnreachableError as err:
        raise UnreachableError(f'p={p.tolist()}: no elbow position on the swivel circle (steps of '
                               f'{math.degrees(swivel_step_rad):.1f} deg) gives joint angles '
                               f'within the limits of {robot.name}, nor does damped least squares '
                               f'({err})') from err


def _reach(robot: 'Robot') -> tuple[np.ndarray, float]:
    cached = getattr(robot, '_reach_bound', None)
    if cached is None:
        model = robot.model
        data = model.createData()
        pin.forwardKinematics(model, data, np.zeros(robot.nq))
        pin.updateFramePlacements(model, data)
        base = np.array(data.oMi[1].translation)
        pts = [np.array(data.oMi[i].translation) for i in range(1, model.njoints)]
        pts.append(np.array(data.oMf[robot.end_frame_id].translation))
        bound = float(sum(np.linalg.norm(b - a) for a, b in zip(pts, pts[1:])))
        cached = (base, bound)
        robot._reach_bound = cached
    return cached


def numerical_ik(robot: 'Robot', p: Any, q_seed: Any = None, tol_m: float = 1e-10,
                 max_iter: int = 100, n_random: int = 12) -> np.ndarray:
    """Position-only damped least squares with active joint limits, several seeds."""
    p = robot.check_point(p)
    base, bound = _reach(robot)
    if np.linalg.norm(p - base) > bound + 1e-12:
        raise UnreachableError(f'p={p.tolist()} is {np.linalg.norm(p - base):.4f} m from the '
                               f'first joint, beyond the reach {bound:.4f} m of {robot.name}')
    lo, hi = robot.lower, robot.upper
    seeds = []
    if q_seed is not None:
        seeds.append(np.clip(robot.check_q(q_seed, 'q_seed'), lo, hi))
    seeds.append(0.5 * (lo + hi))
    rng = np.random.default_rng(12345)
    seeds += [rng.uniform(lo, hi) for _ in range(n_random)]
    best = None
    for q in seeds:
        q = q.copy()
        for _ in range(max_iter):
            e = p - robot.end_point(q)
            err = float(np.linalg.norm(e))
            if err < tol_m:
                return q
            jac = robot.end_point_jacobian(q)
            free = ~(((q <= lo + 1e-12) & (jac.T @ e < 0)) | ((q >= hi - 1e-12) & (jac.T @ e > 0)))
            jf = jac[:, free]
            lam2 = 1e-8 + 1e-2 * err * err
            dq = np.zeros(robot.nq)
            dq[free] = jf.T @ np.linalg.solve(jf @ jf.T + lam2 * np.eye(3), e)
            step = float(np.max(np.abs(dq)))
            if step > 0.4:
                dq *= 0.4 / step
            if step < 1e-14:
                break
            q = np.clip(q + dq, lo, hi)
        err = float(np.linalg.norm(p - robot.end_point(q)))
        if best is None or err < best[0]:
            best = (err, q)
    raise UnreachableError(f'p={p.tolist()}: damped least squares from {len(seeds)} seeds got no '
                           f'closer than {best[0]:.3g} m within the joint limits of {robot.name}')


def solve_ik(robot: 'Robot', p: Any, q_seed: Any = None) -> np.ndarray:
    """`arm_ik` for 4-DoF arms, `numerical_ik` otherwise."""
    if arm_structure(robot) is not None:
        return arm_ik(robot, p, q_seed)
    return numerical_ik(robot, p, q_seed)
