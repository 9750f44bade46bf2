"""bag_repair: rebuild metadata.yaml and the storage index of a bag a killed recorder left."""
from __future__ import annotations

import argparse
import sys
from typing import Optional

from .errors import BagError
from .repair import repair_bag


def main(args: Optional[list] = None) -> int:
    p = argparse.ArgumentParser(prog='bag_repair', description=__doc__)
    p.add_argument('bags', nargs='+', help='bag folders (or .mcap/.db3 files)')
    opts = p.parse_args(args)
    status = 0
    for bag in opts.bags:
        try:
            print(repair_bag(bag))
        except BagError as err:
            print(f'bag_repair: error: {err}', file=sys.stderr)
            status = 1
    return status


if __name__ == '__main__':
    sys.exit(main())
