"""bag_play: publish a bag's messages with their original timing (like `ros2 bag play`)."""
from __future__ import annotations

import argparse
import sys
from typing import Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from .record import split_ros_args

from ..node import init as ros_init
from .errors import BagError
from .play import Player, PlayOptions
from .qos import DEFAULT_DEPTH


def _remap(text: str) -> tuple:
    old, sep, new = text.partition(':=')
    if not sep or not old or not new:
        raise argparse.ArgumentTypeError(f'{text!r} is not OLD:=NEW')
    return old, new


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='bag_play', description=__doc__)
    p.add_argument('bag', help='bag folder')
    p.add_argument('-r', '--rate', type=float, default=1.0, help='rate factor (default 1.0)')
    p.add_argument('--fast', action='store_true', help='publish as fast as possible')
    p.add_argument('--start-offset', type=float, default=0.0,
                   help='start this many seconds after the bag start')
    p.add_argument('-l', '--loop', action='store_true', help='play again from the start')
    p.add_argument('--topics', nargs='+', help='play only these topics')
    p.add_argument('-m', '--remap', nargs='+', type=_remap, default=[],
                   help='topic remaps OLD:=NEW')
    p.add_argument('--clock', type=float, nargs='?', const=40.0, default=0.0, metavar='HZ',
                   help='publish /clock at HZ in wall-clock time, whatever --rate (default 40 '
                        'when given without a value)')
    p.add_argument('--wait-for-subscribers', type=float, default=0.0, metavar='S',
                   help='wait up to S seconds for a subscriber on every topic before playing')
    p.add_argument('--qos-depth', type=int, default=DEFAULT_DEPTH)
    return p


def main(args: Optional[list] = None) -> int:
    user_args, ros_args = split_ros_args(sys.argv[1:] if args is None else list(args))
    opts = build_parser().parse_args(user_args)
    argv = ['bag_play', *ros_args]
    ros_init(argv)
    node = None
    status = 0
    try:
        options = PlayOptions(rate=None if opts.fast else opts.rate,
                              start_offset_s=opts.start_offset, loop=opts.loop,
                              topics=opts.topics, remap=dict(opts.remap), clock_hz=opts.clock,
                              wait_for_subscribers_s=opts.wait_for_subscribers,
                              depth=opts.qos_depth)
        node = rclpy.create_node('bag_player')
        stats = Player(node, opts.bag, options).play()
        print(f'bag_play: {stats.summary()}', file=sys.stderr, flush=True)
    except BagError as err:
        print(f'bag_play: error: {err}', file=sys.stderr)
        status = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
