"""Run the registered benchmarks in turn (`make bench`); each prints its own figures and ratios.

`make bench` runs the quick variant of each (the whole run fits in 3 minutes on two shared
cores); `--soak` runs the long variants (each benchmark's own defaults, or its --soak). Other
extra arguments are passed to every benchmark (e.g. `--seconds 10` where a benchmark takes it).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
BUDGET_S = 180.0

# (script, arguments of its quick variant): append new benchmarks here. A quick variant should
# take at most about 20 s; the soak variant (`run_all.py --soak`) drops these arguments and
# passes --soak instead.
BENCHES = [
    ('bench_bags.py', ['--seconds', '5']),
    ('bench_cables.py', []),
    ('bench_can.py', ['--seconds', '5']),
    ('bench_controllers.py', []),
    ('bench_models.py', ['--calls', '1500']),
    ('bench_planner.py', []),
    ('bench_sim.py', ['--seconds', '3']),
    ('bench_loop_margin.py', ['--iterations', '2', '--max-delay', '0.08']),
    ('bench_bridge_rt.py', ['--seconds', '1']),
    ('bench_dds_repair.py', ['--trials', '3']),
    ('bench_dds_discovery.py', ['--trials', '4']),
]


def main() -> int:
    extra = sys.argv[1:]
    soak = '--soak' in extra
    registered = {name for name, _ in BENCHES}
    for path in sorted(HERE.glob('bench_*.py')):
        if path.name not in registered:
            print(f'note: {path.name} is not registered in run_all.BENCHES; not run')
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    failed, took = [], []
    start = time.monotonic()
    for name, quick in BENCHES:
        args = extra if soak else [*quick, *extra]
        print(f'\n===== {name} {" ".join(args)}', flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(HERE / name), *args], env=env)
        took.append((name, time.monotonic() - t0))
        print(f'===== {name}: exit {rc} after {took[-1][1]:.1f} s', flush=True)
        if rc != 0:
            failed.append(name)
    total = time.monotonic() - start
    print('\n' + ', '.join(f'{name} {t:.0f} s' for name, t in took))
    if not soak:
        print(f'total {total:.0f} s, budget {BUDGET_S:.0f} s: '
              f'{"PASS" if total <= BUDGET_S else "FAIL"}')
    if failed:
        print(f'failed benchmarks: {", ".join(failed)}')
        return 1
    print(f'{len(BENCHES)} benchmarks ran')
    return 0


if __name__ == '__main__':
    sys.exit(main())
