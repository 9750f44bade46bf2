"""CAN bridge: six emulated EPOS4 in CST at 500 Hz SYNC, 1 RPDO + 1 TPDO each, on the virtual bus.

This is 84 % of a real 1 Mbit/s bus (limit about 597 Hz, reference sheet §4.2); the virtual bus
has no bit timing, so the figures measure the Python side: the backend's cycle thread (RPDOs +
SYNC per cycle on absolute deadlines), its receive thread, and a caller thread that, like the
hardware_bridge node, does write() + read() + poll() every cycle. The emulated drives run in
the same process (their CPU is reported separately).

Figures: achieved cycle rate over nominal (cycle thread, SYNCs seen by the drives, TPDOs
received), late cycles (start more than half a period after its slot), the longest streak of
late cycles, lateness median / p99, CPU use of the bridge threads and of the emulator.
Baseline measured in the same run: the same sleep-until-deadline loop with an empty body.

The drives and the master exchange heartbeats every `--heartbeat-ms` (a drive is lost after
2.5 periods): on an overloaded machine the whole process stalls, and the supervision then trips
(reported at the end) exactly as it would for a real silent drive.

`--realtime-priority 50` runs every thread of the process (bus, emulator, caller) at
SCHED_FIFO 50, as the hardware_bridge does by default; `--hogs 2` starts two busy-looping
processes at normal priority for the run; `--mode CSP` runs the drives in CSP.

Usage: python benchmarks/bench_can.py [--seconds 60] [--rate-hz 500] [--heartbeat-ms 100]
       [--mode CST|CSP] [--realtime-priority 0..99] [--hogs N]
"""
from __future__ import annotations

import argparse
import dataclasses
import itertools
import subprocess
import sys
import threading
import time

import numpy as np

from exo_hardware.backend import ActuatorCommand
from exo_hardware.can_backend import CanBackend
from exo_hardware.epos4 import load_drive_table
from exo_msgs_py import realtime


def thread_cpu_s(thread: threading.Thread) -> float:
    """CPU time [s] a thread has used so far (0 if it is gone)."""
    try:
        return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
    except (OSError, TypeError, ProcessLookupError):
        return 0.0


def streak(late: np.ndarray) -> int:
    """Longest run of consecutive True values."""
    best = run = 0
    for value in late:
        run = run + 1 if value else 0
        best = max(best, run)
    return best


def baseline(rate_hz: float, seconds: float) -> np.ndarray:
    """Lateness [s] of an empty sleep-until-deadline loop, the scheduler the cycle thread uses."""
    period = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    lateness = np.empty(n)
    next_s = time.monotonic()
    for k in range(n):
        lateness[k] = time.monotonic() - next_s
        next_s += period
        delay = next_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return lateness[1:]


