"""The modal terms of the joint PD laws (safety.modal_terms / mass_modes) against the
Cholesky + inverse + eigh implementation they replaced, kept here verbatim as the oracle."""
import numpy as np
import pytest
from scipy.linalg import expm

from exo_description import load_robot
from exo_controller.pd_gravity import PdGravity
from exo_controller.safety import (HoldLaw, ModalTerms, capped_stiffness, mass_modes,
                                   modal_terms, sampled_damping)


# --- oracle: safety.py before the scaled eigenproblem (mass_factor, mass_modes, modal_terms,
# sampled_damping, capped_stiffness as they were) -------------------------------------------

def old_mass_factor(mass):
    factor = np.linalg.cholesky(mass)
    return factor, np.linalg.inv(factor)


def old_mass_modes(mass, gains, factor=None):
    lower, lower_inv = old_mass_factor(mass) if factor is None else factor
    mu, y = np.linalg.eigh((lower_inv * np.asarray(gains, dtype=float)) @ lower_inv.T)
    return mu, lower @ y


def old_sampled_damping(mass, damping, v, period_s, modes=None):
    mu, m_phi = old_mass_modes(mass, damping) if modes is None else modes
    gain = -np.expm1(-np.maximum(mu, 0.0) * period_s) / period_s
    return -(m_phi * gain) @ (m_phi.T @ v)


def old_capped_stiffness(mass, stiffness, max_frequency_rad_s, modes=None):
    w2, m_phi = old_mass_modes(mass, stiffness) if modes is None else modes
    return (m_phi * np.clip(w2, 0.0, max_frequency_rad_s ** 2)) @ m_phi.T


def old_modal_terms(mass_of, q, damping, v, stiffness, e, period_s=None,
                    max_frequency_rad_s=None, stiffness_per_damping=None):
    if period_s is None and max_frequency_rad_s is None:
        return -damping * v, stiffness * e
    mass = mass_of(q)
    factor = old_mass_factor(mass)
    d_modes = old_mass_modes(mass, damping, factor) if period_s is not None else None
    if period_s is None:
        damping_torque = -damping * v
    else:
        damping_torque = old_sampled_damping(mass, damping, v, period_s, d_modes)
    if max_frequency_rad_s is None:
        return damping_torque, stiffness * e
    if d_modes is not None and stiffness_per_damping is not None:
        k_modes = (d_modes[0] * stiffness_per_damping, d_modes[1])
    else:
        k_modes = old_mass_modes(mass, stiffness, factor)
    return damping_torque, old_capped_stiffness(mass, stiffness, max_frequency_rad_s, k_modes) @ e


# --- helpers ---------------------------------------------------------------------------------

def scaled_condition(mass, gains):
    root = np.sqrt(gains)
    return np.linalg.cond(mass / np.outer(root, root))


def assert_terms_match(new, old, damping, v, stiffness, e, tol):
    """Norm-wise, relative to the largest torque each term can give (max gain times |input|)."""
    assert np.isfinite(new[0]).all() and np.isfinite(new[1]).all()
    assert np.linalg.norm(new[0] - old[0]) <= tol * np.max(damping) * np.linalg.norm(v)
    assert np.linalg.norm(new[1] - old[1]) <= tol * np.max(stiffness) * np.linalg.norm(e)


def random_case(rng, n):
    a = rng.normal(size=(n, n))
    mass = a @ a.T + np.diag(10.0 ** rng.uniform(-6.0, 1.0, n))
    damping = 10.0 ** rng.uniform(-2.0, 2.0, n)
    return mass, damping, rng.normal(size=n), rng.normal(size=n)


# --- against the oracle ------------------------------------------------------------------------

