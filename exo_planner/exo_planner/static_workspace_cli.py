"""`static_workspace`: count and optimise a cable-driven arm's static workspace (paper 002 III-B).

Offline tool. Writes into --output-dir:
- `counts.yaml`: test points, unreachable points, feasible points before and after the motor
  placement optimisation, both sets of motor angles, evaluations and times;
- `best_geometry.yaml`: the robot's cable geometry with the optimised motor angles (load it with
  `load_robot(urdf, cable_geometry=...)`);
- `static_workspace.png`: feasible (red) and infeasible (black) test points before and after,
  overhead and side views, like paper 002 Fig. 5.

Example: `static_workspace --robot cable4 --output-dir /tmp/ws` (the default grid has 4292
points as in the paper; `--n-radius 3 --n-azimuth 7 --n-elevation 7` for a quick look).
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np
import yaml

from .errors import PlannerError
from .static_workspace import (MfuvGrid, PlacementResult, StaticWorkspace, _frame_vectors,
                               optimize_motor_angles)

__all__ = ['main', 'geometry_to_dict', 'write_outputs', 'plot_workspace']


def geometry_to_dict(geometry, motor_angles_rad: Optional[Sequence[float]] = None) -> dict:
    """A `CableGeometry` as the YAML mapping `exo_description` reads (optionally new angles)."""
    cuff = geometry.cuff
    angles = geometry.motor_angles_rad if motor_angles_rad is None else motor_angles_rad
    return {
        'shoulder_cuff': {'frame': cuff.frame, 'center_m': [float(x) for x in cuff.center_m],
                          'radius_m': float(cuff.radius_m),
                          'axis_a': [float(x) for x in cuff.axis_a],
                          'axis_b': [float(x) for x in cuff.axis_b]},
        'motor_angles_rad': [round(float(a), 6) for a in angles],
        'cables': [{'name': c.name, 'motor': int(c.motor),
                    'route': [{'frame': p.frame, 'position_m': [float(x) for x in p.position_m]}
                              for p in c.route],
                    'tension_min_n': float(c.tension_min_n),
                    'tension_max_n': float(c.tension_max_n)} for c in geometry.cables],
    }


def plot_workspace(robot, points_m: np.ndarray, reachable: np.ndarray, feasible_before: np.ndarray,
                   feasible_after: np.ndarray, counts: tuple, path: Path) -> None:
    """PNG of feasible / infeasible points before and after (paper 002 Fig. 5 style)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fwd, lat, up = _frame_vectors(robot)
    x, y, z = points_m @ fwd, points_m @ lat, points_m @ up
    fig, axes = plt.subplots(2, 2, figsize=(10, 9), constrained_layout=True)
    for row, (feasible, label, count) in enumerate(
            ((feasible_before, 'before optimisation', counts[0]),
             (feasible_after, 'after optimisation', counts[1]))):
        infeasible = reachable & ~feasible
        for col, (h, v, hl, vl, view) in enumerate(
                ((x, y, 'forward [m]', 'lateral (outward) [m]', 'overhead view'),
                 (x, z, 'forward [m]', 'up [m]', 'side view'))):
            ax = axes[row, col]
            ax.scatter(h[feasible], v[feasible], s=6, c='red', label='feasible')
            ax.scatter(h[infeasible], v[infeasible], s=6, c='black', label='infeasible')
            if np.any(~reachable):
                ax.scatter(h[~reachable], v[~reachable], s=6, c='0.7', marker='x',
                           label='unreachable')
            ax.scatter([0.0], [0.0], s=40, c='tab:blue', marker='+', label='shoulder')
            ax.set_xlabel(hl)
            ax.set_ylabel(vl)
            ax.set_aspect('equal')
            ax.set_title(f'{label}, {view}: {count} of {len(points_m)} feasible')
            ax.legend(loc='best', fontsize=7)
    fig.suptitle(f'{robot.name}: static workspace over the MFUV (red feasible, black infeasible)')
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(out_dir: Path, robot, workspace: StaticWorkspace, result: PlacementResult,
                  grid: MfuvGrid, times: dict) -> dict:
    """Write counts.yaml, best_geometry.yaml and static_workspace.png; return the counts."""
    out_dir.mkdir(parents=True, exist_ok=True)
    counts = {
        'robot': robot.name,
        'test_points': result.total,
        'unreachable_points': result.unreachable,
        'feasible_before': result.count_before,
        'feasible_after': result.count_after,
        'share_before': round(result.count_before / result.total, 4),
        'share_after': round(result.count_after / result.total, 4),
        'motor_angles_before_rad': [round(float(a), 6) for a in result.angles_before_rad],
        'motor_angles_after_rad': [round(float(a), 6) for a in result.angles_after_rad],
        'evaluations': result.evaluations,
        'grid': {'radius_m': list(grid.radius_m), 'azimuth_deg': list(grid.azimuth_deg),
                 'elevation_deg': list(grid.elevation_deg), 'n_radius': grid.n_radius,
                 'n_azimuth': grid.n_azimuth, 'n_elevation': grid.n_elevation},
        'times_s': {k: round(v, 3) for k, v in times.items()},
    }
    (out_dir / 'counts.yaml').write_text(yaml.safe_dump(counts, sort_keys=False))
    geom = geometry_to_dict(robot.cable_geometry, result.angles_after_rad)
    header = (f'# {robot.name} cable geometry with the motor angles optimised by static_workspace\n'
              f'# ({result.count_before} -> {result.count_after} of {result.total} MFUV points '
              'statically feasible)\n')
    (out_dir / 'best_geometry.yaml').write_text(header + yaml.safe_dump(geom, sort_keys=False))
    plot_workspace(robot, workspace.points.points_m, workspace.points.reachable,
                   result.feasible_before, result.feasible_after,
                   (result.count_before, result.count_after), out_dir / 'static_workspace.png')
    return counts


