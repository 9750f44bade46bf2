"""bag_info: print what a bag holds (like `ros2 bag info`)."""
from __future__ import annotations

import argparse
import sys
from typing import Optional

from .errors import BagError
from .info import bag_info, format_info


def main(args: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(prog='bag_info', description=__doc__)
    p.add_argument('bag', help='bag folder')
    opts = p.parse_args(args)
    try:
        print(format_info(bag_info(opts.bag)))
    except BagError as err:
        print(f'bag_info: error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
