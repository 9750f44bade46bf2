"""hardware_bridge cycle lateness: sim and CAN (six emulated EPOS4 at 500 Hz), quiet and under
two CPU hogs, each with and without real-time priority (exo_msgs_py.realtime).

Each backend and load runs the real HardwareBridge node (rclpy, its own process, a private ROS
domain on LOCALHOST) and records the start time of every bridge cycle for `--seconds`, first
with normal scheduling (after 1 s of start-up), then in the same process with real-time priority
(after 0.3 s at that priority); in mode can also the CAN cycle thread's own lateness (SYNC deadlines). A cycle is late
when it starts more than half a period after the previous one's slot (interval > 1.5 periods,
the bridge's own `late_cycles` rule). The hogs are two `python3 -c 'while True: pass'`
processes started and killed by this benchmark (2 cores here: they take both).

Baseline measured in the same run: an rclpy timer with an empty callback at the same rate,
quiet, normal scheduling. Figures: fraction of late cycles, p99 and max of the interval beyond
one period [ms], and the p99 as a ratio to the baseline's.

Usage: python benchmarks/bench_bridge_rt.py [--seconds 4] [--rate-hz 500] [--priority 50]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np

CHILD = r'''
import json, os, sys, time
import rclpy
from exo_msgs_py import realtime
kind, rate_hz, seconds, channel = sys.argv[1], float(sys.argv[2]), float(sys.argv[3]), sys.argv[5]
priorities = [int(p) for p in sys.argv[4].split(',')]
period = 1.0 / rate_hz
starts = []
if kind == 'baseline':
    rclpy.init()
    node = rclpy.create_node('bench_baseline')
    node.create_timer(period, lambda: starts.append(time.monotonic()))
    can_stats = None
else:
    from exo_hardware.nodes.hardware_bridge import HardwareBridge
    args = ['--ros-args', '-p', 'robot:=industrial6', '-p', f'rate_hz:={rate_hz}',
            '-p', 'diagnostics_period:=1.0', '-p', 'realtime_priority:=0']
    if kind == 'can':
        args += ['-p', 'mode:=can', '-p', 'emulate:=true', '-p', 'can.mode:=CST',
                 '-p', f'can.channel:={channel}', '-p', 'can.heartbeat_ms:=100']
    from exo_msgs_py.node import init
    init(args)
    node = HardwareBridge()
    cycle = node._cycle
    def timed():
        starts.append(time.monotonic())
        cycle()
    node._timers[0].callback = timed
    can_stats = getattr(node.backend, 'stats', None)
results = []
for i, priority in enumerate(priorities):
    text = realtime.apply(priority)
    deadline = time.monotonic() + (1.0 if i == 0 else 0.3)      # settle
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    starts.clear()
    if can_stats is not None:
        can_stats.lateness_s.clear(); can_stats.record = True
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    can_late = list(can_stats.lateness_s) if can_stats is not None else []
    if can_stats is not None:
        can_stats.record = False
    results.append({'starts': list(starts), 'can_lateness': can_late, 'realtime': text})
print(json.dumps(results), flush=True)
if kind != 'baseline':
    node.destroy_node()
rclpy.try_shutdown()
'''


def run(kind: str, rate_hz: float, seconds: float, priorities: list, domain: int) -> list:
    """One process of `kind`: a result per priority, measured in turn (0 first = normal)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain))
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    channel = f'bench_rt_{os.getpid()}_{domain}'
    out = subprocess.run([sys.executable, '-c', CHILD, kind, str(rate_hz), str(seconds),
                          ','.join(str(p) for p in priorities), channel], capture_output=True,
                         text=True, env=env, timeout=len(priorities) * seconds + 60)
    lines = [l for l in out.stdout.splitlines() if l.startswith('[')]
    if out.returncode != 0 or not lines:
        raise RuntimeError(f'{kind} run failed ({out.returncode}):\n{out.stderr[-3000:]}')
    return json.loads(lines[-1])


