"""One SVD per allocate call (`feasibility.svd_2d`) and the skipped first solve after a
saturated call: the same bits as a fresh SVD per solve and as the allocate of before."""
from __future__ import annotations

import numpy as np
import pytest

from exo_controller.errors import ControllerInputError
from exo_controller.feasibility import nullspace_split_2d, svd_2d
from exo_controller.polygon_qp import feasible_tol
from exo_controller.scale_lp import ScaleLP2D
from exo_controller.tension import _SCALE_MARGIN, AllocationResult, TensionAllocator


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


def reference_allocate(alloc: TensionAllocator, q, tau) -> AllocationResult:
    """`TensionAllocator.allocate` as it was before the shared SVD and the skip: every solve,
    max_scale and certificate on its own (public calls, no `svd`)."""
    q, tau = np.array(q, dtype=float), np.array(tau, dtype=float)
    solver = alloc.solver
    jac = alloc.robot.cable_jacobian(q)
    result = alloc._solve(jac, q, tau, None, None, True)
    if result is not None and result.feasible:
        return result
    gravity = alloc.robot.gravity_torque(q)
    extra = tau - gravity
    s = solver.max_scale(jac, gravity, extra)
    if result is None and (s is None or not solver.surely_infeasible(jac, tau)):
        result = solver.nearest(jac, tau)
        if result.feasible:
            return result
    if s is None:
        return result
    scale = _SCALE_MARGIN * s
    scaled = alloc._solve(jac, q, gravity + scale * extra, None, None)
    if not scaled.feasible:
        return result if result is not None else solver.nearest(jac, tau)
    return AllocationResult(
        tensions_n=scaled.tensions_n, feasible=False,
        residual_nm=float(abs(jac @ scaled.tensions_n - tau).max()),
        margin_n=scaled.margin_n, method=scaled.method, solve_time_s=0.0,
        status=f'scaled to {scale:.3f} of the demand above gravity; {scaled.status}',
        scale=scale)


def assert_same(got: AllocationResult, ref: AllocationResult) -> None:
    np.testing.assert_array_equal(got.tensions_n, ref.tensions_n)
    assert (got.feasible, got.status, got.scale, got.residual_nm, got.margin_n) == (
        ref.feasible, ref.status, ref.scale, ref.residual_nm, ref.margin_n)
    assert np.isfinite(got.tensions_n).all()


def random_jacobian(rng, n: int, kind: str) -> np.ndarray:
    jac = rng.normal(scale=0.05, size=(n, n + 2))
    if kind == 'rank' and n > 1:
        jac[-1] = 2.0 * jac[0]                       # rank n - 1
    elif kind == 'zeros':
        jac[:, rng.integers(n + 2)] = 0.0            # a cable that moves no joint
        jac[rng.random((n, n + 2)) < 0.3] = 0.0      # structural zeros as on cable4
    elif kind == 'tiny':
        jac *= 1e-12
    return jac


def test_split_from_a_shared_svd_is_bit_identical_to_a_fresh_one(robot):
    rng = np.random.default_rng(70)
    checked = rank_deficient = 0
    for k in range(4000):
        if k % 4 == 0:
            jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        else:
            jac = random_jacobian(rng, int(rng.integers(1, 6)),
                                  ('plain', 'rank', 'zeros', 'tiny')[k % 4])
        svd = svd_2d(jac)
        fresh = nullspace_split_2d(jac, np.zeros(jac.shape[0]))
        assert (svd is None) == (fresh is None)
        if svd is None:
            rank_deficient += 1
            continue
        for tau in rng.normal(scale=3.0, size=(3, jac.shape[0])):
            assert nullspace_split_2d(jac, tau, svd) == nullspace_split_2d(jac, tau)
            checked += 1
        other = jac.copy()                            # another array: its own SVD is used
        other[0, 0] += 0.01
        assert nullspace_split_2d(other, tau, svd) == nullspace_split_2d(other, tau)
    assert checked >= 8000 and rank_deficient >= 500, (checked, rank_deficient)


def test_split_is_bit_identical_to_the_matmul_formula(robot):
    """`nullspace_split_2d` by `ndarray.dot` on `Svd2D.head` (vt[:n] in Fortran layout) gives
    the bits of the former (((tau @ U) / S) @ vt[:n]) and vt's last two rows."""
    rng = np.random.default_rng(72)
    checked = 0
    for k in range(3000):
        if k % 3 == 0:
            jac = robot.cable_jacobian(rng.uniform(robot.lower, robot.upper))
        else:
            jac = random_jacobian(rng, int(rng.integers(1, 6)), ('plain', 'zeros')[k % 2])
        svd = svd_2d(jac)
        if svd is None:
            continue
        n = jac.shape[0]
        assert svd.head.flags.f_contiguous
        np.testing.assert_array_equal(svd.head, svd.vt[:n])
        for tau in rng.normal(scale=3.0, size=(2, n)):
            t_bar, n0, n1 = nullspace_split_2d(jac, tau, svd)
            assert t_bar == (((tau @ svd.u) / svd.sv) @ svd.vt[:n]).tolist()
            assert (n0, n1) == (svd.vt[n].tolist(), svd.vt[n + 1].tolist())
            checked += 1
    assert checked >= 5000, checked