def _parser() -> argparse.ArgumentParser:
    d = MfuvGrid()
    p = argparse.ArgumentParser(prog='static_workspace', description=__doc__.split('\n')[0])
    p.add_argument('--robot', default='cable4', help='robot name or URDF path (default cable4)')
    p.add_argument('--geometry', help='cable geometry YAML (default: the robot\'s own)')
    p.add_argument('--output-dir', default='static_workspace_out', type=Path)
    p.add_argument('--radius', nargs=2, type=float, default=d.radius_m, metavar=('MIN', 'MAX'),
                   help='wrist distance from the shoulder [m]')
    p.add_argument('--azimuth', nargs=2, type=float, default=d.azimuth_deg, metavar=('MIN', 'MAX'),
                   help='from forward toward lateral [deg]')
    p.add_argument('--elevation', nargs=2, type=float, default=d.elevation_deg,
                   metavar=('MIN', 'MAX'), help='above the horizontal [deg]')
    p.add_argument('--n-radius', type=int, default=d.n_radius)
    p.add_argument('--n-azimuth', type=int, default=d.n_azimuth)
    p.add_argument('--n-elevation', type=int, default=d.n_elevation)
    p.add_argument('--arc', nargs=2, type=float, default=(-math.pi / 4, 5 * math.pi / 4),
                   metavar=('MIN', 'MAX'), help='motor angles allowed on the cuff [rad]')
    p.add_argument('--min-separation', type=float, default=0.3,
                   help='smallest angle between two motors [rad]')
    p.add_argument('--restarts', type=int, default=40)
    p.add_argument('--max-evaluations', type=int, default=600)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--no-optimize', action='store_true', help='only count the given placement')
    p.add_argument('--no-progress', action='store_true', help='no progress bars')
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    args = _parser().parse_args(argv)
    try:
        from tqdm import tqdm
        progress = None if args.no_progress else tqdm
        from exo_description import load_robot
        robot = load_robot(args.robot, cable_geometry=args.geometry)
        grid = MfuvGrid(radius_m=tuple(args.radius), azimuth_deg=tuple(args.azimuth),
                        elevation_deg=tuple(args.elevation), n_radius=args.n_radius,
                        n_azimuth=args.n_azimuth, n_elevation=args.n_elevation)
        t0 = time.perf_counter()
        workspace = StaticWorkspace(robot, grid=grid, progress=progress)
        t1 = time.perf_counter()
        count_before = workspace.count()
        t2 = time.perf_counter()
        if args.no_optimize:
            f = workspace.feasible(workspace.angles0)
            result = PlacementResult(
                angles_before_rad=workspace.angles0, angles_after_rad=workspace.angles0,
                count_before=count_before, count_after=count_before,
                total=len(workspace.points.points_m),
                unreachable=int(np.count_nonzero(~workspace.points.reachable)), evaluations=1,
                feasible_before=f, feasible_after=f)
        else:
            result = optimize_motor_angles(
                workspace, bounds_rad=tuple(args.arc), min_separation_rad=args.min_separation,
                restarts=args.restarts, max_evaluations=args.max_evaluations, seed=args.seed,
                progress=progress)
        t3 = time.perf_counter()
        counts = write_outputs(args.output_dir, robot, workspace, result, grid,
                               {'inverse_kinematics_and_setup': t1 - t0, 'one_count': t2 - t1,
                                'optimisation': t3 - t2})
    except (PlannerError, ValueError, OSError) as err:
        print(f'static_workspace: {err}', file=sys.stderr)
        return 1
    print(f'{robot.name}: {counts["test_points"]} test points '
          f'({counts["unreachable_points"]} unreachable)')
    print(f'feasible before: {counts["feasible_before"]} ({100 * counts["share_before"]:.1f} %)')
    print(f'feasible after:  {counts["feasible_after"]} ({100 * counts["share_after"]:.1f} %)')
    print(f'motor angles before [rad]: {counts["motor_angles_before_rad"]}')
    print(f'motor angles after  [rad]: {counts["motor_angles_after_rad"]}')
    print(f'one count: {1000 * counts["times_s"]["one_count"]:.1f} ms; wrote '
          f'{args.output_dir}/counts.yaml, best_geometry.yaml, static_workspace.png')
    return 0


if __name__ == '__main__':
    sys.exit(main())