def figures(starts, period_s: float) -> dict:
    t = np.asarray(starts)
    if t.size < 3:
        return {'n': int(t.size), 'late': float('nan'), 'p99_ms': float('nan'),
                'max_ms': float('nan')}
    beyond = np.maximum(np.diff(t) - period_s, 0.0) * 1e3
    return {'n': int(t.size), 'late': float(np.mean(np.diff(t) > 1.5 * period_s)),
            'p99_ms': float(np.percentile(beyond, 99)), 'max_ms': float(beyond.max()),
            'hz': float((t.size - 1) / (t[-1] - t[0]))}


def lateness_figures(lateness_s, period_s: float) -> dict:
    a = np.asarray(lateness_s) * 1e3
    if a.size == 0:
        return {}
    return {'late': float(np.mean(a > 0.5 * period_s * 1e3)),
            'p99_ms': float(np.percentile(a, 99)), 'max_ms': float(a.max())}


class Hogs:
    """Two busy-loop processes (started and killed by this benchmark, by their pid)."""

    def __init__(self, n: int = 2) -> None:
        self.n = n
        self.procs: list = []

    def __enter__(self) -> 'Hogs':
        self.procs = [subprocess.Popen(['python3', '-c', 'while True: pass'])
                      for _ in range(self.n)]
        time.sleep(0.2)
        return self

    def __exit__(self, *exc) -> None:
        for p in self.procs:
            p.kill()
        for p in self.procs:
            p.wait(5)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=4.0)
    ap.add_argument('--rate-hz', type=float, default=500.0)
    ap.add_argument('--priority', type=int, default=50)
    args = ap.parse_args()
    period = 1.0 / args.rate_hz
    domain = 100 + os.getpid() % 90
    t0 = time.monotonic()
    base = figures(run('baseline', args.rate_hz, args.seconds, [0], domain)[0]['starts'], period)
    print(f'bridge cycle lateness at {args.rate_hz:g} Hz, {args.seconds:g} s per row; '
          f'baseline (empty rclpy timer, quiet, normal scheduling): late '
          f'{base["late"]:.2%}, p99 {base["p99_ms"]:.2f} ms, max {base["max_ms"]:.2f} ms',
          flush=True)
    header = (f'{"backend":8} {"load":6} {"rt":10} {"late":>7} {"p99 ms":>8} {"max ms":>8} '
              f'{"p99/base":>9} {"Hz":>7} | {"CAN thread late":>15} {"p99 ms":>7} {"max ms":>7}')
    print(header)
    rows = []
    for kind in ('sim', 'can'):
        for load in ('quiet', 'hogs'):
            prios = [0, args.priority]
            if load == 'hogs':
                with Hogs():
                    results = run(kind, args.rate_hz, args.seconds, prios, domain)
            else:
                results = run(kind, args.rate_hz, args.seconds, prios, domain)
            for prio, r in zip(prios, results):
                f = figures(r['starts'], period)
                c = lateness_figures(r['can_lateness'], period)
                rt = 'off' if prio == 0 else (f'FIFO {prio}' if r['realtime'].startswith(
                    'SCHED_FIFO') else 'refused')
                ratio = f['p99_ms'] / base['p99_ms'] if base['p99_ms'] > 0 else float('inf')
                can = (f'{c["late"]:>15.2%} {c["p99_ms"]:>7.2f} {c["max_ms"]:>7.2f}' if c
                       else f'{"-":>15} {"-":>7} {"-":>7}')
                print(f'{kind:8} {load:6} {rt:10} {f["late"]:>7.2%} {f["p99_ms"]:>8.2f} '
                      f'{f["max_ms"]:>8.2f} {ratio:>9.2f} {f.get("hz", 0):>7.1f} | {can}',
                      flush=True)
                rows.append((kind, load, prio, f, c, r['realtime']))
    warn = [r[5] for r in rows if r[2] and not r[5].startswith('SCHED_FIFO')]
    if warn:
        print(f'realtime: {warn[0]}')
    print(f'total {time.monotonic() - t0:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
