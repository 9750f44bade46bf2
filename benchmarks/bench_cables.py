"""Cable-tension allocation and static-workspace figures (issues 5 and 15).

- `min_norm` (exact 2-D nullspace solver, `polygon_qp`, plain floats after one LAPACK SVD)
  for the 6 cables of cable4 against scipy `linprog` (HiGHS) feasibility LPs on the same
  instances, same run, and against the general path (OSQP set up once, update + solve, warm-started); `min_sum` against HiGHS
  solving the same LP over the tensions. Median, p99, ratio of medians (each solver runs over
  all instances back to back, one after the other); instances come along a smooth motion (the
  node's use: consecutive control ticks) and as independent random states (about 15 % of them
  infeasible: those end in the bounded least-squares fallback, timed on their own too).
  Targets: ratio HiGHS / min_norm and HiGHS / min_sum >= 20x, p99 < 100 us;
- cold set-up time of the allocator;
- feasibility margin LP (vertex enumeration) per state, single and batched, against HiGHS;
- the `safety` method (Eq. 13 by the certified 2-D solver, plus the reaction map) per state
  against the same through Clarabel's second-order-cone program (workspace kept and updated);
  target median <= 500 us;
- one static-workspace count over the default 4292-point MFUV grid (after IK).

Usage: python benchmarks/bench_cables.py [--soak]   (--soak: 4x the instances)
"""
from __future__ import annotations

import time

import numpy as np
from scipy.optimize import linprog


def _stats(samples_s) -> tuple:
    a = np.asarray(samples_s) * 1e6
    return float(np.median(a)), float(np.percentile(a, 99))


def _line(name: str, samples_s) -> tuple:
    med, p99 = _stats(samples_s)
    print(f'{name:<52s} median {med:9.1f} us   p99 {p99:9.1f} us   (n={len(samples_s)})')
    return med, p99


