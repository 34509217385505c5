"""``bag_reindex``: repair a bag whose recorder was killed, as ``ros2 bag reindex`` does.

Rebuilds the MCAP summary, footer and ``metadata.yaml`` from the chunks in the file (see
:func:`mp_bringup.bag.repair_bag`); a complete bag is left as it is. Exit codes: 0 repaired
or complete, 2 the bag cannot be repaired (the message says why).
"""

import argparse
from pathlib import Path
import sys
from typing import Optional

from mp_bringup.bag import repair_bag


def main(argv: Optional[list[str]] = None) -> int:
    """Repair each bag named on the command line."""
    parser = argparse.ArgumentParser(prog='bag_reindex', description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag folder')
    parser.add_argument('--force', action='store_true',
                        help='rebuild even a bag that looks complete')
    args = parser.parse_args(argv)
    status = 0
    for bag in args.bags:
        try:
            report = repair_bag(bag, force=args.force)
        except (ValueError, OSError) as exc:
            print(f'bag_reindex: error: {exc}', file=sys.stderr)
            status = 2
            continue
        print(report.text())
    return status


if __name__ == '__main__':
    sys.exit(main())
