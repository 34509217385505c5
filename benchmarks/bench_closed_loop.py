"""The closed loop over many runs of the default scenario (the in-process runner; figures printed).

    .venv/bin/python benchmarks/bench_closed_loop.py [--seeds N] [--p-detect P] [--clutter C]

The in-process runner gives the same run as the nodes in lockstep (tests/test_closed_loop.py),
so many runs can be measured quickly. Each run keeps the default scenario's map, sensors and
two targets and changes only the seed of all noise (detection noise, misses, clutter);
optionally a lower probability of detection and clutter make it harder. Reported: targets
detected, confirmed and captured per run, times to confirmation and capture, collisions,
the planner's replan time, and the wall time per run.
"""

import argparse
import dataclasses
import statistics
import time

from mp_bringup.run_data import attribute_detections
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import load_scenario


def main() -> None:
    """Run the default scenario over seeds and print what happened."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=10, help='runs (seeds 1..N)')
    parser.add_argument('--p-detect', type=float, default=None, help='probability of detection')
    parser.add_argument('--clutter', type=float, default=None,
                        help='false alarms per second per sensor')
    args = parser.parse_args()
    base = load_scenario('paper')
    sensing = base.sensing
    if args.p_detect is not None:
        sensing = dataclasses.replace(sensing, p_detect=args.p_detect)
    if args.clutter is not None:
        sensing = dataclasses.replace(sensing, clutter_rate=args.clutter)
    replans: list[float] = []

    def timed(stage, ports, t, seconds, box):
        if stage == 'planner' and box:  # a replan (the stage answers at once otherwise)
            replans.append(seconds)
    print(f'default scenario, p_detect {sensing.p_detect:g}, clutter {sensing.clutter_rate:g}'
          f'/s/sensor, {args.seeds} seeds')
    rows, walls = [], []
    for seed in range(1, args.seeds + 1):
        sc = dataclasses.replace(base, seed=seed, sensing=sensing)
        start = time.perf_counter()
        run = run_in_process(sc, on_stage=timed)
        walls.append(time.perf_counter() - start)
        detected = sum(bool(len(d)) for d in attribute_detections(
            run, 4 * sensing.noise_sigma + 0.05).values())
        captures = sorted(c.stamp for c in run.captures)
        confirmed = sorted(t for t, _, _ in run.confirmed.values())
        rows.append((detected, len(run.confirmed), len(run.captures), len(run.collisions)))
        print(f'   seed {seed:3d}: {len(run.targets)} targets, {detected} detected, '
              f'{len(run.confirmed)} confirmed at {[round(t, 2) for t in confirmed]} s, '
              f'{len(run.captures)} captured at {[round(t, 2) for t in captures]} s, '
              f'{len(run.collisions)} collisions ({walls[-1]:.1f} s)')
    both = sum(r[2] == 2 for r in rows)
    print(f'   both targets captured in {both} of {len(rows)} runs; collisions in '
          f'{sum(r[3] > 0 for r in rows)}; replan median {statistics.median(replans) * 1e3:.1f}'
          f' ms, max {max(replans) * 1e3:.1f} ms; wall time per run median '
          f'{statistics.median(walls):.1f} s')


if __name__ == '__main__':
    main()
