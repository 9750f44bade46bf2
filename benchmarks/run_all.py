"""Run every benchmarks/bench_*.py in turn (`make bench`); each prints its own figures and ratios.

Extra arguments are passed to every benchmark (e.g. `--seconds 10` where a benchmark takes it).
"""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> int:
    benches = sorted(HERE.glob('bench_*.py'))
    if not benches:
        print('no benchmarks yet')
        return 0
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    failed = []
    for b in benches:
        print(f'\n===== {b.name}', flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, str(b), *sys.argv[1:]], env=env)
        print(f'===== {b.name}: exit {rc} after {time.monotonic() - t0:.1f} s', flush=True)
        if rc != 0:
            failed.append(b.name)
    if failed:
        print(f'\nfailed benchmarks: {", ".join(failed)}')
        return 1
    print(f'\n{len(benches)} benchmarks ran')
    return 0


if __name__ == '__main__':
    sys.exit(main())
