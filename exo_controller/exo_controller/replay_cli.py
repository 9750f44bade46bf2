"""bag_replay: feed a bag through a controller configuration offline, outputs to a new bag."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Optional

import yaml

from exo_msgs_py.bag.writer import STORAGES
from exo_msgs_py.errors import ExoError

from .replay import ReplayTopics, controller_from_config, replay_bag


def main(args: Optional[list] = None) -> int:
    """Run `bag_replay` on `args` (default sys.argv[1:]); 0 on success, 1 on an error."""
    p = argparse.ArgumentParser(prog='bag_replay', description=__doc__)
    p.add_argument('bag', help='input bag folder (joint_states and references)')
    p.add_argument('output', help='output bag folder to create (joint_command, cable_command)')
    p.add_argument('-c', '--config', required=True,
                   help='YAML: robot, controller (joint_controller parameters), allocator '
                        '(cable_allocator parameters), topics (optional name overrides)')
    p.add_argument('--rate', type=float, help='controller rate [Hz] (default: controller.rate_hz;'
                   ' 0 = step on every joint state)')
    p.add_argument('-s', '--storage', choices=STORAGES, default='mcap')
    opts = p.parse_args(args)
    try:
        config = yaml.safe_load(Path(opts.config).read_text()) or {}
        controller, rate_hz = controller_from_config(config)
        if opts.rate is not None:
            rate_hz = opts.rate if opts.rate > 0 else None
        topics = ReplayTopics(**(config.get('topics') or {}))
        result = replay_bag(opts.bag, opts.output, controller, rate_hz=rate_hz,
                            storage=opts.storage, topics=topics)
    except (ExoError, OSError, TypeError, yaml.YAMLError) as err:
        print(f'bag_replay: error: {err}', file=sys.stderr)
        return 1
    print(f'bag_replay: {result.steps} steps, {result.joint_commands} joint commands, '
          f'{result.cable_commands} cable commands, {result.rejected} rejected inputs; '
          f'{result.bag_duration_s:.3f} s of bag in {result.wall_s:.3f} s '
          f'({result.realtime_factor:.1f}x real time) -> {result.output}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
