"""demo/analysis.py: the figures the demo report takes from a run."""
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'demo'))

from analysis import settling_time  # noqa: E402


def test_settling_time_is_when_the_error_stays_within_the_radius():
    t = np.arange(10) * 0.5
    # passes within 5 mm at t = 2.0, swings out to 20 mm, stays within from t = 3.5
    err = np.array([600, 300, 50, 8, 2, 12, 20, 4, 3, 1]) * 1e-3
    assert settling_time(t, err, 5e-3) == 3.5
    assert settling_time(t, err, 1e-3) == 4.5


def test_settling_time_ends_outside_or_starts_inside():
    t = np.arange(4) * 1.0
    assert np.isnan(settling_time(t, np.array([9.0, 1.0, 1.0, 9.0]), 5.0))
    assert settling_time(t, np.array([1.0, 2.0, 1.0, 0.5]), 5.0) == 0.0