def test_random_instances_match_the_cholesky_implementation():
    """4000 random SPD M (n = 1..7, inertias down to 1e-6) and gains over four decades, shared
    (K = s C) and separate modes, every combination of sampling / capping: torques agree to
    1e-12 of their scale, or to the conditioning of G^-1/2 M G^-1/2 times 1e-14 beyond 100."""
    rng = np.random.default_rng(20261222)
    for i in range(4000):
        n = int(rng.integers(1, 8))
        mass, damping, v, e = random_case(rng, n)
        shared = i % 2 == 0
        ratio = float(10.0 ** rng.uniform(-1.0, 2.0)) if shared else None
        stiffness = damping * ratio if shared else 10.0 ** rng.uniform(-1.0, 3.0, n)
        period = [None, float(10.0 ** rng.uniform(-4.0, -1.0))][i % 4 < 3]
        w_max = [None, float(10.0 ** rng.uniform(0.0, 3.0))][i % 3 > 0]
        args = (damping, v, stiffness, e, period, w_max, ratio)
        new = modal_terms(lambda q: mass, None, *args)
        old = old_modal_terms(lambda q: mass, None, *args)
        cond = max(scaled_condition(mass, damping), scaled_condition(mass, stiffness))
        assert_terms_match(new, old, damping, v, stiffness, e, 1e-14 * max(cond, 100.0))


@pytest.mark.parametrize('name', ['rehab4', 'cable4'])
def test_robot_mass_matrices_match_to_1e_12(name):
    """The loop's default gains and a separate K, over random postures and rehab4's shoulder
    near its gimbal lock (two joint axes almost aligned, a mode of almost no inertia)."""
    robot = load_robot(name)
    n = robot.nq
    rng = np.random.default_rng(7)
    kd = np.array([6.0, 6.0, 3.0, 3.0])
    postures = [rng.uniform(-np.pi, np.pi, n) for _ in range(600)]
    postures += [np.array([0.0, np.pi / 2 + d, 0.0, 0.5]) for d in (0.0, 1e-3, 1e-6)]
    gain_sets = ((10.0 * kd, 10.0), (np.array([60.0, 45.0, 30.0, 12.0]), None))
    kept = [ModalTerms(kd, kp, 0.04, 12.5, ratio) for kp, ratio in gain_sets]
    for q in postures:
        v, e = rng.normal(size=n), 0.1 * rng.normal(size=n)
        for (kp, ratio), terms in zip(gain_sets, kept):
            args = (kd, v, kp, e, 0.04, 12.5, ratio)
            old = old_modal_terms(robot.mass_matrix, q, *args)
            assert_terms_match(modal_terms(robot.mass_matrix, q, *args), old, kd, v, kp, e, 1e-12)
            assert_terms_match(terms(robot.mass_matrix, q, v, e), old, kd, v, kp, e, 1e-12)


def test_repeated_eigenvalues_give_the_same_torques():
    """Equal gains about a diagonal (and a rotated block-diagonal) M: every mode repeated, the
    eigenvectors arbitrary within the eigenspace, the torques not."""
    rng = np.random.default_rng(3)
    rot, _ = np.linalg.qr(rng.normal(size=(4, 4)))
    gains = np.full(4, 5.0)
    for mass in (np.eye(4), np.diag([2.0, 2.0, 0.01, 0.01]),
                 np.diag(gains) ** 0.5 @ rot @ np.diag([1.0, 1.0, 1e-3, 1e-3]) @ rot.T
                 @ np.diag(gains) ** 0.5):
        for ratio in (10.0, None):
            v, e = rng.normal(size=4), rng.normal(size=4)
            args = (gains, v, gains * 10.0, e, 0.02, 30.0, ratio)
            new = modal_terms(lambda q: mass, None, *args)
            old = old_modal_terms(lambda q: mass, None, *args)
            assert_terms_match(new, old, gains, v, gains * 10.0, e, 1e-12)


