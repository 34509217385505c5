"""``place_sensors``: optimise a scenario's pursuer positions for P_S^k and print them.

Prints each pursuer's optimised ``pose`` line to paste into the scenario (the headings are
kept); exit 2 on a bad scenario or option (a negative margin, say).
"""

import argparse
import math
import sys
from typing import Optional

import numpy as np

from mp_msgs_py.scenario import load_scenario, ScenarioError
from mp_planner.coverage import track_coverage
from mp_planner.cspace import free_space
from mp_planner.placement import place_sensors


def main(argv: Optional[list[str]] = None) -> int:
    """Optimise the placement of a scenario's sensors."""
    parser = argparse.ArgumentParser(prog='place_sensors', description=__doc__.split('\n')[0])
    parser.add_argument('scenario', help='scenario file or shipped name')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--margin', type=float, default=0.1,
                        help='extra distance between platforms (m, >= 0)')
    parser.add_argument('--starts', type=int, default=8,
                        help='random feasible starts, each polished')
    parser.add_argument('--hops', type=int, default=30,
                        help='basin-hopping moves from the best')
    args = parser.parse_args(argv)
    if not math.isfinite(args.margin) or args.margin < 0.0:
        print(f'place_sensors: error: --margin must be a distance >= 0 (m), got '
              f'{args.margin}', file=sys.stderr)
        return 2
    if args.starts < 1 or args.hops < 0:
        print('place_sensors: error: --starts must be >= 1 and --hops >= 0', file=sys.stderr)
        return 2
    try:
        sc = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f'place_sensors: error: {exc}', file=sys.stderr)
        return 2
    rho = np.array([p.platform_radius for p in sc.pursuers])
    radii = np.array([p.sensor_radius for p in sc.pursuers])
    free = free_space(sc.boundary, sc.obstacles, rho.max())
    before = track_coverage(np.asarray(sc.boundary), [(p.x, p.y) for p in sc.pursuers], radii,
                            sc.k_coverage, tol=1e-5)
    try:
        result = place_sensors(np.asarray(sc.boundary), free, radii, rho, sc.k_coverage,
                               margin=args.margin, seed=args.seed, starts=args.starts,
                               hops=args.hops)
    except ValueError as exc:  # e.g. no room for the platforms with this margin
        print(f'place_sensors: error: {exc}', file=sys.stderr)
        return 2
    print(f'# P_S^{sc.k_coverage}: {before:.4f} as given, {result.value:.4f} placed '
          f'({result.evaluations} evaluations, feasible: {result.feasible})')
    for p, (x, y) in zip(sc.pursuers, result.centres):
        print(f'  - {{pose: [{x:.3f}, {y:.3f}, {p.theta:g}], platform_side: {p.platform_side:g}'
              f', sensor_radius: {p.sensor_radius:g}, v_max: {p.v_max:g}, w_max: {p.w_max:g}}}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
