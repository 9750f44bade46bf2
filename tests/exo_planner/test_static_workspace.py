"""Static workspace count and motor placement optimisation (paper 002, Sec. III-B)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from exo_planner.errors import PlannerInputError
from exo_planner.static_workspace import (MfuvGrid, StaticWorkspace, mfuv_points,
                                          optimize_motor_angles)

SMALL = MfuvGrid(n_radius=3, n_azimuth=7, n_elevation=7)
POOR = np.linspace(0.0, math.pi, 6)     # motors evenly spread over the cuff arc, in cable order


@pytest.fixture(scope='module')
def robot():
    from exo_description.model import load_robot
    return load_robot('cable4')


@pytest.fixture(scope='module')
def poor_workspace(robot):
    return StaticWorkspace(robot.with_motor_angles(POOR), grid=SMALL)


def test_default_grid_has_the_papers_4292_points_around_the_shoulder(robot):
    pts = mfuv_points(robot)
    assert pts.shape == (4292, 3)
    r = np.linalg.norm(pts, axis=1)
    assert r.min() == pytest.approx(0.40) and r.max() == pytest.approx(0.56)
    assert np.all(pts @ np.asarray(robot.anterior) >= -1e-12)        # in front of the shoulder


def test_count_matches_a_per_point_highs_lp(poor_workspace):
    from scipy.optimize import linprog
    ws = poor_workspace
    robot = ws.robot
    assert ws.points.reachable.all()
    expected = 0
    for q in ws.points.q:
        res = linprog(np.zeros(6), A_eq=robot.cable_jacobian(q), b_eq=robot.gravity_torque(q),
                      bounds=list(zip(robot.tension_min, robot.tension_max)), method='highs')
        expected += res.status == 0
    assert ws.count() == expected


def test_jacobians_for_new_angles_equal_a_rebuilt_robot(robot, poor_workspace):
    angles = np.array([0.2, 1.0, 2.9, 2.2, -0.3, 3.5])
    moved = robot.with_motor_angles(angles)
    jac = poor_workspace.jacobians(angles)
    for k, q in enumerate(poor_workspace.points.q[::10]):
        np.testing.assert_allclose(jac[10 * k], moved.cable_jacobian(q), atol=1e-12)


def test_optimised_placement_reaches_95_percent_from_a_poor_one(poor_workspace):
    res = optimize_motor_angles(poor_workspace, restarts=20, max_evaluations=300)
    assert res.count_before == poor_workspace.count()
    assert res.count_after >= 0.95 * res.total
    assert res.count_after > res.count_before
    sorted_angles = np.sort(res.angles_after_rad)
    assert np.all(np.diff(sorted_angles) >= 0.3 - 1e-9)
    assert sorted_angles[0] >= -math.pi / 4 - 1e-9 and sorted_angles[-1] <= 5 * math.pi / 4 + 1e-9


def test_cli_writes_counts_geometry_and_png_and_prints_before_after(tmp_path, capsys, robot):
    from exo_description.cable_geometry import load_cable_geometry
    from exo_planner.static_workspace_cli import main
    code = main(['--n-radius', '2', '--n-azimuth', '5', '--n-elevation', '5', '--restarts', '5',
                 '--max-evaluations', '60', '--output-dir', str(tmp_path), '--no-progress'])
    assert code == 0
    out = capsys.readouterr().out
    assert 'feasible before:' in out and 'feasible after:' in out
    counts = yaml.safe_load((tmp_path / 'counts.yaml').read_text())
    assert counts['test_points'] == 50
    assert counts['feasible_after'] >= counts['feasible_before']
    geom = load_cable_geometry(tmp_path / 'best_geometry.yaml')
    np.testing.assert_allclose(geom.motor_angles_rad, counts['motor_angles_after_rad'])
    assert geom.cable_names == robot.cable_names
    png = (tmp_path / 'static_workspace.png').read_bytes()
    assert png[:8] == b'\x89PNG\r\n\x1a\n' and len(png) > 10_000


def test_bad_arguments_raise(robot, poor_workspace):
    with pytest.raises(PlannerInputError, match='do not fit'):
        optimize_motor_angles(poor_workspace, bounds_rad=(0.0, 1.0), min_separation_rad=0.5)
    with pytest.raises(PlannerInputError, match='n_radius'):
        mfuv_points(robot, MfuvGrid(n_radius=0))
    from exo_description.model import load_robot
    with pytest.raises(PlannerInputError, match='not cable driven'):
        StaticWorkspace(load_robot('rehab4'), grid=SMALL)
