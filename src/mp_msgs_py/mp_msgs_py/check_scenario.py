"""``check_scenario``: validate scenario files and print a summary of each.

Exit codes: 0 all valid, 2 a file is invalid (the message names file, line, field, reason).
"""

import argparse
import sys
from typing import Optional

from mp_msgs_py.scenario import load_scenario, one_line, ScenarioError, shipped_scenarios


def main(argv: Optional[list[str]] = None) -> int:
    """Validate each scenario named on the command line."""
    parser = argparse.ArgumentParser(
        prog='check_scenario', description=__doc__.split('\n')[0],
        epilog=f'shipped scenarios: {", ".join(shipped_scenarios())}')
    parser.add_argument('scenarios', nargs='+', metavar='SCENARIO',
                        help='a scenario file, or the name of a shipped scenario')
    args = parser.parse_args(argv)
    status = 0
    for name in args.scenarios:
        try:
            sc = load_scenario(name)
        except ScenarioError as exc:
            print(f'error: {exc}', file=sys.stderr)
            status = 2
            continue
        print(f'{one_line(sc.source, 200)}: ok: {sc.name}: {len(sc.pursuers)} pursuers, '
              f'{len(sc.obstacles)} obstacles, {len(sc.targets.scripted)} scripted targets'
              f'{", random arrivals" if sc.targets.random else ""}, k_confirm={sc.k_confirm}, '
              f'{sc.duration:g} s')
    return status


if __name__ == '__main__':
    sys.exit(main())
