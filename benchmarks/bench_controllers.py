"""One step of each joint-control law, pinocchio-backed vs a straightforward numpy model, same run.

For `rehab4` and `industrial6`: the suite's law objects (exo_controller: Vsdh with the
constraint-force lambda, PdGravity, ComputedTorque, PositionStream, and the whole
JointControlLoop cycle) against the same law written with a numpy-only model a user would
write from a textbook: the URDF parsed with xml.etree, one forward pass per call giving every
joint axis and origin, the analytic geometric Jacobian (z_i x (p - o_i)) and its drift
Jdot v, the mass matrix from the link Jacobians (sum m Jv^T Jv + Jw^T I Jw), gravity from the
same Jacobians and the velocity terms by recursive Newton-Euler (no finite differences).
Prints median and p99 per call [us], the ratio numpy / suite, the target and PASS/FAIL, and
checks that both give the same torque (max difference).

Target: every model-based law (vsdh, pd_gravity, computed_torque, the loop cycle) at least
as fast as the numpy model (ratio >= 1) and at most 200 us median (a fifth of a 1 kHz period);
position streaming (no model) at most 200 us median.

Second table, the loop's cost over its law (issue 15): rehab4 with its default configuration
(config/joint_controller_rehab4.yaml: 200 Hz, delay compensation on) for computed_torque, vsdh
and pd_gravity: one `JointControlLoop.step` (state input, prediction, timing window, law, clamp,
HTF, diagnostics) against the loop's own law object alone on the same states, timed
alternately; a state 3 ms old each cycle, a 5 ms command delay. Issue 15 sets the target:
"JointControlLoop's per-cycle overhead (status strings, dict building, HTF, clamps) at most
1.5x the law's own time; build diagnostics strings only when they are published", so it
applies to the overhead/law column, (loop - law) / law of the medians, not to loop/law (both
are printed); the overhead is also printed in microseconds, since a cheaper law raises the
ratio for the same loop.

Usage: python benchmarks/bench_controllers.py [--calls 300] [--soak]   (--soak: 3000 calls)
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
from exo_controller.joint_control import GoalInput, load_loop_params


# --- naive numpy model ---------------------------------------------------------------------

def _cross(a, b):
    """a x b over the last axis (np.cross's argument handling costs more than the product)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2]
    b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a2 * b3 - a3 * b2, a3 * b1 - a1 * b3, a1 * b2 - a2 * b1], axis=-1)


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
        self._kin_key, self._kin = None, None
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

    def _kinematics(self, q):
        """Joint axes z (n, 3) and origins o (n, 3), per body its joint count, COM and rotation;
        one forward pass per configuration (kept until q changes, as a controller tick would)."""
        key = np.asarray(q, dtype=float).tobytes()
        if self._kin_key != key:
            self._kin_key, self._kin = key, self._kinematics_at(q)
        return self._kin

    def _kinematics_at(self, q):
        frames = self._forward(q)
        axes, origins, bodies = [], [], []
        for (r, p, z, k), (_, _, _, m, com, inertia) in zip(frames, self.bodies):
            if z is not None:
                axes.append(z)
                origins.append(p)
            bodies.append((len(axes), p + r @ com, r, m, inertia))
        return np.array(axes), np.array(origins), bodies, frames[-1][1]

    def end_point(self, q):
        return self._kinematics(q)[3]

    def jacobian(self, q):
        """Analytic geometric Jacobian of the end point: column i = z_i x (p - o_i)."""
        z, o, _, p = self._kinematics(q)
        return _cross(z, p - o).T

    def jacobian_drift(self, q, v):
        """Jdot v of the end point: sum_i v_i [(w_(i-1) x z_i) x (p - o_i) + z_i x (pdot - odot_i)]."""
        z, o, _, p = self._kinematics(q)
        w = np.cumsum(z * v[:, None], axis=0)                 # angular velocity after joint i
        w_before = np.vstack([np.zeros(3), w[:-1]])
        jac = _cross(z, p - o)
        p_dot = jac.T @ v
        o_dot = np.array([_cross(z[:i], o[i] - o[:i]).T @ v[:i] for i in range(len(z))])
        cols = _cross(_cross(w_before, z), p - o) + _cross(z, p_dot - o_dot)
        return cols.T @ v

    def _link_jacobians(self, q):
        z, o, bodies, _ = self._kinematics(q)
        out = []
        for count, c, r, m, inertia in bodies:
            jv = np.zeros((3, self.nq))
            jw = np.zeros((3, self.nq))
            jv[:, :count] = _cross(z[:count], c - o[:count]).T
            jw[:, :count] = z[:count].T
            out.append((m, jv, jw, r @ inertia @ r.T))
        return out

    def mass_matrix(self, q):
        """M = sum over links of m Jv^T Jv + Jw^T I_world Jw."""
        mass = np.zeros((self.nq, self.nq))
        for m, jv, jw, i_w in self._link_jacobians(q):
            mass += m * jv.T @ jv + jw.T @ i_w @ jw
        return mass

    def gravity_torque(self, q):
        """g(q) = -sum over links of m Jv^T gravity."""
        return -sum(m * jv.T @ self.gravity for m, jv, _, _ in self._link_jacobians(q))

    def rnea(self, q, v, a, gravity=True):
        frames = self._forward(q)
        w = np.zeros(3)
        dw = np.zeros(3)
        acc = -self.gravity if gravity else np.zeros(3)
        p_prev = np.zeros(3)
        forces = []
        for (r, p, z, k), (_, _, _, m, com, inertia) in zip(frames, self.bodies):
            d = p - p_prev
            acc = acc + _cross(dw, d) + _cross(w, _cross(w, d))
            if z is not None:
                dw = dw + z * a[k] + _cross(w, z * v[k])
                w = w + z * v[k]
            c = r @ com
            a_c = acc + _cross(dw, c) + _cross(w, _cross(w, c))
            i_w = r @ inertia @ r.T
            forces.append((p, c, m * a_c, i_w @ dw + _cross(w, i_w @ w), z, k))
            p_prev = p
        tau = np.zeros(self.nq)
        f_next, n_next, p_next = np.zeros(3), np.zeros(3), None
        for p, c, f, n, z, k in reversed(forces):
            lever = _cross(p_next - p, f_next) if p_next is not None else 0.0
            n_tot = n + _cross(c, f) + n_next + lever
            f_tot = f + f_next
            if z is not None:
                tau[k] = z @ n_tot
            f_next, n_next, p_next = f_tot, n_tot, p
        return tau

    def nonlinear_effects(self, q, v):
        return self.rnea(q, v, np.zeros(self.nq))


