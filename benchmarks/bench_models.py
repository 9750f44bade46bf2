"""End point + end-point Jacobian + gravity torque of industrial6: model API vs naive numpy.

One "call" is what a controller tick needs at a new configuration q: the end point, its (3, 6)
Jacobian and the gravity torque (6,). The suite's pinocchio-backed `Robot` (one
computeJointJacobians per q, computeGeneralizedGravity) against a naive numpy implementation of
paper 000: the six matrices of Eq. 1 multiplied out, the Jacobian by forward finite differences
(6 more products) and the gravity torque by forward finite differences of the paper's U
(Sec. 2.1, with the masses documented in industrial6.urdf). Both run in the same process on the
same configurations (a new q every call, so no cache helps). Prints median and p99 per call [us]
and the ratio naive / suite, and the largest difference between the two results. A second part
times cable4's cable_lengths + analytic cable_jacobian against lengths + finite differences and
against the one-pass `CableKinematics` (lengths and Jacobian together, as the sim uses them).

Usage: python benchmarks/bench_models.py [--calls 3000]
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np

from exo_description import load_robot
from exo_description.cable_geometry import CableKinematics

D3, D5, A6 = 0.3109, 0.2635, 0.1
M, LC, G = (3.0, 2.0, 1.0), (0.10, 0.08, 0.04), 9.81


def _t(theta: float, alpha_sign: float, d: float = 0.0) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    if alpha_sign < 0:
        return np.array([[c, 0, -s, 0], [s, 0, c, 0], [0, -1, 0, d], [0, 0, 0, 1.0]])
    return np.array([[c, 0, s, 0], [s, 0, -c, 0], [0, 1, 0, d], [0, 0, 0, 1.0]])


def naive_end_point(q: np.ndarray) -> np.ndarray:
    """Paper 000 Eq. 1 (T(theta4) with Table 1's alpha4 = +pi/2)."""
    t6 = q[5] + math.pi / 2
    c6, s6 = math.cos(t6), math.sin(t6)
    m6 = np.array([[c6, -s6, 0, A6 * c6], [s6, c6, 0, A6 * s6], [0, 0, 1, 0], [0, 0, 0, 1.0]])
    t = (_t(q[0], -1) @ _t(q[1] - math.pi / 2, -1) @ _t(q[2] - math.pi / 2, -1, D3)
         @ _t(q[3], 1) @ _t(q[4] + math.pi / 2, 1, D5) @ m6)
    return t[:3, 3]


def naive_u(q: np.ndarray) -> float:
    """Paper 000 Sec. 2.1 U."""
    s, c = np.sin(q), np.cos(q)
    b = c[1] * s[2] * s[3] - s[1] * c[3]
    a = c[1] * s[2] * c[3] * s[4] + s[1] * s[3] * s[4] - c[1] * c[2] * c[4]
    return (-M[0] * G * LC[0] * s[1] + M[1] * G * (LC[1] * b - D3 * s[1])
            + M[2] * G * (LC[2] * (s[5] * a + c[5] * b) + D5 * b - D3 * s[1]))


def naive_call(q: np.ndarray, h: float = 1e-7):
    p = naive_end_point(q)
    u = naive_u(q)
    jac = np.empty((3, 6))
    grav = np.empty(6)
    for i in range(6):
        dq = q.copy()
        dq[i] += h
        jac[:, i] = (naive_end_point(dq) - p) / h
        grav[i] = (naive_u(dq) - u) / h
    return p, jac, grav


def suite_call(robot, q: np.ndarray):
    return robot.end_point(q), robot.end_point_jacobian(q), robot.gravity_torque(q)


def _time(fn, qs) -> np.ndarray:
    out = np.empty(len(qs))
    for k, q in enumerate(qs):
        t0 = time.perf_counter_ns()
        fn(q)
        out[k] = (time.perf_counter_ns() - t0) / 1e3
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=3000)
    args, _ = parser.parse_known_args()     # run_all.py passes the same extras to every bench
    robot = load_robot('industrial6')
    rng = np.random.default_rng(0)
    qs = rng.uniform(robot.lower, robot.upper, size=(args.calls, 6))
    worst = np.zeros(3)
    for q in qs[:200]:
        for k, (a, b) in enumerate(zip(suite_call(robot, q), naive_call(q))):
            worst[k] = max(worst[k], float(np.max(np.abs(a - b))))
    # warm up both, then interleave blocks so machine stalls hit both alike
    _time(lambda q: suite_call(robot, q), qs[:200])
    _time(naive_call, qs[:200])
    suite, naive = [], []
    for block in np.array_split(qs, 10):
        suite.append(_time(lambda q: suite_call(robot, q), block))
        naive.append(_time(naive_call, block))
    suite, naive = np.concatenate(suite), np.concatenate(naive)
    print(f'industrial6 end_point + end_point_jacobian + gravity_torque, {args.calls} calls, '
          'a new q each call')
    print(f'  suite (pinocchio)       median {np.median(suite):8.1f} us   '
          f'p99 {np.percentile(suite, 99):8.1f} us')
    print(f'  naive numpy + finite d. median {np.median(naive):8.1f} us   '
          f'p99 {np.percentile(naive, 99):8.1f} us')
    print(f'  ratio naive / suite     median {np.median(naive) / np.median(suite):8.1f} x    '
          f'p99 {np.percentile(naive, 99) / np.percentile(suite, 99):8.1f} x')
    print(f'  max |difference|: end point {worst[0]:.1e} m, Jacobian {worst[1]:.1e} m/rad '
          f'(finite-difference error), gravity torque {worst[2]:.1e} N m')

    cable_section(args.calls)


