"""Crash safety: bag_record killed with SIGKILL at random moments, 20 times per storage.

One publisher sends joint_states at 500 Hz (sequence in header.frame_id, publish stamps kept
by the publisher); recorders with a 0.25 s flush interval start, subscribe, and are killed
0.5-2 s later, five at a time. After bag_repair each bag must be a gap-free run of sequence
numbers (from SETTLE_S after its first message) that holds every message published more
than BOUND_S before the kill.
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from bag_helpers import read_seqs, start_publisher, stop_publisher

from exo_msgs_py.bag import bag_info, repair_bag

VENV_LIB = Path(sys.executable).parent.parent / 'lib' / 'exo_msgs_py'
KILLS = 20
PARALLEL = 5
FLUSH_INTERVAL_S = 0.25
# flush interval + margin for the DDS backlog of a recorder starved of CPU (five recorders start
# at once on this loaded 2-core VM; the measured worst age of a lost message is printed)
BOUND_S = FLUSH_INTERVAL_S + 1.25
SETTLE_S = 0.1


class _Run:
    def __init__(self, index: int, tmp: Path, storage: str, env: dict) -> None:
        self.bag = tmp / f'kill{index:02d}'
        self.log = tmp / f'kill{index:02d}.log'
        self.proc = subprocess.Popen(
            [str(VENV_LIB / 'bag_record'), 'joint_states', '-o', str(self.bag), '-s', storage,
             '--flush-interval', str(FLUSH_INTERVAL_S)],
            env=env, stdout=open(self.log, 'wb'), stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL, start_new_session=True)
        self.subscribed_ns = None
        self.kill_at = None
        self.kill_ns = None

    def poll(self, rng: random.Random) -> bool:
        """Advance; True once killed."""
        if self.kill_ns is not None:
            return True
        if self.subscribed_ns is None:
            if self.proc.poll() is not None:
                raise AssertionError(f'recorder exited early:\n{self.log.read_text()}')
            if "Subscribed to topic '/joint_states'" in self.log.read_text(errors='replace'):
                self.subscribed_ns = time.time_ns()
                self.kill_at = time.monotonic() + rng.uniform(0.5, 2.0)
            return False
        if time.monotonic() >= self.kill_at:
            self.kill_ns = time.time_ns()
            os.kill(self.proc.pid, signal.SIGKILL)
            self.proc.wait(10.0)
            return True
        return False


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_sigkilled_recorder_keeps_everything_older_than_the_flush_bound(ros, tmp_path, storage):
    rng = random.Random(f'kill-{storage}')
    pub_log = tmp_path / 'publisher.log'
    stamps_file = tmp_path / 'stamps.txt'
    pub = start_publisher(ros.env, pub_log, '--rate-hz', '500', '--stamps-out', str(stamps_file))
    runs, active = [], []
    try:
        deadline = time.monotonic() + 120.0
        while len(runs) < KILLS or active:
            while len(active) < PARALLEL and len(runs) < KILLS:
                run = _Run(len(runs), tmp_path, storage, ros.env)
                runs.append(run)
                active.append(run)
            active = [r for r in active if not r.poll(rng)]
            assert time.monotonic() < deadline, 'kill runs took too long'
            time.sleep(0.005)
    finally:
        for r in runs:
            if r.proc.poll() is None:
                r.proc.kill()
                r.proc.wait(5.0)
        sent = stop_publisher(pub, pub_log)
    stamps = [int(x) for x in stamps_file.read_text().split()]
    assert len(stamps) == sent > 0

    bound_ns = int(BOUND_S * 1e9)
    checked = 0
    lost_age_s = []   # age at the kill of the oldest message that was lost
    for r in runs:
        assert r.proc.returncode == -signal.SIGKILL
        assert not (r.bag / 'metadata.yaml').exists()
        report = repair_bag(r.bag)
        rows = read_seqs(r.bag)
        assert report.message_count == len(rows) == bag_info(r.bag).message_count
        # A reliable volatile reader that has just matched may miss a sample or two while the
        # DDS handshake completes; judge the stream from SETTLE_S after its first message.
        seqs = [s for s, _, ts in rows if ts >= rows[0][2] + SETTLE_S * 1e9] if rows else []
        if seqs:
            assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), f'{r.bag}: gap'
            first = seqs[0]
        else:   # nothing flushed: then nothing may have been published long enough before
            first = next((s for s, t in enumerate(stamps) if t > r.subscribed_ns + 1e9), sent)
        required = [s for s in range(first, sent) if stamps[s] < r.kill_ns - bound_ns]
        missing = sorted(set(required) - set(seqs))
        assert not missing, (f'{r.bag}: {len(missing)} messages older than {BOUND_S} s lost '
                             f'(first {missing[:3]}); kept {len(seqs)}')
        checked += len(required)
        last = rows[-1][0] + 1 if rows else first
        if last < sent:
            lost_age_s.append((r.kill_ns - stamps[last]) * 1e-9)
    kept = [bag_info(r.bag).message_count for r in runs]
    assert sum(kept) > 0
    print(f'{storage}: {KILLS} kills, kept {sum(kept)} messages (min {min(kept)}, '
          f'max {max(kept)} per bag), {checked} of them older than the {BOUND_S} s bound; age '
          f'of the oldest lost message median {np.median(lost_age_s):.3f} s, max '
          f'{max(lost_age_s):.3f} s (flush interval {FLUSH_INTERVAL_S} s)')
    assert checked > 0
