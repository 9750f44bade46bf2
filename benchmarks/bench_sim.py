"""Sim loopback at 1 kHz: achieved cycle rate over nominal, late steps, cost per cycle.

Each cycle does what the bridge does with the sim: write a validated effort command (gravity
compensation plus a small sine, so the arm moves), poll (integrates the physics at physics_hz),
read. The cycles run on absolute deadlines (k * period, no skipping), so a stall shows up as late
steps and a lower achieved rate. Baseline measured in the same run: the same loop with an empty
body (what the timer and this VM give at 1 kHz without physics).

Target: the cycle cost median at most 40 % of the period for every robot (PASS/FAIL). The cost
is wall time; the thread's CPU time per cycle is printed beside it (wall well above CPU: the
machine was busy with other processes during the run).

Usage: python benchmarks/bench_sim.py [--seconds 5] [--rate-hz 1000] [--robot rehab4 ...] [--soak]
(--soak: 60 s per run)
"""
from __future__ import annotations

import argparse
import math
import time

import numpy as np
from exo_description import load_robot

from exo_hardware.backend import BridgeState
from exo_hardware.commands import CommandGate, CommandValidator, cable_limits, joint_limits
from exo_hardware.sim import SimBackend, SimConfig


def run_loop(body, rate_hz: float, seconds: float) -> dict:
    """Run `body(now_s)` on absolute deadlines; timing figures of the run."""
    period = 1.0 / rate_hz
    n = int(round(seconds * rate_hz))
    starts = np.empty(n)
    costs = np.empty(n)
    cpu = np.empty(n)
    t0 = time.monotonic() + 0.01
    for k in range(n):
        deadline = t0 + k * period
        while True:
            now = time.monotonic()
            if now >= deadline:
                break
            if deadline - now > 0.002:
                time.sleep(deadline - now - 0.001)
        starts[k] = now
        cpu0 = time.thread_time()
        body(now)
        costs[k] = time.monotonic() - now
        cpu[k] = time.thread_time() - cpu0
    elapsed = time.monotonic() - t0
    lateness = starts - (t0 + np.arange(n) * period)
    late = lateness > period
    streak, best = 0, 0
    for flag in late:
        streak = streak + 1 if flag else 0
        best = max(best, streak)
    return {'achieved_hz': n / elapsed, 'nominal_hz': rate_hz, 'cycles': n,
            'late': int(late.sum()), 'longest_late_streak': best,
            'cost_median_us': float(np.median(costs) * 1e6),
            'cost_p99_us': float(np.percentile(costs, 99) * 1e6),
            'cpu_median_us': float(np.median(cpu) * 1e6),
            'lateness_p99_ms': float(np.percentile(lateness, 99) * 1e3),
            'lateness_max_ms': float(lateness.max() * 1e3)}


def sim_body(robot_name: str):
    robot = load_robot(robot_name)
    q0 = 0.5 * (robot.lower + robot.upper)
    sim = SimBackend(robot, SimConfig(), initial_positions=q0)
    limits = cable_limits(robot) if sim.cable_driven else joint_limits(robot)
    gate = CommandGate(CommandValidator(limits, sim.interfaces), sim)
    sim.open()
    sim.enable()
    assert sim.state is BridgeState.ENABLED
    t_start = time.monotonic()

    def body(now_s: float) -> None:
        phase = math.sin(2.0 * math.pi * 0.5 * (now_s - t_start))
        if sim.cable_driven:
            effort = np.clip(20.0 + 10.0 * phase * np.ones(len(sim.names)), 0.0,
                             robot.tension_max)
        else:
            effort = np.clip(robot.gravity_torque(sim.q) + 0.5 * phase, -robot.effort_limit,
                             robot.effort_limit)
        gate.submit(sim.names, effort=effort)
        sim.poll(now_s)
        sim.read()
        sim.read_joints()
    return body, sim


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=None, help='per run (default 5)')
    parser.add_argument('--rate-hz', type=float, default=1000.0)
    parser.add_argument('--robot', nargs='+', default=['rehab4', 'cable4'])
    parser.add_argument('--soak', action='store_true', help='60 s per run')
    args, _ = parser.parse_known_args()     # run_all.py passes the same extras to every bench
    args.seconds = args.seconds or (60.0 if args.soak else 5.0)
    base = run_loop(lambda now: None, args.rate_hz, args.seconds)
    print(f'bench_sim: {args.rate_hz:g} Hz for {args.seconds:g} s per run '
          f'(physics {SimConfig().physics_hz:g} Hz)')
    print(f'  baseline (empty loop): achieved {base["achieved_hz"]:.1f} Hz '
          f'= {base["achieved_hz"] / args.rate_hz:.4f} of nominal, late {base["late"]} '
          f'(longest streak {base["longest_late_streak"]}), lateness p99 '
          f'{base["lateness_p99_ms"]:.2f} ms max {base["lateness_max_ms"]:.1f} ms')
    for name in args.robot:
        body, sim = sim_body(name)
        res = run_loop(body, args.rate_hz, args.seconds)
        sim.close()
        print(f'  sim {name}: achieved {res["achieved_hz"]:.1f} Hz = '
              f'{res["achieved_hz"] / args.rate_hz:.4f} of nominal '
              f'(ratio to baseline {res["achieved_hz"] / base["achieved_hz"]:.4f}), '
              f'late {res["late"]} of {res["cycles"]} (longest streak '
              f'{res["longest_late_streak"]}), cycle cost median {res["cost_median_us"]:.0f} us '
              f'p99 {res["cost_p99_us"]:.0f} us '
              f'({res["cost_median_us"] * args.rate_hz / 1e4:.1f} % '
              f'of the period; CPU of this thread median {res["cpu_median_us"]:.0f} us), '
              f'lateness p99 {res["lateness_p99_ms"]:.2f} ms max {res["lateness_max_ms"]:.1f} ms')
        share = res['cost_median_us'] * args.rate_hz / 1e4
        print(f'  sim {name}: target cycle cost median <= 40 % of the period: '
              f'{"PASS" if share <= 40.0 else "FAIL"} ({share:.1f} %)')


if __name__ == '__main__':
    main()
