"""Polynomial with nullspace parameter (paper 002, Eqs. 6-10) against stand-in feasibility tests."""
import numpy as np
import pytest

from exo_planner.errors import PlannerInputError
from exo_planner.poly_nullspace import (plan_poly_nullspace, poly_coefficients,
                                        poly_constraint_matrix, poly_evaluate)

QI = np.array([0.1, -0.4, 0.3, 1.0])
QF = np.array([0.5, 0.2, -0.1, 0.6])


@pytest.mark.parametrize('k', [np.zeros(4), np.array([3.0, -7.0, 0.5, 400.0])])
def test_every_k_meets_the_boundary_conditions(k):
    qd_i, qd_f = np.array([0.1, 0, 0, -0.2]), np.zeros(4)
    a, _, null = poly_coefficients(QI, QF, qd_i, qd_f, 0.5, 2.5, k)
    q, qd, _ = poly_evaluate(a, np.array([0.5, 2.5]))
    np.testing.assert_allclose(q, [QI, QF], atol=1e-9)
    np.testing.assert_allclose(qd, [qd_i, qd_f], atol=1e-9)
    np.testing.assert_allclose(poly_constraint_matrix(0.5, 2.5) @ null, 0.0, atol=1e-12)


def test_minimum_norm_solution_is_orthogonal_to_the_nullspace():
    _, a_bar, null = poly_coefficients(QI, QF, np.zeros(4), np.zeros(4), 0.0, 2.0, np.zeros(4))
    np.testing.assert_allclose(a_bar @ null, 0.0, atol=1e-12)
    # for t_i = 0 the nullspace polynomial is t^2 (t - T)^2 up to scale
    T = 2.0
    ref = np.array([0.0, 0.0, T ** 2, -2 * T, 1.0])
    np.testing.assert_allclose(null, ref / np.linalg.norm(ref), atol=1e-12)


