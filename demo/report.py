"""Plots and the Markdown report of a demo run (matplotlib, Agg backend)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PLANE_AXES = {'xy': (0, 1), 'xz': (0, 2), 'yz': (1, 2)}


def _save(fig, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path.name


def plot_paper000(results: dict, out: Path) -> list:
    """End-point paths in the circle plane, potential energy over time, tracking error."""
    names = []
    for plane in ('xz', 'xy'):
        runs = {k: v for k, v in results.items() if k.startswith(f'paper000_{plane}_')}
        if not runs:
            continue
        a, b = PLANE_AXES[plane]
        fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
        for name, fig_ in sorted(runs.items()):
            s = fig_.series
            label = 'with PE row' if name.endswith('_pe') else 'without PE row'
            ax[0].plot(s['x_plan_full'][:, a], s['x_plan_full'][:, b], '--', lw=1,
                       label=f'plan, {label}')
            m = s['inside']
            ax[0].plot(s['x_meas'][m, a], s['x_meas'][m, b], lw=2, alpha=0.7,
                       label=f'measured, {label}')
            ax[1].plot(s['t'][m], s['u_meas'][m], label=f'measured, {label}')
            ax[1].plot(s['t_plan'], s['u_plan'], '--', lw=1, label=f'plan, {label}')
            ax[2].semilogy(s['t'][m], np.maximum(s['err'][m], 1e-9) * 1e3, label=label)
        ax[0].set(xlabel=f'{plane[0]} [m]', ylabel=f'{plane[1]} [m]', aspect='equal',
                  title=f'end point, circle in {plane.upper()}')
        ax[1].set(xlabel='time [s]', ylabel='potential energy U [J]', title='potential energy')
        ax[2].set(xlabel='time [s]', ylabel='|measured - plan| [mm]',
                  title='tracking error (computed torque, sim)')
        for x in ax:
            x.grid(True, alpha=0.3)
            x.legend(fontsize=7)
        names.append(_save(fig, out / f'paper000_{plane}.png'))
        fig, ax = plt.subplots(1, 2, figsize=(12, 4))
        for i, (name, fig_) in enumerate(sorted(runs.items())):
            s = fig_.series
            m = s['inside']
            ax[i].plot(s['t'][m], s['q'][m])
            ax[i].set(xlabel='time [s]', ylabel='joint angle [rad]',
                      title=f'{plane.upper()} {"with" if name.endswith("_pe") else "without"} PE row')
            ax[i].legend([f'joint {j + 1}' for j in range(s['q'].shape[1])], fontsize=7)
            ax[i].grid(True, alpha=0.3)
        names.append(_save(fig, out / f'paper000_{plane}_joints.png'))
    return names


def plot_paper001(results: dict, x_d, out: Path) -> list:
    runs = {k: v for k, v in results.items() if k.startswith('paper001_')}
    if not runs:
        return []
    fig = plt.figure(figsize=(15, 4.5))
    ax3 = fig.add_subplot(1, 3, 1, projection='3d')
    ax_e = fig.add_subplot(1, 3, 2)
    ax_p = fig.add_subplot(1, 3, 3)
    for name, f in sorted(runs.items()):
        s = f.series
        label = name.replace('paper001_', '')
        ax3.plot(s['x'][:, 0], s['x'][:, 2], s['x'][:, 1], label=label)
        ax_e.semilogy(s['t'], np.maximum(s['err'], 1e-6) * 1e3, label=label)
        ax_p.plot(s['t'], s['plane'] * 1e3, label=label)
    x0 = next(iter(runs.values())).series['x'][0]
    ax3.plot([x0[0], x_d[0]], [x0[2], x_d[2]], [x0[1], x_d[1]], 'k:', label='straight line B-B\'')
    ax3.set(xlabel='x [m]', ylabel='z [m]', zlabel='y (up) [m]', title='end point B')
    ax3.legend(fontsize=7)
    ax_e.set(xlabel='time since motion onset [s]', ylabel='|x - x_d| [mm]',
             title='distance to the target')
    ax_p.set(xlabel='time since motion onset [s]', ylabel='distance from plane O-B-B\' [mm]',
             title='plane constraint')
    for x in (ax_e, ax_p):
        x.grid(True, alpha=0.3)
        x.legend(fontsize=7)
    return [_save(fig, out / 'paper001_reach.png')]


def plot_paper002(results: dict, out: Path) -> list:
    runs = {k: v for k, v in results.items() if k.startswith('paper002_')}
    if not runs:
        return []
    fig, ax = plt.subplots(1, len(runs) + 1, figsize=(5 * (len(runs) + 1), 4.5))
    for i, (name, f) in enumerate(sorted(runs.items())):
        s = f.series
        ax[i].plot(s['t_cmd'], s['tensions'])
        ax[i].axhline(f.values['tension_bound_min_n'], color='k', ls=':')
        ax[i].axhline(f.values['tension_bound_max_n'], color='k', ls=':')
        ax[i].set(xlabel='time [s]', ylabel='cable tension [N]',
                  title=f'tensions, {name.replace("paper002_", "")}')
        ax[i].legend([f'cable {j + 1}' for j in range(s['tensions'].shape[1])], fontsize=7)
        m = s['inside']
        ax[-1].plot(s['t_rel'][m], s['safety'][m, 0], label=f'{name.replace("paper002_", "")}')
    ax[-1].set(xlabel='time [s]', ylabel='shoulder force / 100 N', title='shoulder force safety index')
    for x in ax:
        x.grid(True, alpha=0.3)
    ax[-1].legend(fontsize=7)
    return [_save(fig, out / 'paper002_cables.png')]


def plot_can(results: dict, out: Path) -> list:
    runs = {k: v for k, v in results.items() if k.startswith('can_') or k == 'paper000_xz_pe'}
    if len(runs) < 2:
        return []
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for name, f in sorted(runs.items()):
        s = f.series
        m = s['inside']
        ax[0].plot(s['x_meas'][m, 0], s['x_meas'][m, 2], label=name)
        ax[1].plot(s['t'][m], s['err'][m] * 1e3, label=name)
    ax[0].set(xlabel='x [m]', ylabel='z [m]', aspect='equal', title='end point, X-Z circle')
    ax[1].set(xlabel='time [s]', ylabel='|measured - plan| [mm]', title='tracking error')
    for x in ax:
        x.grid(True, alpha=0.3)
        x.legend(fontsize=7)
    return [_save(fig, out / 'can_tracking.png')]


def markdown(table: list, images: list, notes: list, verdicts: list = ()) -> str:
    """The report: the verdict of every band, the results table against the papers, the plots.

    `verdicts` are (scenario, figure, value, band, passed) rows (demo/bands.py).
    """
    lines = ['# exo suite demo report', '',
             'Every figure comes from the bags under `bags/` (recorded by `bag_record` from the '
             'node processes), with the robot model for kinematics.', '']
    if verdicts:
        failed = [v for v in verdicts if not v[4]]
        lines += ['## Bands: ' + (f'{len(failed)} FAIL' if failed else 'every figure PASS'), '',
                  '| scenario | figure | this run | band | verdict |', '|---|---|---|---|---|']
        lines += [f'| {v[0]} | {v[1]} | {v[2]} | {v[3]} | {"PASS" if v[4] else "**FAIL**"} |'
                  for v in verdicts]
        lines += ['']
    lines += ['## Results against the papers', '',
              '| scenario | figure | this run | paper |', '|---|---|---|---|']
    lines += [f'| {r[0]} | {r[1]} | {r[2]} | {r[3]} |' for r in table]
    lines += ['', *notes, '']
    for img in images:
        lines += [f'![{img}]({img})', '']
    return '\n'.join(lines)
