"""Shared fixtures: `ros` starts real node processes in a test-unique ROS domain."""
from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')

from ros_harness import RosHarness  # noqa: E402


@pytest.hookimpl(tryfirst=True, hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    rep = outcome.get_result()
    setattr(item, f'rep_{rep.when}', rep)


@pytest.fixture
def ros(request, tmp_path):
    """A RosHarness; on failure the started processes' logs are attached to the report."""
    harness = RosHarness(tmp_path)
    try:
        yield harness
    finally:
        harness.close()
        rep = getattr(request.node, 'rep_call', None)
        if rep is not None and rep.failed and harness.processes:
            request.node.add_report_section('teardown', 'node logs', harness.logs())
