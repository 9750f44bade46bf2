"""The band every scenario's figures must stay in: one table for `make demo`, the e2e tests
and the offline closed-loop margin test, so that "passes" means the same everywhere.

A band is (figure, bound, where the bound comes from). Every scenario also has the loop-health
bands: no joint above its URDF velocity limit, and efforts at the URDF limit for at most a few
consecutive controller cycles; an arm that flails fails whatever its final error.
"""
from __future__ import annotations

import fnmatch
import math
from dataclasses import dataclass
from typing import Iterable

__all__ = ['Band', 'HEALTH', 'BANDS', 'bands_for', 'judge', 'failures']


@dataclass(frozen=True)
class Band:
    figure: str
    bound: float
    source: str
    upper: bool = True          # value <= bound (else value >= bound)

    def passes(self, value) -> bool:
        if isinstance(value, bool) or isinstance(self.bound, bool):
            return bool(value) == bool(self.bound)
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return False
        return value <= self.bound if self.upper else value >= self.bound

    def text(self) -> str:
        if isinstance(self.bound, bool):
            return f'{self.figure} is {"true" if self.bound else "false"}'
        return f'{self.figure} {"<=" if self.upper else ">="} {self.bound:g}'


HEALTH = (
    Band('max_velocity_ratio', 1.0, 'no joint above its URDF velocity limit'),
    Band('saturated_run_cycles', 3, 'efforts at the URDF limits for at most 3 cycles in a row'),
)

# scenario name pattern -> its own bands (the first matching pattern wins)
BANDS = {
    'paper000_*': (Band('tracking_error_after_1s_mm', 5.0, 'ZD circle within 5 mm after 1 s'),),
    'paper001_vsdh_constraint': (
        Band('final_error_mm', 5.0, 'paper 001 Eq. 19: target reached (suite: 5 mm)'),
        Band('plane_distance_max_mm', 10.0, 'paper 001 Eq. 19: path in the plane O-B-B\' '
                                           '(suite: 10 mm)')),
    'paper001_vsdh_none': (
        Band('final_error_mm', 5.0, 'paper 001 Eq. 51: target reached (suite: 5 mm)'),),
    'paper001_sndf': (
        Band('final_error_mm', 10.0, 'paper 001 Eq. 50: target reached (suite: 10 mm)'),),
    'paper002_pd_gravity': (
        Band('joint_error_max_rad', 0.1, 'paper 002 Eq. 11 PD+gravity: tracks, slower than '
                                         'computed torque (suite: 0.1 rad)'),),
    'paper002_*': (
        Band('joint_error_max_rad', 0.05, 'paper 002 Fig. 8: tracks (suite: 0.05 rad)'),
        Band('tensions_within_bounds', True, 'paper 002: 0 <= T <= Tmax')),
    'can_ppm': (Band('tracking_error_after_1s_mm', 20.0,
                     'PPM at 20 Hz (paper 000 experiment): within 20 mm after 1 s'),),
    'can_csp': (Band('tracking_error_after_1s_mm', 5.0, 'CSP: as the sim, 5 mm after 1 s'),),
    'hold_*': (Band('hold_drift_max_rad', 0.1, 'the hold law keeps a pushed arm within 0.1 rad'),),
}


def bands_for(scenario: str) -> tuple:
    """The scenario's own bands followed by the loop-health bands."""
    for pattern, own in BANDS.items():
        if fnmatch.fnmatchcase(scenario, pattern):
            return tuple(own) + HEALTH
    return HEALTH


def judge(scenario: str, values: dict) -> list:
    """[(band, value, passed)] for every band of the scenario (a missing figure fails)."""
    return [(b, values.get(b.figure), b.passes(values.get(b.figure)))
            for b in bands_for(scenario)]


def failures(scenario: str, values: dict) -> list:
    """Human-readable failures, e.g. 'plane_distance_max_mm = 12.3 (band <= 10)'; [] = pass."""
    out = []
    for band, value, ok in judge(scenario, values):
        if not ok:
            shown = f'{value:.4g}' if isinstance(value, float) else repr(value)
            out.append(f'{band.figure} = {shown} (band: {band.text()}; {band.source})')
    return out


def all_failures(results: Iterable[tuple]) -> dict:
    """{scenario: failures} for (scenario, values) pairs that fail a band."""
    return {name: f for name, values in results if (f := failures(name, values))}
