"""``bag_reindex``: repair a bag whose recorder was killed, as ``ros2 bag reindex`` does.

Rebuilds the MCAP summary, footer and ``metadata.yaml`` from the chunks in the file (see
:func:`mp_bringup.bag.repair_bag`); a complete bag is left as it is. Exit codes: 0 repaired
or complete, 2 the bag cannot be repaired (the message says why).
"""

import argparse
import os
from pathlib import Path
import sys
import time
from typing import Optional

from mp_bringup.bag import repair_bag


def main(argv: Optional[list[str]] = None) -> int:
    """Repair each bag named on the command line."""
    parser = argparse.ArgumentParser(prog='bag_reindex', description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='+', type=Path, metavar='BAG', help='bag folder')
    parser.add_argument('--force', action='store_true',
                        help='rebuild even a bag that looks complete')
    parser.add_argument('--after-pid', type=int, metavar='PID',
                        help='first wait (see --wait) for process PID, '
                        'the recorder still writing the bag, to end')
    parser.add_argument('--wait', type=float, default=60.0, metavar='SECONDS',
                        help='longest wait for --after-pid (default %(default)g s)')
    args = parser.parse_args(argv)
    if args.after_pid is not None and not _ended(args.after_pid, args.wait):
        print(f'bag_reindex: error: process {args.after_pid} still running after '
              f'{args.wait:g} s: not repairing a bag it may be writing', file=sys.stderr)
        return 2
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


def _ended(pid: int, wait: float) -> bool:
    """Return whether process ``pid`` ended within ``wait`` seconds (a zombie has ended)."""
    deadline = time.monotonic() + wait
    while _running(pid):
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True


def _running(pid: int) -> bool:
    try:
        # Linux: the state after the command name; a zombie (Z) writes nothing more.
        return Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[-1].split()[0] != 'Z'
    except FileNotFoundError:
        return False
    except OSError:
        try:
            os.kill(pid, 0)  # no /proc: ask the kernel
        except ProcessLookupError:
            return False
        return True


if __name__ == '__main__':
    sys.exit(main())
