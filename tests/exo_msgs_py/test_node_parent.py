"""A suite node stops when the process that started it dies (`exo_msgs_py.node.stop_with_parent`):
a SIGKILLed or SIGTERMed `ros2 run` / `ros2 launch` leaves no node running on as an orphan."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_harness import find_executable, pick_domain_id, ros_env

from exo_msgs_py.node import stop_with_parent

# stands in for `ros2 run`: starts the node as its child, prints the child's pid, waits
WRAPPER = ('import subprocess, sys, time\n'
           'p = subprocess.Popen(sys.argv[2:], stdout=open(sys.argv[1], "wb"), '
           'stderr=subprocess.STDOUT)\n'
           'print(p.pid, flush=True)\n'
           'time.sleep(600)\n')


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != 'Z'


def _wait(condition, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f'timed out after {timeout_s} s waiting for {what}')
        time.sleep(0.05)


def test_stop_with_parent_is_available_here():
    assert stop_with_parent() is True      # the pytest process: its parent outlives the test


@pytest.mark.ros
@pytest.mark.parametrize('sig', [signal.SIGKILL, signal.SIGTERM])
def test_a_node_stops_cleanly_when_its_launcher_dies(tmp_path, sig):
    log = tmp_path / 'node.log'
    exe = find_executable('exo_description', 'description_publisher')
    wrapper = subprocess.Popen(
        [sys.executable, '-c', WRAPPER, str(log), str(exe), '--ros-args', '-p', 'robot:=rehab4'],
        env=ros_env(pick_domain_id()), stdout=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        child = int(wrapper.stdout.readline())
        _wait(lambda: 'publishing rehab4' in log.read_text(errors='replace'), 60.0,
              'the node to come up')
        wrapper.send_signal(sig)
        wrapper.wait(10.0)
        _wait(lambda: not _alive(child), 30.0, f'node {child} to stop after its parent')
    finally:
        if wrapper.poll() is None:
            wrapper.kill()
        try:
            os.killpg(wrapper.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    text = log.read_text(errors='replace')
    assert 'Traceback' not in text, text