def test_zero_gains_take_the_factored_path_and_match():
    rng = np.random.default_rng(4)
    for _ in range(200):
        mass, damping, v, e = random_case(rng, 4)
        damping[rng.integers(0, 4)] = 0.0
        stiffness = 10.0 ** rng.uniform(-1.0, 2.0, 4)
        stiffness[rng.integers(0, 4)] = 0.0
        for ratio, k in ((None, stiffness), (3.0, 3.0 * damping)):
            args = (damping, v, k, e, 0.01, 20.0, ratio)
            new = modal_terms(lambda q: mass, None, *args)
            old = old_modal_terms(lambda q: mass, None, *args)
            assert_terms_match(new, old, damping, v, np.maximum(k, 1e-300), e, 1e-12)
    zero = np.zeros(4)
    damping_torque, spring = modal_terms(lambda q: np.eye(4), None, zero, np.ones(4), zero,
                                         np.ones(4), 0.01, 20.0, None)
    np.testing.assert_array_equal(damping_torque, 0.0)
    np.testing.assert_array_equal(spring, 0.0)


def test_public_mass_modes_sampled_damping_and_capped_stiffness_match():
    rng = np.random.default_rng(5)
    for _ in range(1000):
        n = int(rng.integers(1, 8))
        mass, gains, v, _ = random_case(rng, n)
        tol = 1e-14 * max(scaled_condition(mass, gains), 100.0)
        scale = np.max(gains) * np.linalg.norm(v)
        assert (np.linalg.norm(sampled_damping(mass, gains, v, 5e-3)
                               - old_sampled_damping(mass, gains, v, 5e-3)) <= tol * scale)
        assert (np.linalg.norm(capped_stiffness(mass, gains, 3.0)
                               - old_capped_stiffness(mass, gains, 3.0)) <= tol * np.max(gains))
        mu, m_phi = mass_modes(mass, gains)
        old_mu, _ = old_mass_modes(mass, gains)
        assert np.all(np.abs(mu - old_mu) <= tol * np.max(gains) / np.linalg.eigvalsh(mass)[0])
        np.testing.assert_allclose(m_phi.T @ np.linalg.solve(mass, m_phi), np.eye(n),
                                   atol=tol)
        phi = np.linalg.solve(mass, m_phi)
        np.testing.assert_allclose(phi.T @ (gains[:, None] * phi), np.diag(mu),
                                   atol=tol * np.max(np.abs(mu)))


# --- against closed forms ------------------------------------------------------------------------

def test_limits_of_the_capped_stiffness_are_exact():
    """No mode capped: K e; every mode capped: w_max^2 M e (independent of the eigenvectors)."""
    rng = np.random.default_rng(6)
    for _ in range(500):
        n = int(rng.integers(1, 8))
        mass, damping, v, e = random_case(rng, n)
        stiffness = 10.0 ** rng.uniform(-1.0, 3.0, n)
        for ratio, k in ((None, stiffness), (2.0, 2.0 * damping)):
            _, free = modal_terms(lambda q: mass, None, damping, v, k, e, 0.01, 1e12, ratio)
            np.testing.assert_allclose(free, k * e, rtol=0, atol=1e-11 * np.linalg.norm(k * e)
                                       * max(1.0, 1e-3 * scaled_condition(mass, k)))
            _, capped = modal_terms(lambda q: mass, None, damping, v, k, e, 0.01, 1e-6, ratio)
            np.testing.assert_allclose(capped, 1e-12 * (mass @ e), rtol=0,
                                       atol=1e-11 * 1e-12 * np.linalg.norm(mass @ e))


def test_sampled_damping_decays_every_mode_as_the_continuous_law_would():
    rng = np.random.default_rng(8)
    for _ in range(300):
        n = int(rng.integers(1, 8))
        a = rng.normal(size=(n, n))
        mass = a @ a.T + np.diag(10.0 ** rng.uniform(-3.0, 0.0, n))
        damping = 10.0 ** rng.uniform(-1.0, 1.0, n)
        v = rng.normal(size=n)
        period = float(10.0 ** rng.uniform(-4.0, -1.0))
        tau, _ = modal_terms(lambda q: mass, None, damping, v, damping, v, period, None, 1.0)
        reference = -(mass @ (v - expm(-np.linalg.solve(mass, np.diag(damping)) * period) @ v))
        np.testing.assert_allclose(tau, reference / period, rtol=0,
                                   atol=1e-10 * np.max(damping) * np.linalg.norm(v)
                                   * np.linalg.cond(mass))