def naive_cable_jacobian(robot, q: np.ndarray, h: float = 1e-7) -> np.ndarray:
    """-(d lengths / dq)^T by forward finite differences of cable_lengths."""
    base = robot.cable_lengths(q)
    jac = np.empty((robot.nq, len(base)))
    for i in range(robot.nq):
        dq = q.copy()
        dq[i] += h
        jac[i] = -(robot.cable_lengths(dq) - base) / h
    return jac


def cable_section(calls: int) -> None:
    """cable4: cable_lengths + analytic cable_jacobian vs lengths + finite differences, and the
    one-pass CableKinematics the sim uses."""
    robot = load_robot('cable4')
    rng = np.random.default_rng(1)
    qs = rng.uniform(robot.lower, robot.upper, size=(calls, robot.nq))
    worst = max(float(np.max(np.abs(robot.cable_jacobian(q) - naive_cable_jacobian(robot, q))))
                for q in qs[:100])
    kin = CableKinematics(robot.model, robot.cable_geometry)
    one_pass_diff = max(float(np.max(np.abs(kin.lengths_and_jacobian(q)[1]
                                            - robot.cable_jacobian(q)))) for q in qs[:100])
    suite, one_pass = np.empty(len(qs)), np.empty(len(qs))
    for k, q in enumerate(qs):           # interleaved, so both see the same machine
        suite[k] = _time(lambda q: (robot.cable_lengths(q), robot.cable_jacobian(q)), [q])[0]
        one_pass[k] = _time(kin.lengths_and_jacobian, [q])[0]
    naive = _time(lambda q: (robot.cable_lengths(q), naive_cable_jacobian(robot, q)), qs)
    print(f'cable4 cable_lengths + cable_jacobian, {calls} calls, a new q each call')
    print(f'  suite (analytic)        median {np.median(suite):8.1f} us   '
          f'p99 {np.percentile(suite, 99):8.1f} us')
    print(f'  one pass (CableKinematics, the sim) median {np.median(one_pass):6.1f} us   '
          f'p99 {np.percentile(one_pass, 99):8.1f} us; ratio suite / one pass '
          f'{np.median(suite) / np.median(one_pass):.1f} x, max |difference| '
          f'{one_pass_diff:.1e} m/rad')
    print(f'  finite differences      median {np.median(naive):8.1f} us   '
          f'p99 {np.percentile(naive, 99):8.1f} us')
    print(f'  ratio fd / suite        median {np.median(naive) / np.median(suite):8.1f} x')
    print(f'  max |difference| {worst:.1e} m/rad (finite-difference error)')


if __name__ == '__main__':
    main()