def naive_vsdh(arm, q, v, x_d, normal, c, k, omega=30.0, zeta=1.0):
    jac = arm.jacobian(q)
    x = arm.end_point(q)
    tau0 = -c * v - jac.T @ (k * (x - x_d)) + arm.gravity_torque(q)
    j_phi = normal @ jac
    drift = normal @ arm.jacobian_drift(q, v)
    h = arm.nonlinear_effects(q, v)
    minv_j = np.linalg.solve(arm.mass_matrix(q), j_phi)
    lam = ((minv_j @ (tau0 - h) + drift + 2 * zeta * omega * (j_phi @ v)
            + omega ** 2 * (normal @ x)) / (j_phi @ minv_j))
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
    normal = _cross(x0, x_d)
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


TARGET_US = 200.0       # median per call: a fifth of a 1 kHz period


def verdict(label: str, med_us: float, ratio: float) -> tuple:
    """(target text, PASS/FAIL) of one row; see the module docstring."""
    if label == 'position':
        return f'<= {TARGET_US:.0f} us', 'PASS' if med_us <= TARGET_US else 'FAIL'
    ok = med_us <= TARGET_US and ratio >= 1.0
    return f'<= {TARGET_US:.0f} us, >= 1x', 'PASS' if ok else 'FAIL'


OVERHEAD_TARGET = 1.5   # (loop step - law) / law, medians