def test_derivatives_of_the_evaluated_polynomial_match_finite_differences():
    k = np.array([1.0, -2.0, 3.0, 0.0])
    a, _, _ = poly_coefficients(QI, QF, np.zeros(4), np.zeros(4), 0.0, 2.0, k)
    t = np.linspace(0.1, 1.9, 50)
    h = 1e-6
    q, qd, qdd = poly_evaluate(a, t)
    qp, qdp, _ = poly_evaluate(a, t + h)
    qm, qdm, _ = poly_evaluate(a, t - h)
    np.testing.assert_allclose(qd, (qp - qm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(qdd, (qdp - qdm) / (2 * h), atol=1e-6)


def _speed_cap(fraction=0.52):
    """Feasible when every |qd_j| <= fraction * |Delta q_j| (k = 0 peaks at 0.5626 for T = 3 s)."""
    cap = fraction * np.abs(QF - QI)

    def feasible(q, qd, qdd):
        margin = float(np.min(cap - np.abs(qd)))
        return margin >= 0.0, margin
    return feasible


def test_search_finds_a_k_that_removes_the_infeasible_samples_of_k_zero():
    feasible = _speed_cap()
    res = plan_poly_nullspace(QI, QF, 3.0, feasible, samples=200, max_evaluations=400)
    assert res.count_at_zero > 0
    assert res.infeasible_count == 0 < res.count_at_zero
    assert res.margin >= 0.0
    # independent recount of the chosen plan
    recount = sum(not feasible(q, qd, qdd)[0]
                  for q, qd, qdd in zip(res.positions, res.velocities, res.accelerations))
    assert recount == res.infeasible_count
    assert np.all(np.abs(res.k) <= 400.0)
    np.testing.assert_allclose(res.positions[[0, -1]], [QI, QF], atol=1e-9)


def test_when_k_zero_is_feasible_the_search_keeps_zero_count_and_does_not_lose_margin():
    feasible = _speed_cap(fraction=0.9)
    res = plan_poly_nullspace(QI, QF, 3.0, feasible, max_evaluations=120)
    assert res.count_at_zero == 0 and res.infeasible_count == 0
    assert res.margin >= res.margin_at_zero



def test_a_met_margin_target_keeps_the_plain_polynomial_and_a_higher_one_bends_it():
    feasible = _speed_cap(fraction=0.9)
    free = plan_poly_nullspace(QI, QF, 3.0, feasible, max_evaluations=120)
    assert free.margin > free.margin_at_zero > 0.0          # maximising would move k
    met = plan_poly_nullspace(QI, QF, 3.0, feasible, max_evaluations=120,
                              margin_target=0.5 * free.margin_at_zero)
    assert np.array_equal(met.k, np.zeros(4)) and met.evaluations == 1
    assert met.margin == pytest.approx(met.margin_at_zero)
    target = 0.5 * (free.margin_at_zero + free.margin)
    bent = plan_poly_nullspace(QI, QF, 3.0, feasible, max_evaluations=120, margin_target=target)
    assert bent.margin >= target - 1e-9 and np.any(bent.k != 0.0)
    assert np.linalg.norm(bent.k) <= np.linalg.norm(free.k) + 1e-12

def test_samples_outside_the_joint_limits_count_as_infeasible():
    feasible = _speed_cap(fraction=1e9)
    lower, upper = np.full(4, -2.0), np.full(4, 2.0)
    res = plan_poly_nullspace(QI, QF, 3.0, feasible, lower=lower, upper=upper,
                              k_min=-400, k_max=400, max_evaluations=200)
    assert res.infeasible_count == 0
    assert np.all(res.positions >= lower) and np.all(res.positions <= upper)


def test_bad_polynomial_input_is_rejected():
    with pytest.raises(PlannerInputError, match='q_f'):
        plan_poly_nullspace(QI, QF[:3], 1.0, _speed_cap())
    with pytest.raises(PlannerInputError, match='duration_s'):
        plan_poly_nullspace(QI, QF, -1.0, _speed_cap())
    with pytest.raises(PlannerInputError, match='joint limits'):
        plan_poly_nullspace(QI, QF, 1.0, _speed_cap(), lower=np.zeros(4), upper=np.ones(4))
    with pytest.raises(PlannerInputError, match='margin_target'):
        plan_poly_nullspace(QI, QF, 1.0, _speed_cap(), margin_target=float('nan'))


X_I = [-0.4731, -0.1698, 0.2536]    # paper 002, Sec. V
X_F = [-0.4321, -0.2044, 0.3156]


def test_cable4_paper_pair_chosen_k_is_no_worse_than_zero_and_feasible():
    exo_description = pytest.importorskip('exo_description')
    feasibility = pytest.importorskip('exo_controller.feasibility')
    robot = exo_description.load_robot('cable4')
    feasible = feasibility.TensionFeasibility(robot)
    q_i = robot.inverse_kinematics(X_I)
    q_f = robot.inverse_kinematics(X_F, q_seed=q_i)
    res = plan_poly_nullspace(q_i, q_f, 2.0, feasible, samples=200, lower=robot.lower,
                              upper=robot.upper, max_evaluations=60)
    print(f'\ncable4 paper pair: infeasible samples k=0 {res.count_at_zero}, chosen '
          f'{res.infeasible_count} (k={np.round(res.k, 3)}); margin k=0 '
          f'{res.margin_at_zero:.3f} N, chosen {res.margin:.3f} N; {res.evaluations} evaluations')
    assert res.infeasible_count <= res.count_at_zero
    recount = sum(not feasible(q, qd, qdd)[0]
                  for q, qd, qdd in zip(res.positions, res.velocities, res.accelerations))
    assert recount == res.infeasible_count
    rest = np.zeros(4)
    static = [feasible(q, rest, rest) for q in (q_i, q_f)]
    if not all(ok for ok, _ in static):
        pytest.xfail(f'the end points themselves cannot be held statically with the current '
                     f'cable4 geometry (margins {static[0][1]:.2f} N, {static[1][1]:.2f} N), so '
                     'no k can make the pair feasible')
    assert res.infeasible_count == 0


def test_batched_feasibility_gives_the_same_plan_as_one_call_per_sample():
    """A callable with `.batch` is evaluated in one call per candidate; the choice is unchanged."""
    class Batched:
        def __init__(self, single):
            self.single = single
            self.batches = 0

        def __call__(self, q, qd, qdd):
            return self.single(q, qd, qdd)

        def batch(self, qs, qds, qdds):
            self.batches += 1
            out = [self.single(a, b, c) for a, b, c in zip(qs, qds, qdds)]
            return np.array([o[0] for o in out]), np.array([o[1] for o in out])

    single = _speed_cap()
    batched = Batched(single)
    one = plan_poly_nullspace(QI, QF, 3.0, single, samples=200, max_evaluations=150)
    many = plan_poly_nullspace(QI, QF, 3.0, batched, samples=200, max_evaluations=150)
    assert batched.batches > 0
    np.testing.assert_array_equal(one.k, many.k)
    assert one.infeasible_count == many.infeasible_count
    assert one.margin == pytest.approx(many.margin)
