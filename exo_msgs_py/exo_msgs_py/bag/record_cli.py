"""bag_record: record topics to a rosbag2 bag (like `ros2 bag record`)."""
from __future__ import annotations

import argparse
import sys
import time
from typing import Optional


from .errors import BagError
from .qos import DEFAULT_DEPTH
from .record import DEFAULT_REALTIME_PRIORITY, record, split_ros_args
from .writer import STORAGES


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bag_record', description=__doc__)
    p.add_argument('topics', nargs='*', help='topics to record (relative names resolve against '
                   'the node namespace)')
    p.add_argument('-a', '--all', action='store_true', help='record every topic of the graph')
    p.add_argument('-o', '--output', help='bag folder to create (default rosbag2_<date-time>)')
    p.add_argument('-s', '--storage', choices=STORAGES, default='mcap')
    p.add_argument('-d', '--duration', type=float, help='stop after this many seconds')
    p.add_argument('--flush-interval', type=float, default=0.5,
                   help='max seconds of data at risk on a crash (default 0.5)')
    p.add_argument('--flush-bytes', type=int, default=4 * 2**20,
                   help='max payload bytes at risk on a crash (default 4 MiB)')
    p.add_argument('--qos-depth', type=int, default=DEFAULT_DEPTH,
                   help=f'subscription history depth (default {DEFAULT_DEPTH})')
    p.add_argument('--realtime-priority', type=_priority, default=DEFAULT_REALTIME_PRIORITY,
                   help='SCHED_FIFO priority of every thread, so a busy machine does not starve '
                   'the recorder into losing messages (0 = normal scheduling; default '
                   f'{DEFAULT_REALTIME_PRIORITY}, below the control loops\' 50)')
    return p


def _priority(text: str) -> int:
    value = int(text)
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f'--realtime-priority {value} must be in 0..99')
    return value


def main(args: Optional[list] = None) -> int:
    user_args, ros_args = split_ros_args(sys.argv[1:] if args is None else list(args))
    opts = build_parser().parse_args(user_args)
    argv = ['bag_record', *ros_args]
    if bool(opts.topics) == opts.all:
        build_parser().error('give topics or --all (not both)')
    output = opts.output or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S')
    try:
        record(output, None if opts.all else opts.topics, opts.storage, opts.duration,
               opts.flush_interval, opts.flush_bytes, opts.qos_depth, args=argv,
               realtime_priority=opts.realtime_priority)
    except BagError as err:
        print(f'bag_record: error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
