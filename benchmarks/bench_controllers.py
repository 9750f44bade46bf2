"""One step of each joint-control law, pinocchio-backed vs numpy-only dynamics, same run.

For `rehab4` and `industrial6`: the suite's law objects (exo_controller: Vsdh with the
constraint-force lambda, PdGravity, ComputedTorque, PositionStream, and the whole
JointControlLoop cycle) against the same law written with a naive numpy-only model: the
URDF parsed with xml.etree, a textbook recursive Newton-Euler in world coordinates, the mass
matrix by n RNEA calls, the end-point Jacobian and its drift by finite differences of the
forward kinematics. Prints median and p99 per call [us] and the ratio naive / suite, and
checks that both give the same torque (max difference).

Usage: python benchmarks/bench_controllers.py [--calls 2000]
"""
from __future__ import annotations

import argparse
import time
import xml.etree.ElementTree as ET

import numpy as np
from exo_description import load_robot

from exo_controller import (ComputedTorque, JointControlLoop, LoopParams, PdGravity,
                            PositionStream, StateInput, TrajectoryInput, Vsdh,
                            JointTrajectoryReference)


# --- naive numpy model ---------------------------------------------------------------------

def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _axis_angle(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


class NumpyArm:
    """Serial chain from the URDF root to `end_link`, numpy only (the naive reference)."""

    def __init__(self, urdf_xml: str, gravity, end_link: str = 'end_point') -> None:
        root = ET.fromstring(urdf_xml)
        links = {}
        for link in root.findall('link'):
            inertial = link.find('inertial')
            if inertial is None:
                links[link.get('name')] = (0.0, np.zeros(3), np.zeros((3, 3)))
                continue
            org = inertial.find('origin')
            attrs = org.attrib if org is not None else {}
            xyz = np.array([float(x) for x in attrs.get('xyz', '0 0 0').split()])
            rpy = [float(x) for x in attrs.get('rpy', '0 0 0').split()]
            m = float(inertial.find('mass').get('value'))
            i = inertial.find('inertia')
            g = {k: float(i.get(k, 0.0)) for k in ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')}
            inertia = np.array([[g['ixx'], g['ixy'], g['ixz']], [g['ixy'], g['iyy'], g['iyz']],
                                [g['ixz'], g['iyz'], g['izz']]])
            r = _rpy(*rpy)
            links[link.get('name')] = (m, xyz, r @ inertia @ r.T)
        by_child = {j.find('child').get('link'): j for j in root.findall('joint')}
        chain = []
        name = end_link
        while name in by_child:
            j = by_child[name]
            chain.append(j)
            name = j.find('parent').get('link')
        chain.reverse()
        self.bodies = []     # (offset in parent, R offset, axis or None, mass, com, inertia)
        for j in chain:
            org = j.find('origin')
            xyz = np.array([float(x) for x in org.get('xyz', '0 0 0').split()])
            rpy = [float(x) for x in org.get('rpy', '0 0 0').split()]
            axis = None
            if j.get('type') in ('revolute', 'continuous'):
                axis = np.array([float(x) for x in j.find('axis').get('xyz').split()])
                axis = axis / np.linalg.norm(axis)
            m, com, inertia = links[j.find('child').get('link')]
            self.bodies.append((xyz, _rpy(*rpy), axis, m, com, inertia))
        self.nq = sum(b[2] is not None for b in self.bodies)
        self.gravity = np.asarray(gravity, dtype=float)

    def _forward(self, q):
        """World rotation, origin and joint index of every body."""
        r, p, out, k = np.eye(3), np.zeros(3), [], 0
        for xyz, r_off, axis, *_ in self.bodies:
            p = p + r @ xyz
            r = r @ r_off
            if axis is not None:
                r = r @ _axis_angle(axis, q[k])
                out.append((r, p, r @ axis, k))
                k += 1
            else:
                out.append((r, p, None, None))
        return out

    def end_point(self, q):
        return self._forward(q)[-1][1]

    def jacobian(self, q, eps=1e-7):
        q = np.asarray(q, dtype=float)
        cols = []
        for i in range(self.nq):
            dq = np.zeros(self.nq)
            dq[i] = eps
            cols.append((self.end_point(q + dq) - self.end_point(q - dq)) / (2 * eps))
        return np.array(cols).T

    def rnea(self, q, v, a, gravity=True):
        frames = self._forward(q)
        w = np.zeros(3)
        dw = np.zeros(3)
        acc = -self.gravity if gravity else np.zeros(3)
        p_prev = np.zeros(3)
        forces = []
        for (r, p, z, k), (_, _, _, m, com, inertia) in zip(frames, self.bodies):
            d = p - p_prev
            acc = acc + np.cross(dw, d) + np.cross(w, np.cross(w, d))
            if z is not None:
                dw = dw + z * a[k] + np.cross(w, z * v[k])
                w = w + z * v[k]
            c = r @ com
            a_c = acc + np.cross(dw, c) + np.cross(w, np.cross(w, c))
            i_w = r @ inertia @ r.T
            forces.append((p, c, m * a_c, i_w @ dw + np.cross(w, i_w @ w), z, k))
            p_prev = p
        tau = np.zeros(self.nq)
        f_next, n_next, p_next = np.zeros(3), np.zeros(3), None
        for p, c, f, n, z, k in reversed(forces):
            lever = np.cross(p_next - p, f_next) if p_next is not None else 0.0
            n_tot = n + np.cross(c, f) + n_next + lever
            f_tot = f + f_next
            if z is not None:
                tau[k] = z @ n_tot
            f_next, n_next, p_next = f_tot, n_tot, p
        return tau

    def gravity_torque(self, q):
        return self.rnea(q, np.zeros(self.nq), np.zeros(self.nq))

    def mass_matrix(self, q):
        z = np.zeros(self.nq)
        return np.array([self.rnea(q, z, e, gravity=False) for e in np.eye(self.nq)]).T

    def nonlinear_effects(self, q, v):
        return self.rnea(q, v, np.zeros(self.nq))


def naive_vsdh(arm, q, v, x_d, normal, c, k, omega=30.0, zeta=1.0, eps=1e-6):
    jac = arm.jacobian(q)
    x = arm.end_point(q)
    tau0 = -c * v - jac.T @ (k * (x - x_d)) + arm.gravity_torque(q)
    j_phi = normal @ jac
    drift = normal @ ((arm.jacobian(q + eps * v) - arm.jacobian(q - eps * v)) / (2 * eps) @ v)
    mass = arm.mass_matrix(q)
    h = arm.nonlinear_effects(q, v)
    minv = np.linalg.inv(mass)
    lam = ((j_phi @ minv @ (tau0 - h) + drift + 2 * zeta * omega * (j_phi @ v)
            + omega ** 2 * (normal @ x)) / (j_phi @ minv @ j_phi))
    return tau0 - lam * j_phi


def naive_pd(arm, q, v, q_d, v_d, kp, kd):
    return kp * (q_d - q) + kd * (v_d - v) + arm.gravity_torque(q)


def naive_ct(arm, q, v, q_d, v_d, a_d, kp, kd):
    a_cmd = a_d - kd * (v - v_d) - kp * (q - q_d)
    return arm.mass_matrix(q) @ a_cmd + arm.nonlinear_effects(q, v)


def naive_position(lower, upper, vlim, q_d, v_d):
    return np.clip(q_d, lower, upper), np.clip(v_d, -vlim, vlim)


# --- timing -------------------------------------------------------------------------------

def timed(fn, calls: int):
    for _ in range(20):
        fn()
    times = np.empty(calls)
    for i in range(calls):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return float(np.median(times)) * 1e6, float(np.percentile(times, 99)) * 1e6


def bench_robot(name: str, calls: int) -> list:
    robot = load_robot(name)
    arm = NumpyArm(robot.urdf_xml, robot.gravity)
    n = robot.nq
    rng = np.random.default_rng(1)
    q = robot.lower + (robot.upper - robot.lower) * rng.uniform(0.3, 0.7, n)
    v = rng.uniform(-0.5, 0.5, n)
    q_d, v_d, a_d = q + 0.05, v * 0.5, rng.uniform(-1, 1, n)
    x0 = robot.end_point(q)
    x_d = robot.end_point(robot.lower + (robot.upper - robot.lower) * 0.45)
    normal = np.cross(x0, x_d)
    c, k = np.full(n, 4.0), np.full(3, 400.0)
    kp, kd = np.full(n, 100.0), np.full(n, 20.0)

    vsdh = Vsdh(robot, c, k, 'constraint')
    vsdh.set_goal(x_d, p_start=x0)
    pd = PdGravity(robot, kp, kd)
    ct = ComputedTorque(robot, kp, kd)
    stream = PositionStream(robot, 0.0)
    loop = JointControlLoop(robot, LoopParams(law='computed_torque', ct_kp=tuple(kp),
                                              ct_kd=tuple(kd), htf_steps=10,
                                              command_timeout_s=1e9))
    traj = JointTrajectoryReference([0.0, 1e6], np.array([q, q_d]), np.zeros((2, n)))
    loop.step(0.0, StateInput(q, v, 0.0), TrajectoryInput(traj, 0.0, 0.0))
    clock = [0.0]

    def loop_step():
        clock[0] += 1e-3
        loop.set_state(StateInput(q, v, clock[0]))
        return loop.step(clock[0])

    def naive_loop():
        clock[0] += 1e-3
        s = traj.sample(clock[0])
        tau = naive_ct(arm, q, v, s.q, s.v, s.a, kp, kd)
        return np.clip(tau, -robot.effort_limit, robot.effort_limit)

    cases = [
        ('vsdh (constraint)', lambda: vsdh.step(0.0, q, v),
         lambda: naive_vsdh(arm, q, v, x_d, normal, c, k)),
        ('pd_gravity', lambda: pd.step(0.0, q, v, q_d, v_d),
         lambda: naive_pd(arm, q, v, q_d, v_d, kp, kd)),
        ('computed_torque', lambda: ct.step(0.0, q, v, q_d, v_d, a_d),
         lambda: naive_ct(arm, q, v, q_d, v_d, a_d, kp, kd)),
        ('position', lambda: stream.command(q_d, v_d).position,
         lambda: naive_position(robot.lower, robot.upper, robot.velocity_limit, q_d, v_d)[0]),
        ('loop cycle (ct+clamp+htf)', loop_step, naive_loop),
    ]
    rows = []
    for label, suite_fn, naive_fn in cases:
        if label.startswith('loop'):
            diff = float('nan')
        else:
            diff = float(np.max(np.abs(np.asarray(suite_fn()) - np.asarray(naive_fn()))))
        med, p99 = timed(suite_fn, calls)
        nmed, np99 = timed(naive_fn, calls)
        rows.append((name, label, med, p99, nmed, np99, nmed / med, diff))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=2000)
    args, _ = parser.parse_known_args()     # run_all.py passes the same extras to every bench
    print(f'{"robot":12s} {"law":26s} {"suite med/p99 [us]":>20s} {"numpy med/p99 [us]":>20s} '
          f'{"ratio":>7s} {"max |dtau|":>11s}')
    for name in ('rehab4', 'industrial6'):
        for robot, label, med, p99, nmed, np99, ratio, diff in bench_robot(name, args.calls):
            print(f'{robot:12s} {label:26s} {med:9.1f} / {p99:8.1f} {nmed:9.1f} / {np99:8.1f} '
                  f'{ratio:7.2f} {diff:11.2e}')


if __name__ == '__main__':
    main()
