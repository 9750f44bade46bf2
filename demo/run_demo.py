"""`make demo`: the three papers' scenarios (and paper 000's over CAN) through real node processes.

Each scenario starts hardware_bridge (sim loopback, or CAN against emulated EPOS4 drives),
joint_controller, planner and cable_allocator as separate processes talking over DDS, records
the run with bag_record, and is then analysed from its bag. The run ends with one table of
results against the papers' figures and a Markdown report with plots under the output folder.

Usage: run_demo.py [--out DIR] [--short] [--only NAME ...]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
import traceback
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import analysis  # noqa: E402
import bands  # noqa: E402
import report  # noqa: E402
import scenarios  # noqa: E402
from bagdata import load_run  # noqa: E402

PAPER_PEVI = {'xy': (44.63, 0.02), 'xz': (83.22, 0.06)}   # paper 000, Table 2 [J s]


ROBOTS = {'paper000': 'industrial6', 'can': 'industrial6', 'paper001': 'rehab4',
          'paper002': 'cable4'}


def analyse(result: scenarios.RunResult) -> analysis.Figures:
    """The scenario's figures from its bag, with the loop-health figures of every run."""
    sc = result.scenario
    run = load_run(result.bag)
    robot = ROBOTS[sc.group]
    if sc.group in ('paper000', 'can'):
        figs = analysis.tracking(run, robot)
    elif sc.group == 'paper001':
        figs = analysis.reach(run, robot, scenarios.X_D_001)
    else:
        figs = analysis.cables(run, robot)
    figs.values.update(analysis.loop_health(run, robot))
    return figs


def verdicts(figs: dict) -> list:
    """(scenario, figure, value, band, passed) for every band of every analysed scenario."""
    rows = []
    for name, f in figs.items():
        for band, value, ok in bands.judge(name, f.values):
            shown = f'{value:.4g}' if isinstance(value, float) else str(value)
            rows.append((name, band.figure, shown, f'{band.text()} ({band.source})', ok))
    return rows


def table_rows(figs: dict) -> list:
    """(scenario, figure, this run, paper) rows, in the order of the papers."""
    rows = []
    for plane in ('xz', 'xy'):
        pe, nope = figs.get(f'paper000_{plane}_pe'), figs.get(f'paper000_{plane}_nope')
        if pe is None:
            continue
        pp = PAPER_PEVI[plane]
        name = f'000 ZD circle {plane.upper()}'
        if nope is not None:
            a, b = nope.values['pevi_plan_js'], pe.values['pevi_plan_js']
            rows.append((name, 'PEVI of the plan without / with PE row [J s]',
                         f'{a:.3f} / {b:.2e}', f'{pp[0]} / {pp[1]}'))
            rows.append((name, 'PEVI reduction by the PE row',
                         f'{100 * (1 - b / a):.3f} %', f'{100 * (1 - pp[1] / pp[0]):.2f} %'))
            a, b = nope.values['pevi_measured_js'], pe.values['pevi_measured_js']
            rows.append((name, 'PEVI measured on the sim arm without / with [J s]',
                         f'{a:.3f} / {b:.3f}', '-'))
        rows.append((name, 'end-point error, measured vs plan: max / max after 1 s (PE row)',
                     f'{pe.values["tracking_error_max_mm"]:.2f} / '
                     f'{pe.values["tracking_error_after_1s_mm"]:.2f} mm',
                     'plan ~1e-10 m after 1 s (kinematic)'))
    for key, label, paper in (
            ('paper001_sndf', 'SNDF + computed torque (Eq. 50)',
             'target reached (Fig. 11); joint-space plan, not in the plane'),
            ('paper001_vsdh_none', 'VSDH without constraint (Eq. 51)',
             'target reached; self-motion leaves the plane (Fig. 13)'),
            ('paper001_vsdh_constraint', 'VSDH with constraint (Eq. 19)',
             'target reached; path kept in the plane, closely rectilinear (Fig. 17)')):
        f = figs.get(key)
        if f is None:
            continue
        v = f.values
        rows.append((f'001 {label}', 'final error / max plane distance / max line deviation',
                     f'{v["final_error_mm"]:.2f} / {v["plane_distance_max_mm"]:.3f} / '
                     f'{v["line_deviation_max_mm"]:.1f} mm', paper))
        settle = v['time_to_5mm_s']
        rows.append((f'001 {label}', 'time from motion onset until it stays within 5 mm',
                     f'{settle:.2f} s' if math.isfinite(settle) else 'outside 5 mm at the end',
                     '-'))
    mn, sf = figs.get('paper002_min_norm'), figs.get('paper002_safety')
    for key, f in (('min_norm', mn), ('safety', sf)):
        if f is None:
            continue
        v = f.values
        rows.append((f'002 cable4, {key}', 'tensions min..max (bounds) / within bounds',
                     f'{v["tension_min_n"]:.1f}..{v["tension_max_n"]:.1f} N '
                     f'({v["tension_bound_min_n"]:.0f}..{v["tension_bound_max_n"]:.0f}) / '
                     f'{"yes" if v["tensions_within_bounds"] else "NO"}', '0 <= T <= Tmax'))
        diverged = ' (diverged, see README limitations)' if v['joint_error_max_rad'] > 0.1 else ''
        rows.append((f'002 cable4, {key}', 'joint tracking error max / end-point error max',
                     f'{v["joint_error_max_rad"]:.4f} rad / {v["tracking_error_max_mm"]:.2f} mm'
                     f'{diverged}', 'tracks (Fig. 8)'))
        rows.append((f'002 cable4, {key}', 'max shoulder-force safety index',
                     f'{v["shoulder_force_index_max"]:.3f}', '-'))
    if mn is not None and sf is not None:
        a, b = mn.values['shoulder_force_index_max'], sf.values['shoulder_force_index_max']
        rows.append(('002 cable4', 'shoulder-force index reduction, safety vs min_norm runs',
                     f'{100 * (1 - b / a):.1f} %', '10-50 %'))
    if mn is not None and 'offline_shoulder_index_safety' in mn.values:
        a = mn.values['offline_shoulder_index_min_norm']
        b = mn.values['offline_shoulder_index_safety']
        rows.append(('002 cable4', 'same, both methods on the min_norm run\'s recorded motion',
                     f'{a:.3f} -> {b:.3f} ({100 * (1 - b / a):.1f} %)', '10-50 %'))
    sim = figs.get('paper000_xz_pe')
    for mode in ('ppm', 'csp'):
        f = figs.get(f'can_{mode}')
        if f is None:
            continue
        ref = f' (sim: {sim.values["tracking_error_after_1s_mm"]:.2f} mm)' if sim else ''
        rows.append((f'000 over CAN, {mode.upper()}',
                     'end-point error, measured vs plan, max after 1 s',
                     f'{f.values["tracking_error_after_1s_mm"]:.2f} mm{ref}',
                     'experiment: PPM at 20 Hz tracks the circle' if mode == 'ppm'
                     else '- (the experiment used PPM)'))
    return rows