def test_scale_lp_from_a_shared_svd_is_bit_identical_to_a_fresh_one(robot):
    rng = np.random.default_rng(71)
    lo, hi = robot.tension_min, robot.tension_max
    lp = ScaleLP2D(lo, hi, feasible_tol(hi))
    kinds = set()
    for _ in range(2000):
        q = rng.uniform(robot.lower, robot.upper)
        jac = robot.cable_jacobian(q)
        pair = np.array([robot.gravity_torque(q), rng.normal(scale=3.0, size=robot.nq)])
        svd = svd_2d(jac)
        a, b = lp.solve(jac, pair, svd), lp.solve(jac, pair)
        assert (a is None) == (b is None)
        if a is None:
            continue
        assert (a.scale, a.binding) == (b.scale, b.binding)
        if a.multipliers_nm is None:
            assert b.multipliers_nm is None
        else:
            np.testing.assert_array_equal(a.multipliers_nm, b.multipliers_nm)
        kinds.add('none' if a.scale is None else 'full' if a.scale == 1.0 else 'partial')
    assert kinds == {'none', 'full', 'partial'}, kinds


def motion_states(rng, robot, count: int, gain: float):
    """Smooth random motions: q along a sine sweep, tau = gravity + a slowly turning demand of
    size ~gain, with now and then a torque a hair beyond / inside the admissible boundary."""
    phase = rng.uniform(0.0, 2 * np.pi, size=(3, robot.nq))
    for k in range(count):
        t = 0.01 * k
        q = robot.lower + (robot.upper - robot.lower) * (0.5 + 0.45 * np.sin(t * 0.7 + phase[0]))
        extra = gain * np.sin(t * 1.3 + phase[1]) * (1.0 + 0.5 * np.sin(t * 0.3 + phase[2]))
        yield q, robot.gravity_torque(q) + extra


@pytest.mark.parametrize('method, count', [('min_norm', 4000), ('min_sum', 1000),
                                           ('safety', 300)])
def test_allocate_gives_the_old_results_along_saturating_motions(robot, method, count):
    rng = np.random.default_rng(72)
    new, old = TensionAllocator(robot, method), TensionAllocator(robot, method)
    skipped = [0]
    if method == 'min_norm':
        real = new.solver._polygon_surely_empty

        def counting(jac, tau):
            out = real(jac, tau)
            skipped[0] += out
            return out
        new.solver._polygon_surely_empty = counting
    scaled = feasible = edges = 0
    lo, hi = robot.tension_min, robot.tension_max
    for gain in (1.0, 4.0):
        for q, tau in motion_states(rng, robot, count // 2, gain):
            a, b = new.allocate(q, tau), reference_allocate(old, q, tau)
            assert_same(a, b)
            scaled += a.scale < 1.0
            feasible += a.feasible
            if a.scale < 1.0 and rng.random() < 0.2:
                # right at the saturation boundary, each just after a saturated call at q (whose
                # multipliers are then this state's, the tightest certificate)
                jac, g = robot.cable_jacobian(q), robot.gravity_torque(q)
                s = new.solver.max_scale(jac, g, tau - g)
                for beyond in (-1e-6, 0.0, 1e-12, 1e-10, 1e-9, 1e-7, 1e-4):
                    assert_same(new.allocate(q, tau), reference_allocate(old, q, tau))
                    edge = g + (s + beyond) * (tau - g)
                    assert_same(new.allocate(q, edge), reference_allocate(old, q, edge))
                    edges += 1
    assert scaled >= count // 10 and feasible >= count // 10 and edges >= count // 20, (
        scaled, feasible, edges)
    if method == 'min_norm':
        assert skipped[0] >= count // 10, skipped
    assert np.all(lo <= a.tensions_n) and np.all(a.tensions_n <= hi)


class _FakeRobot:
    """A cable-driven 'robot' whose Jacobian is random, now and then rank deficient or with a
    cable that moves nothing, to reach the degenerate paths through allocate."""

    is_cable_driven = True
    name = 'fake'

    def __init__(self, n: int, seed: int) -> None:
        self.nq = n
        self.cable_names = [f'c{i}' for i in range(n + 2)]
        self.tension_min, self.tension_max = np.full(n + 2, 2.0), np.full(n + 2, 60.0)
        self._seed = seed

    def cable_jacobian(self, q):
        rng = np.random.default_rng([self._seed, int(abs(q[0]) * 1e6) % 1000])
        kind = ('plain', 'plain', 'rank', 'zeros')[int(abs(q[0]) * 1e6) % 4]
        return random_jacobian(rng, self.nq, kind) * 10.0

    def gravity_torque(self, q):
        return 0.5 * np.sin(q)


@pytest.mark.parametrize('n', [1, 2, 4])
def test_allocate_gives_the_old_results_on_degenerate_jacobians(n):
    rng = np.random.default_rng(73 + n)
    robot = _FakeRobot(n, 5)
    new, old = TensionAllocator(robot, 'min_norm'), TensionAllocator(robot, 'min_norm')
    statuses = set()
    for k in range(1500):
        q = rng.uniform(-1.0, 1.0, size=n)
        tau = robot.gravity_torque(q) + rng.normal(scale=(0.2, 3.0, 30.0)[k % 3], size=n)
        a, b = new.allocate(q, tau), reference_allocate(old, q, tau)
        assert_same(a, b)
        statuses.add(a.status.split(' ')[0])
    assert len(statuses) >= 3, statuses


def test_bad_input_still_names_the_field(robot):
    alloc = TensionAllocator(robot, 'min_norm')
    q = np.zeros(robot.nq)
    alloc.allocate(q, robot.gravity_torque(q) + 50.0)        # a saturated call first
    with pytest.raises(ControllerInputError, match='tau'):
        alloc.allocate(q, [np.nan] * robot.nq)
    with pytest.raises(ControllerInputError, match='q'):
        alloc.allocate([np.inf] * robot.nq, np.zeros(robot.nq))
    with pytest.raises(ControllerInputError, match='tau'):
        alloc.allocate(q, np.zeros(robot.nq + 1))