def describe(name: str, lateness: np.ndarray, period: float, wall_s: float, cycles: int,
             rate_hz: float) -> dict:
    late = lateness > 0.5 * period
    figures = dict(rate_ratio=cycles / wall_s / rate_hz, late=int(late.sum()),
                   late_fraction=float(late.mean()) if late.size else 0.0,
                   streak=streak(late), median_ms=float(np.median(lateness)) * 1e3,
                   p99_ms=float(np.percentile(lateness, 99)) * 1e3)
    print(f'{name:>9}: rate {figures["rate_ratio"]:.4f} x nominal, late cycles '
          f'{figures["late"]} of {len(lateness)} ({100 * figures["late_fraction"]:.2f} %), '
          f'longest late streak {figures["streak"]}, lateness median '
          f'{figures["median_ms"]:.3f} ms p99 {figures["p99_ms"]:.3f} ms')
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0)
    parser.add_argument('--rate-hz', type=float, default=500.0)
    parser.add_argument('--heartbeat-ms', type=int, default=100)
    parser.add_argument('--switch-interval-ms', type=float, default=None,
                        help='sys.setswitchinterval for this run (GIL hand-over; default 5 ms)')
    parser.add_argument('--mode', choices=('CST', 'CSP'), default='CST')
    parser.add_argument('--realtime-priority', type=int, default=0)
    parser.add_argument('--hogs', type=int, default=0, help='busy processes during the run')
    args, _ = parser.parse_known_args()
    rate, seconds = args.rate_hz, args.seconds
    if args.switch_interval_ms is not None:
        sys.setswitchinterval(args.switch_interval_ms / 1000.0)
    period = 1.0 / rate
    drives = [dataclasses.replace(d, mode=args.mode) for d in load_drive_table('industrial6')]
    print(f'six emulated EPOS4, {args.mode}, {rate:.0f} Hz SYNC, 1 RPDO + 1 TPDO each, {seconds:.0f} s, '
          f'GIL switch interval {sys.getswitchinterval() * 1e3:.2f} ms')

    base_s = min(seconds, 10.0)
    base = baseline(rate, base_s)
    base_fig = describe('baseline', base, period, base_s, len(base) + 1, rate)

    backend = CanBackend(drives, interface='virtual', channel=f'bench_can_{time.time_ns()}',
                         cycle_hz=rate, heartbeat_ms=args.heartbeat_ms, emulate=True,
                         tpdo_count=1)
    backend.open()
    hogs = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
            for _ in range(args.hogs)]
    try:
        if args.realtime_priority:
            print(f'   realtime: {realtime.apply(args.realtime_priority)}; {args.hogs} hogs')
        backend.enable()
        tpdos = itertools.count()
        backend.network.subscribe(0x181, lambda *a: next(tpdos))
        bridge_threads = [backend._thread] + [
            t for t in backend.network.notifier._readers if isinstance(t, threading.Thread)]
        emulator_threads = [backend.emulator._thread] + [
            t for net, _ in backend.emulator._groups for t in net.notifier._readers
            if isinstance(t, threading.Thread)]
        caller = threading.current_thread()
        cpu0 = [thread_cpu_s(t) for t in bridge_threads]
        emu0 = [thread_cpu_s(t) for t in emulator_threads]
        caller0 = time.thread_time()
        proc0 = time.process_time()
        sync0, tpdo0 = backend.emulator.sync_count, next(tpdos)
        backend.stats.lateness_s.clear()
        backend.stats.record = True
        cycles0 = backend.stats.cycles
        t0 = time.monotonic()
        k = 0
        names = backend.names
        hold = backend.read().position.copy()
        while True:
            now = time.monotonic()
            if now - t0 >= seconds:
                break
            wave = np.sin(2 * np.pi * 0.5 * (now - t0) + np.arange(6))
            backend.write(ActuatorCommand(names, effort=0.5 * wave) if args.mode == 'CST' else
                          ActuatorCommand(names, position=hold + 0.01 * wave))
            backend.read()
            backend.poll(now)
            k += 1
            delay = t0 + k * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        wall = time.monotonic() - t0
        backend.stats.record = False
        cycles = backend.stats.cycles - cycles0
        lateness = np.array(backend.stats.lateness_s)
        bridge_cpu = sum(thread_cpu_s(t) - c for t, c in zip(bridge_threads, cpu0))
        caller_cpu = time.thread_time() - caller0
        emu_cpu = sum(thread_cpu_s(t) - c for t, c in zip(emulator_threads, emu0))
        proc_cpu = time.process_time() - proc0
        syncs = backend.emulator.sync_count - sync0
        tpdo_count = next(tpdos) - tpdo0 - 1
        state = backend.state
        faults = backend.fault_reason
    finally:
        for h in hogs:
            h.kill()
        backend.close()
    fig = describe('bridge', lateness, period, wall, cycles, rate)
    print(f'   drives: SYNC received {syncs / wall / rate:.4f} x nominal, TPDOs of node 1 '
          f'{tpdo_count / wall / rate:.4f} x nominal; state at the end {state.name}'
          + (f' ({faults})' if faults else ''))
    print(f'      CPU: bridge threads (cycle + receive) {100 * bridge_cpu / wall:.1f} %, caller '
          f'(write/read/poll at {rate:.0f} Hz) {100 * caller_cpu / wall:.1f} %, bridge total '
          f'{100 * (bridge_cpu + caller_cpu) / wall:.1f} % of one core; emulator '
          f'{100 * emu_cpu / wall:.1f} %; whole process {100 * proc_cpu / wall:.1f} %')
    ratio = fig['p99_ms'] / base_fig['p99_ms'] if base_fig['p99_ms'] > 0 else float('inf')
    print(f'    ratio: bridge / baseline lateness p99 {ratio:.2f}, late fraction '
          f'{100 * fig["late_fraction"]:.2f} % vs {100 * base_fig["late_fraction"]:.2f} %')


if __name__ == '__main__':
    main()