def print_table(rows: list) -> None:
    widths = [max(len(str(r[i])) for r in rows + [('scenario', 'figure', 'this run', 'paper')])
              for i in range(4)]
    head = ('scenario', 'figure', 'this run', 'paper')
    line = '  '.join(h.ljust(w) for h, w in zip(head, widths))
    print(line)
    print('-' * len(line))
    for r in rows:
        print('  '.join(str(c).ljust(w) for c, w in zip(r, widths)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--out', default=str(HERE.parent / 'demo_output'))
    p.add_argument('--short', action='store_true', help='shortened motions (end-to-end test)')
    p.add_argument('--only', nargs='*', help='run only these scenarios')
    opts = p.parse_args(argv)
    out = Path(opts.out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    todo = [s for s in scenarios.scenarios(opts.short) if not opts.only or s.name in opts.only]
    print(f'exo suite demo: {len(todo)} scenarios, output under {out}', flush=True)
    figs, failed = {}, []
    t0 = time.monotonic()
    for i, sc in enumerate(todo, 1):
        print(f'[{i}/{len(todo)}] {sc.name}: {sc.title}', flush=True)
        try:
            result = scenarios.run(sc, out, progress=lambda m: print(m, flush=True))
            figs[sc.name] = analyse(result)
            print(f'  {sc.name}: done in {result.wall_s:.1f} s, bag {result.bag.relative_to(out)}',
                  flush=True)
        except Exception as err:  # a failed scenario is reported, the others still run
            failed.append(sc.name)
            print(f'  {sc.name}: FAILED: {err}', flush=True)
            traceback.print_exc()
    images = (report.plot_paper000(figs, out) + report.plot_paper001(figs, scenarios.X_D_001, out)
              + report.plot_paper002(figs, out) + report.plot_can(figs, out))
    rows = table_rows(figs)
    judged = verdicts(figs)
    out_of_band = [v for v in judged if not v[4]]
    notes = [f'Failed scenarios: {", ".join(failed)}.' if failed else 'All scenarios ran.',
             'Masses and the circle period are the suite\'s choices (see the URDFs), so absolute '
             'PEVI values differ from paper 000; the reduction is the comparable figure.']
    (out / 'report.md').write_text(report.markdown(rows, images, notes, judged))
    print()
    print_table(rows)
    print(f'\nbands: {len(judged) - len(out_of_band)} of {len(judged)} figures PASS')
    for v in out_of_band:
        print(f'  FAIL {v[0]}: {v[1]} = {v[2]} (band: {v[3]})')
    print(f'\n{len(figs)} of {len(todo)} scenarios ran in {time.monotonic() - t0:.0f} s; '
          f'report: {out / "report.md"}; bags: {out / "bags"}')
    if failed or out_of_band:
        names = sorted(set(failed) | {v[0] for v in out_of_band})
        print(f'FAILED: {", ".join(names)}')
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
