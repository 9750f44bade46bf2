"""Virtual spring-damper softening (paper 001, Eqs. 1-5, Sec. 2.2)."""
import numpy as np
import pytest

from exo_controller.errors import ControllerInputError
from exo_controller.vsd import VirtualSpringDamper, VsdParams, simulate_vsd_joint, vsd_transfer_function

DT = 1e-3
HALF = 4.0      # each level of the rectangular wave lasts 4 s


def rectangular_wave():
    """tau_m = 0 -> 2 -> -2 -> 2 (paper 001 Sec. 2.2-2.3), amplitude 2 N m."""
    t = np.arange(int(4 * HALF / DT)) * DT
    return t, np.select([t < 0.5, t < HALF, t < 2 * HALF], [0.0, 2.0, -2.0], 2.0)


def overshoot(x, start, stop):
    seg = x[start:stop]
    final = seg[-1]
    peak = seg.max() if final > seg[0] else seg.min()
    return abs(peak - final) / abs(final - seg[0])


def extrema(x):
    d = np.diff(x)
    d = d[np.abs(d) > 1e-12]
    return int(np.sum(np.diff(np.sign(d)) != 0))


def test_rectangular_wave_response_has_no_oscillation():
    t, tau = rectangular_wave()
    r = simulate_vsd_joint(tau, DT)
    bounds = [int(0.5 / DT), int(HALF / DT), int(2 * HALF / DT), len(tau)]
    for key in ('q_dot', 'theta_m_dot'):
        for a, b in zip(bounds[:-1], bounds[1:]):
            os_ = overshoot(r[key], a + 1, b + 1)
            print(f'{key} segment {a * DT:.1f}-{b * DT:.1f} s: overshoot {100 * os_:.3f} %')
            assert os_ <= 0.01
            assert extrema(r[key][a + 1:b + 1]) == 0          # monotonic: no oscillation
    assert r['q_dot'][bounds[1]] == pytest.approx(2.0 / 0.6, rel=1e-3)   # tau / (B_m + B_q)
    for a, b in zip(bounds[:-1], bounds[1:]):
        assert extrema(r['tau_q'][a + 1:b + 1]) <= 1           # one transient peak, no ringing


def test_characteristic_roots_are_real_and_stable():
    num, den = vsd_transfer_function(VsdParams())
    roots = np.roots(den)
    assert np.all(np.abs(roots.imag) < 1e-9)
    assert np.sum(np.abs(roots) < 1e-9) == 1 and np.all(roots.real < 1e-9)   # one integrator (Q, not Q dot)


def test_online_stage_on_a_simulated_load_matches_the_model():
    """The stage (backward Euler against a measured load) reproduces Eq. 2's RK4 solution."""
    t, tau = rectangular_wave()
    ref = simulate_vsd_joint(tau, DT)
    p = VsdParams()
    stage = VirtualSpringDamper(1, p)
    stage.reset([0.0], [0.0])
    q = qd = 0.0
    out = []
    for u in tau:
        tq = stage.step([u], [q], [qd], DT)[0]
        qdd = (tq - p.b_q * qd) / p.j_q
        qd += DT * qdd
        q += DT * qd
        out.append(qd)
    err = np.max(np.abs(np.array(out) - ref['q_dot'][1:]))
    print(f'max |q_dot stage - q_dot model| = {err:.4f} rad/s')
    assert err < 0.02 * 2.0 / 0.6


def test_stage_passes_torque_through_when_switched_off_and_at_rest():
    stage = VirtualSpringDamper(2, enabled=[False, True])
    stage.reset([0.0, 0.0], [0.0, 0.0], tau_now=[1.0, 1.0])
    out = None
    for _ in range(5000):
        out = stage.step([1.0, 1.0], [0.0, 0.0], [0.0, 0.0], 1e-3)
    assert out[0] == 1.0
    assert out[1] == pytest.approx(1.0, abs=1e-6)            # gravity compensation passes
    with pytest.raises(ControllerInputError, match='k_s'):
        VirtualSpringDamper(1, VsdParams(k_s=0.0))


def test_the_oscillation_check_detects_a_lightly_damped_spring():
    """Negative control: a real-spring-like joint (little damping) rings, and the check sees it."""
    t, tau = rectangular_wave()
    r = simulate_vsd_joint(tau, DT, VsdParams(b_s=0.0))          # a spring without its damper
    seg = r['q_dot'][int(0.5 / DT) + 1:int(HALF / DT) + 1]
    assert overshoot(r['q_dot'], int(0.5 / DT) + 1, int(HALF / DT) + 1) > 0.01
    assert extrema(seg) > 2