# --- bad input -----------------------------------------------------------------------------

BAD_MASSES = {
    'indefinite': np.diag([1.0, -1.0, 1.0, 1.0]),
    'singular': np.diag([1.0, 1.0, 1.0, 0.0]),
    'indefinite_offdiagonal': np.array([[1.0, 2.0, 0.0, 0.0], [2.0, 1.0, 0.0, 0.0],
                                        [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]),
    'nan': np.where(np.eye(4) > 0, 1.0, np.nan),
    'nan_diagonal': np.diag([np.nan, 1.0, 1.0, 1.0]),
    'inf_diagonal': np.diag([np.inf, 1.0, 1.0, 1.0]),
    'inf_offdiagonal': np.where(np.eye(4) > 0, 1.0, np.inf),
}


@pytest.mark.parametrize('name', sorted(BAD_MASSES))
@pytest.mark.parametrize('ratio', [10.0, None])
@pytest.mark.parametrize('damping', [np.ones(4), np.array([1.0, 0.0, 1.0, 1.0])])
def test_a_mass_matrix_that_is_not_positive_definite_raises_as_before(name, ratio, damping):
    """The oracle raised np.linalg.LinAlgError for each of these but an infinite diagonal entry,
    for which it returned NaN torques; the new code raises for every one."""
    mass = BAD_MASSES[name]
    args = (damping, np.ones(4), 10.0 * damping, np.ones(4), 0.01, 20.0, ratio)
    if name == 'inf_diagonal':
        with np.errstate(invalid='ignore'):
            old = old_modal_terms(lambda q: mass, None, *args)
        assert not (np.isfinite(old[0]).all() and np.isfinite(old[1]).all())
    else:
        with pytest.raises(np.linalg.LinAlgError):
            old_modal_terms(lambda q: mass, None, *args)
    with pytest.raises(np.linalg.LinAlgError):
        modal_terms(lambda q: mass, None, *args)
    with pytest.raises(np.linalg.LinAlgError):
        mass_modes(mass, damping)


def test_hold_law_uses_the_modal_terms():
    robot = load_robot('rehab4')
    law = HoldLaw(robot, [40.0, 40.0, 20.0, 20.0], [4.0, 4.0, 2.0, 2.0], 0.04, 12.5)
    q = np.deg2rad([-30.0, 20.0, 0.0, 60.0])
    v = np.array([0.3, -0.2, 0.1, 0.5])
    damping, spring = old_modal_terms(robot.mass_matrix, q, law.kd, v, law.kp, q + 0.1 - q,
                                      0.04, 12.5, 10.0)
    np.testing.assert_allclose(law.step(0.0, q, v, q + 0.1),
                               robot.gravity_torque(q) + spring + damping, rtol=1e-12, atol=1e-12)


def test_pd_gravity_uses_the_modal_terms():
    robot = load_robot('cable4')
    kp, kd = np.array([50.0, 50.0, 5.0, 10.0]), np.array([4.0, 4.0, 0.4, 0.8])
    for kd_law in (kd, np.array([4.0, 3.0, 0.4, 0.8])):
        law = PdGravity(robot, kp, kd_law, sample_period_s=0.04, max_frequency_rad_s=12.5)
        q = np.array([0.2, -0.4, 0.3, 0.9])
        v, v_d = np.array([0.3, -0.2, 0.1, 0.5]), np.array([0.1, 0.0, 0.0, 0.2])
        damping, spring = old_modal_terms(robot.mass_matrix, q, kd_law, v - v_d, kp,
                                          np.full(4, 0.05), 0.04, 12.5, law._kp_per_kd)
        np.testing.assert_allclose(law.step(0.0, q, v, q + 0.05, v_d),
                                   robot.gravity_torque(q) + spring + damping,
                                   rtol=1e-12, atol=1e-12)
