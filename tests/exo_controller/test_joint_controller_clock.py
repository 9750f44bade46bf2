"""The joint_controller maps ROS stamps onto its monotonic loop time with adjacent clock reads,
so a stall while it decodes a plan does not shift the plan (it once shifted a ZD circle by 70 ms,
6.4 mm off its plan)."""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import pytest

import exo_controller.nodes.joint_controller as jc
from exo_msgs_py.conversions import arrays_to_trajectory

STALL_S = 0.05


class _Clock:
    """ROS time = system time; the first `stalls` reads are preceded by a stall (a preemption)."""

    def __init__(self, stalls: int) -> None:
        self.stalls = stalls

    def now(self):
        if self.stalls > 0:
            self.stalls -= 1
            time.sleep(STALL_S)
        return SimpleNamespace(nanoseconds=time.time_ns())


def _true_offset_s() -> float:
    return min((time.monotonic() - time.time() for _ in range(5)), key=abs)


def _controller(stalls: int) -> SimpleNamespace:
    node = SimpleNamespace(get_clock=lambda: clock, names=('a', 'b'), loop=None)
    clock = _Clock(stalls)
    node._monotonic_minus_ros_s = lambda: jc.JointController._monotonic_minus_ros_s(node)
    return node


def test_a_stall_between_two_clock_reads_does_not_enter_the_offset():
    node = _controller(stalls=1)
    assert jc.JointController._monotonic_minus_ros_s(node) == pytest.approx(_true_offset_s(),
                                                                          abs=0.005)


def test_a_plan_decoded_during_a_stall_keeps_its_start(monkeypatch):
    """The plan's start on the loop time base is its stamp plus the true offset, although the
    decode took STALL_S."""
    decode = jc.trajectory_to_arrays
    monkeypatch.setattr(jc, 'trajectory_to_arrays',
                        lambda msg, names: (time.sleep(STALL_S), decode(msg, names))[1])
    seen = []
    node = _controller(stalls=0)
    node.loop = SimpleNamespace(set_reference=seen.append, reference_error='')
    node.get_logger = lambda: SimpleNamespace(info=lambda *a, **k: None,
                                              error=lambda *a, **k: None)
    stamp_ns = time.time_ns() + 500_000_000
    msg = arrays_to_trajectory(('a', 'b'), np.array([0.0, 1.0]), np.zeros((2, 2)),
                               stamp_ns=stamp_ns)
    jc.JointController._on_trajectory(node, msg, {})
    assert len(seen) == 1
    assert seen[0].start_s == pytest.approx(stamp_ns * 1e-9 + _true_offset_s(), abs=0.005)
