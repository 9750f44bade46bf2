"""Planner benchmark: one ZD step with the potential-energy row on industrial6, ours against a
naive numpy ZD (paper 000 Eq. 1 matrices, finite-difference Jacobian and dU/dtheta,
numpy.linalg.pinv), measured in the same run; and the time to plan a 10 s circle at 1 kHz.

A "ZD step" is one evaluation of zdot = A^+ b (paper 000, Eq. 7) at a state: kinematics,
Jacobian, potential energy and its gradient, and the minimum-norm solve. RK4 does four per
integration step.
"""
from __future__ import annotations

import time

import numpy as np

from exo_description import load_robot
from exo_planner.paths import CirclePath
from exo_planner.zd import ZDOptions, ZeroingDynamics

THETA0 = np.array([1.2 * np.pi / 8, 1.2 * np.pi / 6, 0.0, 1.2 * np.pi / 3, -1.2 * np.pi / 6,
                   1.2 * np.pi / 4])
GAMMA = 100.0
G = 9.81
# masses and centre-of-mass distances documented in exo_description/urdf/industrial6.urdf
M1, M2, M3, LC1, LC2, LC3, L1, L2 = 3.0, 2.0, 1.0, 0.10, 0.08, 0.04, 0.3109, 0.2635


def naive_fk(th: np.ndarray) -> np.ndarray:
    """End point from the six homogeneous matrices of paper 000, Eq. 1 (T(theta4) with
    alpha4 = +pi/2 of Table 1, since the printed matrix is a reflection)."""
    def dh(theta, d, a, alpha):
        c, s = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(alpha), np.sin(alpha)
        return np.array([[c, -s * ca, s * sa, a * c], [s, c * ca, -c * sa, a * s],
                         [0.0, sa, ca, d], [0.0, 0.0, 0.0, 1.0]])
    T = dh(th[0], 0.0, 0.0, -np.pi / 2)
    T = T @ dh(th[1] - np.pi / 2, 0.0, 0.0, -np.pi / 2)
    T = T @ dh(th[2] - np.pi / 2, 0.3109, 0.0, -np.pi / 2)
    T = T @ dh(th[3], 0.0, 0.0, np.pi / 2)
    T = T @ dh(th[4] + np.pi / 2, 0.2635, 0.0, np.pi / 2)
    T = T @ dh(th[5] + np.pi / 2, 0.0, 0.1, 0.0)
    return T[:3, 3].copy()


def naive_energy(th: np.ndarray) -> float:
    """Paper 000's closed-form U (Sec. 2.1, m3 term read with + as the URDF documents)."""
    s, c = np.sin(th), np.cos(th)
    b = c[1] * s[2] * s[3] - s[1] * c[3]
    a = c[1] * s[2] * c[3] * s[4] + s[1] * s[3] * s[4] - c[1] * c[2] * c[4]
    return (-M1 * G * LC1 * s[1] + M2 * G * (LC2 * b - L1 * s[1])
            + M3 * G * (LC3 * (s[5] * a + c[5] * b) + L2 * b - L1 * s[1]))


def naive_step(th, r_d, rdot_d, u0, h=1e-7):
    r = naive_fk(th)
    u = naive_energy(th)
    J = np.empty((3, 6))
    dU = np.empty(6)
    for i in range(6):
        tp = th.copy()
        tp[i] += h
        J[:, i] = (naive_fk(tp) - r) / h
        dU[i] = (naive_energy(tp) - u) / h
    A = np.vstack((J, dU))
    b = np.append(rdot_d - GAMMA * (r - r_d), -GAMMA * (u - u0))
    return np.linalg.pinv(A) @ b


def _interleaved_us(fns, states, repeats=3):
    """Per-call times [us] of each function, calls interleaved so both see the same load."""
    out = [[] for _ in fns]
    for _ in range(repeats):
        for args in states:
            for k, fn in enumerate(fns):
                t0 = time.perf_counter_ns()
                fn(*args)
                out[k].append((time.perf_counter_ns() - t0) * 1e-3)
    return [np.array(o) for o in out]


def main() -> None:
    robot = load_robot('industrial6')
    zd = ZeroingDynamics(robot, ZDOptions(gamma=GAMMA, rate_hz=1000.0, pe_constraint=True))
    p0 = zd.end_point(THETA0)
    u0 = zd.potential_energy(THETA0)
    path = CirclePath.through(p0, 0.10, 'xz', 10.0, duration_s=10.0)

    # time to plan a 10 s circle at 1 kHz (RK4, 4 ZD steps per sample)
    plan_s = []
    for _ in range(3):
        t0 = time.perf_counter()
        plan = zd.plan(THETA0, path)
        plan_s.append(time.perf_counter() - t0)
    # states along the planned circle, slightly perturbed
    rng = np.random.default_rng(0)
    idx = rng.integers(0, plan.times_s.size, 400)
    states = [(plan.positions[k] + rng.normal(0, 1e-4, 6), path.position(plan.times_s[k]),
               path.velocity(plan.times_s[k])) for k in idx]
    # agreement of the two steps (naive suffers finite-difference error)
    e_rel = max(np.linalg.norm(zd.rate(q, rd, vd, u0)[0] - naive_step(q, rd, vd, u0))
                / np.linalg.norm(naive_step(q, rd, vd, u0)) for q, rd, vd in states[:50])
    fk_err = max(np.linalg.norm(naive_fk(q) - zd.end_point(q)) for q, _, _ in states[:50])
    u_err = max(abs((naive_energy(q) - naive_energy(THETA0))
                    - (zd.potential_energy(q) - u0)) for q, _, _ in states[:50])

    ours, naive = _interleaved_us([lambda q, rd, vd: zd.rate(q, rd, vd, u0),
                                   lambda q, rd, vd: naive_step(q, rd, vd, u0)], states)
    med_o, p99_o = np.median(ours), np.percentile(ours, 99)
    med_n, p99_n = np.median(naive), np.percentile(naive, 99)
    print('bench_planner: ZD step with the potential-energy row, industrial6 '
          f'({ours.size} samples each)')
    print(f'  naive numpy (Eq. 1 matrices, FD J and dU, pinv): median {med_n:8.1f} us  '
          f'p99 {p99_n:8.1f} us')
    print(f'  exo_planner (pinocchio, min-norm solve, bounds):  median {med_o:8.1f} us  '
          f'p99 {p99_o:8.1f} us')
    print(f'  ratio naive/ours: median {med_n / med_o:.1f}x  p99 {p99_n / p99_o:.1f}x '
          '(aim >= 6x)')
    print(f'  agreement: FK {fk_err:.1e} m, U {u_err:.1e} J, zdot relative {e_rel:.1e} '
          '(finite differences)')
    print(f'  plan a 10 s X-Z circle at 1 kHz (RK4): median {np.median(plan_s):.2f} s '
          f'(min {min(plan_s):.2f} s), status {plan.status.value}, '
          f'max error after 1 s {plan.metrics["max_tracking_error_after_1s_m"]:.1e} m; '
          f'naive would need about {4 * 10000 * med_n * 1e-6:.1f} s')


if __name__ == '__main__':
    main()
