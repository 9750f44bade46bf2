"""Delay margins of the joint controller's laws, offline (tests/closed_loop.py, simulated time).

For each scenario (the demo's four, PD+gravity on cable4, the hold law pushed), the largest
steady loop delay (half on the states, half on the commands) at which the run stays within
its bands (demo/bands.py), by bisection; then the worst figures under 100 ms stalls every
0.5 s of the controller, the states and the bridge. The baseline, measured in the same run,
is the same loop as it was before delay compensation (no prediction, gains as configured,
the earlier VSDH spring saturation and plane rate); the ratio is margin / baseline margin.
The target is a margin of at least 40 ms for every law. The runs are in simulated time, so
the scenarios are spread over `--jobs` processes (default: one per core) with the same figures.

Usage: bench_loop_margin.py [--max-delay S] [--iterations N] [--jobs N] [--soak]
"""
from __future__ import annotations

import argparse
import multiprocessing
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'tests'))
sys.path.insert(0, str(ROOT / 'demo'))

import bands  # noqa: E402
import closed_loop as cl  # noqa: E402

BAND_NAME = cl.BAND_NAME
BEFORE = {'delay_compensation': False, 'delay_budget_s': 0.0}
BEFORE_VSDH = {'spring_saturation_m': 0.05, 'plane_omega_rad_s': 0.0}
TARGET_S = 0.040


def _ok(name: str, dist: cl.Disturbance, overrides: dict) -> tuple:
    res = cl.run(cl.scenarios()[name], dist, **overrides)
    return not bands.failures(BAND_NAME[name], cl.band_values(res.figures)), res.figures


def margin(name: str, overrides: dict, max_delay_s: float, iterations: int) -> float:
    """Largest steady delay [s] within the bands (0 if even no delay fails)."""
    if not _ok(name, cl.Disturbance(), overrides)[0]:
        return 0.0
    lo, hi = 0.0, max_delay_s
    if _ok(name, cl.Disturbance(state_delay_s=hi / 2, command_delay_s=hi / 2), overrides)[0]:
        return hi
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        ok, _ = _ok(name, cl.Disturbance(state_delay_s=mid / 2, command_delay_s=mid / 2), overrides)
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def scenario(name: str, max_delay_s: float, iterations: int) -> tuple:
    """(margin before [s], margin now [s], worst figures under each stall kind) of one law."""
    before = dict(BEFORE, **(BEFORE_VSDH if name == 'paper001_vsdh' else {}))
    m0 = margin(name, before, max_delay_s, iterations)
    m1 = margin(name, {}, max_delay_s, iterations)
    worst = []
    for kind in cl.STALL_KINDS:
        ok, f = _ok(name, cl.Disturbance(stall=kind), {})
        key = next(k for k in ('plane_distance_max_mm', 'tracking_error_after_1s_mm',
                               'joint_error_max_rad', 'final_error_mm', 'hold_drift_max_rad')
                   if k in f)
        worst.append(f'{"ok" if ok else "OUT"} {key}={f[key]:.3g} '
                     f'v/vmax={f["max_velocity_ratio"]:.2f}')
    return m0, m1, worst


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--max-delay', type=float, default=0.12, help='bisection upper end [s]')
    p.add_argument('--iterations', type=int, default=5)
    p.add_argument('--jobs', type=int, default=os.cpu_count() or 1,
                   help='processes running scenarios side by side')
    p.add_argument('--soak', action='store_true', help='finer bisection (8 iterations)')
    opts = p.parse_args()
    iterations = 8 if opts.soak else opts.iterations
    t0 = time.monotonic()
    print(f'{"scenario":22s} {"margin before":>14s} {"margin now":>11s} {"ratio":>6s}  '
          f'{"target":>7s}  worst under stalls (controller / states / bridge)')
    all_ok = True
    names = list(BAND_NAME)
    with multiprocessing.get_context('fork').Pool(max(1, opts.jobs)) as pool:
        rows = pool.imap(_scenario_star, [(n, opts.max_delay, iterations) for n in names])
        for name, (m0, m1, worst) in zip(names, rows):
            all_ok &= _print_row(name, m0, m1, worst)
    print(f'(margins: largest steady delay within the bands, bisection to '
          f'{1e3 * opts.max_delay / 2 ** iterations:.1f} ms, capped at {1e3 * opts.max_delay:.0f} ms; '
          f'{time.monotonic() - t0:.0f} s)')
    return 0 if all_ok else 1


def _scenario_star(args: tuple) -> tuple:
    return scenario(*args)


def _print_row(name: str, m0: float, m1: float, worst: list) -> bool:
    """Print one scenario's row; True if it meets the target."""
    ratio = f'{m1 / m0:.1f}x' if m0 > 0 else 'inf'
    passed = m1 >= TARGET_S
    print(f'{name:22s} {1e3 * m0:11.0f} ms {1e3 * m1:8.0f} ms {ratio:>6s}  '
          f'{"PASS" if passed else "FAIL"} ({1e3 * TARGET_S:.0f} ms)  ' + ' / '.join(worst),
          flush=True)
    return passed


if __name__ == '__main__':
    sys.exit(main())