def bench_loop_overhead(law: str, calls: int, delay_compensation: bool = True) -> tuple:
    """(law median, loop median, law p99, loop p99) [us] for rehab4's default loop with `law`
    (and, to split the overhead, without its delay compensation)."""
    robot = load_robot('rehab4')
    n = robot.nq
    params = load_loop_params('rehab4', law=law, delay_compensation=delay_compensation)
    loop = JointControlLoop(robot, params)
    # the law alone is timed on a twin loop's law object: stepping the loop's own would
    # advance its state (computed torque's integral, VSDH's filters) twice per cycle
    twin = JointControlLoop(robot, params)
    loop.set_command_delay(0.005)
    q0 = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    period = 1.0 / loop.params.rate_hz
    total = calls + 20
    qs = [q0 + 0.05 * np.sin(0.01 * i + np.arange(n)) for i in range(total)]
    vs = [0.3 * np.cos(0.01 * i + np.arange(n)) for i in range(total)]
    if law == 'vsdh':
        for each in (loop, twin):
            each.set_reference(GoalInput(np.array([0.4989, 0.0887, -0.3229]), 0.0))
        law_step = lambda i: twin.vsdh.step(i * period, qs[i], vs[i])       # noqa: E731
    else:
        q1 = q0 + 0.3
        times = np.linspace(0.0, 10.0, 101)
        s = 0.5 - 0.5 * np.cos(np.pi * times / 10.0)
        ds = 0.5 * np.pi / 10.0 * np.sin(np.pi * times / 10.0)
        traj = JointTrajectoryReference(times, q0 + np.outer(s, q1 - q0),
                                        np.outer(ds, q1 - q0), None, robot.joint_names)
        for each in (loop, twin):
            each.set_reference(TrajectoryInput(traj, 0.0, 0.0))

        def law_step(i):
            smp = traj.sample(i * period)
            return twin.tracker.step(i * period, qs[i], vs[i], smp.q, smp.v, smp.a)

    def loop_step(i):
        t = i * period
        return loop.step(t, StateInput(qs[i], vs[i], t, robot.joint_names, stamp_s=t - 0.003))

    # the twin's law set up as the loop's first cycle sets up its own (VSDH's plane)
    twin.step(0.0, StateInput(qs[0], vs[0], 0.0, robot.joint_names, stamp_s=-0.003))

    t_law, t_loop = np.empty(total), np.empty(total)
    for i in range(total):
        t0 = time.perf_counter()
        loop_step(i)
        t1 = time.perf_counter()
        law_step(i)
        t_loop[i], t_law[i] = t1 - t0, time.perf_counter() - t1
    t_law, t_loop = 1e6 * t_law[20:], 1e6 * t_loop[20:]
    return (float(np.median(t_law)), float(np.median(t_loop)), float(np.percentile(t_law, 99)),
            float(np.percentile(t_loop, 99)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=None, help='calls per path (default 300)')
    parser.add_argument('--soak', action='store_true', help='3000 calls per path')
    args, _ = parser.parse_known_args()     # run_all.py passes the same extras to every bench
    calls = args.calls or (3000 if args.soak else 300)
    print(f'bench_controllers: {calls} calls per path, median / p99 per call [us]')
    print(f'{"robot":12s} {"law":26s} {"suite med/p99 [us]":>20s} {"numpy med/p99 [us]":>20s} '
          f'{"ratio":>7s} {"max |dtau|":>11s}  {"target":>18s}')
    failed = 0
    for name in ('rehab4', 'industrial6'):
        for robot, label, med, p99, nmed, np99, ratio, diff in bench_robot(name, calls):
            target, result = verdict(label, med, ratio)
            failed += result == 'FAIL'
            print(f'{robot:12s} {label:26s} {med:9.1f} / {p99:8.1f} {nmed:9.1f} / {np99:8.1f} '
                  f'{ratio:7.2f} {diff:11.2e}  {target:>18s} {result}')
    print(f'\nloop cost over its law: rehab4 default config (200 Hz, delay compensation on), '
          f'{calls} alternating calls, median / p99 [us]; the target applies to overhead/law = '
          f'(loop - law) / law')
    print(f'{"law":16s} {"law alone":>18s} {"loop step":>18s} {"loop/law":>9s} '
          f'{"overhead/law":>13s}  target{"":16s}{"overhead [us]":>14s}')
    for law in ('computed_torque', 'vsdh', 'pd_gravity'):
        law_med, loop_med, law_p99, loop_p99 = bench_loop_overhead(law, calls)
        over = (loop_med - law_med) / law_med
        result = 'PASS' if over <= OVERHEAD_TARGET else 'FAIL'
        failed += result == 'FAIL'
        print(f'{law:16s} {law_med:8.1f} / {law_p99:7.1f} {loop_med:8.1f} / {loop_p99:7.1f} '
              f'{loop_med / law_med:8.2f}x {over:12.2f}x  <= {OVERHEAD_TARGET}x {result:4s}'
              f'{loop_med - law_med:16.1f}')
    print('the same loop without its delay compensation (the state predictor: Euler steps over '
          'state age + command delay, the model terms once per 10 ms), to split the overhead; '
          'no target')
    for law in ('computed_torque', 'vsdh', 'pd_gravity'):
        law_med, loop_med, law_p99, loop_p99 = bench_loop_overhead(law, calls, False)
        print(f'{law:16s} {law_med:8.1f} / {law_p99:7.1f} {loop_med:8.1f} / {loop_p99:7.1f} '
              f'{loop_med / law_med:8.2f}x {(loop_med - law_med) / law_med:12.2f}x  '
              f'{"(bookkeeping only)":22s}{loop_med - law_med:10.1f}')
    print(f'bench_controllers: {failed} row(s) FAIL their target')


if __name__ == '__main__':
    main()
