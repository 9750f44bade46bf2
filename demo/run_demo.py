"""`make demo`: runs what exists of the suite's scenarios and says what does not exist yet."""
from __future__ import annotations

import sys


def main() -> int:
    print('exo suite demo: the end-to-end scenarios are not built yet; nothing to run.')
    return 0


if __name__ == '__main__':
    sys.exit(main())