def _instances(robot, count: int, smooth: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    if smooth:
        q0 = robot.inverse_kinematics(np.array([-0.4731, -0.1698, 0.2536]))
        q1 = robot.inverse_kinematics(np.array([-0.4321, -0.2044, 0.3156]))
        s = np.linspace(0.0, 1.0, count)
        blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        qs = q0 + blend[:, None] * (q1 - q0)
        taus = [robot.gravity_torque(q) + rng.normal(scale=0.05, size=robot.nq) for q in qs]
    else:
        qs = rng.uniform(robot.lower, robot.upper, size=(count, robot.nq))
        taus = [robot.cable_jacobian(q) @ rng.uniform(robot.tension_min, robot.tension_max)
                + rng.normal(scale=0.55, size=robot.nq) for q in qs]
    return [(q, robot.cable_jacobian(q), tau) for q, tau in zip(qs, taus)]


def _verdict(ok: bool) -> str:
    return 'PASS' if ok else 'FAIL'


def _timed_solves(solver, inst):
    times, verdicts = [], []
    for _, jac, tau in inst:
        t0 = time.perf_counter()
        res = solver.solve(jac, tau)
        times.append(time.perf_counter() - t0)
        verdicts.append(res.feasible)
    return times, verdicts


def bench_min_norm_vs_highs(robot, count: int = 2000) -> None:
    from exo_controller.tension import TensionSolver
    n, m = robot.nq, len(robot.cable_names)
    lo, hi = robot.tension_min, robot.tension_max
    bounds = list(zip(lo, hi))
    for label, smooth in (('along a motion', True), ('independent random states', False)):
        inst = _instances(robot, count, smooth)
        solvers = {key: TensionSolver(n, m, lo, hi, method, exact_2d=exact)
                   for key, method, exact in (('min_norm', 'min_norm', True),
                                              ('osqp', 'min_norm', False),
                                              ('min_sum', 'min_sum', True))}
        for solver in solvers.values():         # warm-up
            _timed_solves(solver, inst[:50])
        t_qp, verdict_qp = _timed_solves(solvers['min_norm'], inst)
        t_osqp, _ = _timed_solves(solvers['osqp'], inst)
        t_sum, _ = _timed_solves(solvers['min_sum'], inst)
        t_lp, t_lp_sum, agree = [], [], 0
        for (_, jac, tau), v in zip(inst, verdict_qp):
            t0 = time.perf_counter()
            lp = linprog(np.zeros(m), A_eq=jac, b_eq=tau, bounds=bounds, method='highs')
            t_lp.append(time.perf_counter() - t0)
            agree += v == (lp.status == 0)
            t0 = time.perf_counter()
            linprog(np.ones(m), A_eq=jac, b_eq=tau, bounds=bounds, method='highs')
            t_lp_sum.append(time.perf_counter() - t0)
        feasible = [t for t, v in zip(t_qp, verdict_qp) if v]
        print(f'-- {label}: {count} instances, {sum(verdict_qp)} feasible, '
              f'verdicts agree with HiGHS on {agree}')
        qp = _line('min_norm, 2-D polygon (solve + checks)', t_qp)
        if len(feasible) < len(t_qp):
            _line('  the same, feasible instances only', feasible)
            _line('  the same, infeasible only (BVLS nearest)',
                  [t for t, v in zip(t_qp, verdict_qp) if not v])
        osqp_line = _line('min_norm, OSQP warm (exact_2d=False)', t_osqp)
        lp = _line('scipy linprog HiGHS feasibility LP (baseline)', t_lp)
        ratio = lp[0] / qp[0]
        print(f'{"ratio HiGHS / min_norm":<52s} median {ratio:9.1f} x     p99 {lp[1] / qp[1]:9.1f} x'
              f'   target >= 20x: {_verdict(ratio >= 20.0)}; p99 < 100 us: '
              f'{_verdict(qp[1] < 100.0)}')
        print(f'{"ratio OSQP warm / min_norm":<52s} median {osqp_line[0] / qp[0]:9.1f} x')
        ms = _line('min_sum, 2-D polygon vertices', t_sum)
        if len(feasible) < len(t_sum):
            _line('  the same, feasible instances only',
                  [t for t, v in zip(t_sum, verdict_qp) if v])
            _line('  the same, infeasible only (BVLS nearest)',
                  [t for t, v in zip(t_sum, verdict_qp) if not v])
        lps = _line('scipy linprog HiGHS min 1^T T (baseline)', t_lp_sum)
        print(f'{"ratio HiGHS / min_sum":<52s} median {lps[0] / ms[0]:9.1f} x     '
              f'target >= 20x: {_verdict(lps[0] / ms[0] >= 20.0)}; p99 < 100 us: '
              f'{_verdict(ms[1] < 100.0)}')


def bench_cold_setup(robot, repeats: int = 50) -> None:
    from exo_controller.tension import TensionAllocator
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        TensionAllocator(robot, 'min_norm')
        t.append(time.perf_counter() - t0)
    _line('cold set-up TensionAllocator(min_norm) (OSQP setup)', t)
    q = robot.inverse_kinematics(np.array([-0.4731, -0.1698, 0.2536]))
    tau = robot.gravity_torque(q)
    t = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        TensionAllocator(robot, 'min_norm').allocate(q, tau)
        t.append(time.perf_counter() - t0)
    _line('cold set-up + first allocation', t)


def bench_feasibility(robot, count: int = 400) -> None:
    from exo_controller.feasibility import max_margin, max_margin_batch
    inst = _instances(robot, count, smooth=False, seed=3)
    lo, hi = robot.tension_min, robot.tension_max
    t_single, t_lp = [], []
    m = len(lo)
    for _, jac, tau in inst:
        t0 = time.perf_counter()
        max_margin(jac, tau, lo, hi)
        t1 = time.perf_counter()
        c = np.zeros(m + 1)
        c[-1] = -1.0
        linprog(c, A_ub=np.block([[-np.eye(m), np.ones((m, 1))], [np.eye(m), np.ones((m, 1))]]),
                b_ub=np.concatenate([-lo, hi]), A_eq=np.hstack([jac, np.zeros((4, 1))]), b_eq=tau,
                bounds=[(None, None)] * (m + 1), method='highs')
        t_single.append(t1 - t0)
        t_lp.append(time.perf_counter() - t1)
    a = _line('margin LP, vertex enumeration, one state', t_single)
    b = _line('margin LP, scipy linprog HiGHS, one state', t_lp)
    jac = np.array([i[1] for i in inst])
    tau = np.array([i[2] for i in inst])
    t = []
    for _ in range(10):
        t0 = time.perf_counter()
        max_margin_batch(jac, tau, lo, hi)
        t.append((time.perf_counter() - t0) / count)
    c = _line(f'margin LP, vertex enumeration, batch of {count} (per state)', t)
    print(f'{"ratio HiGHS / vertex (single, batched)":<52s} median {b[0] / a[0]:9.1f} x  {b[0] / c[0]:9.1f} x')


def bench_safety(robot, count: int = 100) -> None:
    from exo_controller.tension import TensionAllocator
    alloc = TensionAllocator(robot, 'safety')
    socp = TensionAllocator(robot, 'safety', exact_2d=False)     # Clarabel, kept workspace
    q0 = robot.inverse_kinematics(np.array([-0.4731, -0.1698, 0.2536]))
    q1 = robot.inverse_kinematics(np.array([-0.4321, -0.2044, 0.3156]))
    zero = np.zeros(robot.nq)
    states = [(q, robot.gravity_torque(q)) for q in
              (q0 + s * (q1 - q0) for s in np.linspace(0.0, 1.0, count))]
    alloc.allocate(*states[0], zero, zero)
    socp.allocate(*states[0], zero, zero)
    fast, general = [], []
    for q, tau in states:                 # the 2-D solver, then Clarabel, alternating per state
        t0 = time.perf_counter()
        alloc.allocate(q, tau, zero, zero)
        fast.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        socp.allocate(q, tau, zero, zero)
        general.append(time.perf_counter() - t0)
    a = _line('safety (Eq. 13, certified 2-D solver + reaction map)', fast)
    b = _line('the same through Clarabel (exact_2d=False)', general)
    print(f'{"ratio Clarabel / 2-D solver":<52s} median {b[0] / a[0]:9.2f} x     '
          f'target median <= 500 us: {_verdict(a[0] <= 500.0)}')


def bench_static_workspace(robot) -> None:
    from exo_planner.static_workspace import StaticWorkspace
    t0 = time.perf_counter()
    ws = StaticWorkspace(robot)
    t1 = time.perf_counter()
    times = []
    for _ in range(5):
        t2 = time.perf_counter()
        count = ws.count()
        times.append(time.perf_counter() - t2)
    total = len(ws.points.points_m)
    print(f'static workspace: {count} of {total} feasible; IK + set-up {t1 - t0:.2f} s; '
          f'one count median {1e3 * np.median(times):.0f} ms '
          f'({1e6 * np.median(times) / total:.0f} us per point)')


def main() -> None:
    import argparse
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--soak', action='store_true', help='4x the instances')
    args, _ = parser.parse_known_args()     # run_all.py passes the same extras to every bench
    k = 4 if args.soak else 1
    from exo_description.model import load_robot
    robot = load_robot('cable4')
    print('== bench_cables: cable4, 6 cables, 4 joints')
    bench_min_norm_vs_highs(robot, 2000 * k)
    bench_cold_setup(robot)
    bench_feasibility(robot, 400 * k)
    bench_safety(robot, 100 * k)
    bench_static_workspace(robot)


if __name__ == '__main__':
    main()
