"""Pursuit benchmarks: interception solves per second; capture times in closed loop.

    .venv/bin/python benchmarks/bench_pursuit.py [--cases N]

Each case: one pursuer at a random pose in the obstacle-free paper map, one target drawn
from the paper's entry model, the simulator's world core stepped at 20 Hz with the exact
target state as the estimate. The same cases are run with the minimal-time interception
controller, pure pursuit and proportional navigation (N = 3). Figures printed; medians.
"""

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np

from mp_msgs_py.domain import TargetState
from mp_msgs_py.scenario import load_scenario, ScriptedTarget
from mp_pursuit.controllers import (
    intercept_command,
    Limits,
    proportional_navigation,
    pure_pursuit,
)
from mp_pursuit.intercept import solve, Status
from mp_sim.evaders import draw_entries
from mp_sim.world import World


def bench_solves(count: int = 2000) -> None:
    """Print interception solves per second on random cases."""
    rng = np.random.default_rng(0)
    cases = [(*rng.uniform(-5, 5, 2), rng.uniform(-3, 3), *rng.uniform(-5, 5, 2),
              *rng.uniform(-0.3, 0.3, 2)) for _ in range(count)]
    t = time.perf_counter()
    for x, y, th, tx, ty, vx, vy in cases:
        solve(x, y, th, 0.5, 1.0, tx, ty, vx, vy, 60.0)
    rate = count / (time.perf_counter() - t)
    print(f'1. interception solves: {rate:.0f} per second ({1e3 / rate:.2f} ms each)')


def run_case(sc, controller, limits):
    """Return the capture time of one closed-loop case, or None."""
    world = World(sc)
    e = world.evaders[0]
    while not world.finished and 0 not in world.exited:
        tx, ty = e.at(world.t)
        est = TargetState(e.target_id, world.t, tx, ty, e.vx, e.vy)
        v, w = controller(world, est, e)
        events = world.step([v], [w])
        if events.captures:
            return events.t
    return None


def bench_capture(cases: int) -> None:
    """Print capture times: interception vs its prediction, pure pursuit, PN."""
    base = load_scenario('paper_open')
    rng = np.random.default_rng(3)
    limits = Limits(0.5, 1.0, base.step)
    controllers = {
        'interception': lambda w, est, e: intercept_command(
            w.x[0], w.y[0], w.theta[0], est, limits, e.t_exit - w.t, 0.1)[:2],
        'pure pursuit': lambda w, est, e: pure_pursuit(w.x[0], w.y[0], w.theta[0], est,
                                                       limits),
        'prop. navigation': lambda w, est, e: proportional_navigation(
            w.x[0], w.y[0], w.theta[0], est, limits)}
    rows = {k: [] for k in controllers}
    ratio = []
    interceptable = 0
    for _ in range(cases):
        x, y, h, v = draw_entries(np.array(base.boundary), rng, 1, 0.05, 0.3)[0]
        px, py = rng.uniform(1, 9, 2)
        sc = dataclasses.replace(
            base, pursuers=(dataclasses.replace(base.pursuers[0], x=px, y=py,
                                                theta=rng.uniform(-math.pi, math.pi)),),
            k_coverage=1, duration=80.0,
            targets=dataclasses.replace(base.targets, scripted=(ScriptedTarget(0, x, y, h,
                                                                               v),)))
        e = World(sc).evaders[0]
        pred = solve(px, py, sc.pursuers[0].theta, 0.5, 1.0, e.x, e.y, e.vx, e.vy,
                     e.t_exit)
        if pred.status is not Status.OK:
            continue
        interceptable += 1
        times = {k: run_case(sc, c, limits) for k, c in controllers.items()}
        for k, t in times.items():
            rows[k].append(t)
        if times['interception'] is not None:
            ratio.append(times['interception'] / (pred.time + sc.capture_timeframe))
    print(f'2. closed loop, {interceptable} interceptable cases of {cases} (capture = within '
          f'0.25 m for 0.5 s)')
    for k, ts in rows.items():
        got = [t for t in ts if t is not None]
        print(f'   {k:17s}: {len(got)}/{len(ts)} captured, median capture time '
              f'{statistics.median(got):.2f} s' if got else f'   {k}: none captured')
    both = [(a, b, c) for a, b, c in zip(*rows.values()) if None not in (a, b, c)]
    if both:
        print(f'   on the {len(both)} cases all three capture: median time ratio pure '
              f'pursuit / interception {statistics.median(b / a for a, b, _ in both):.3f}, '
              f'PN / interception {statistics.median(c / a for a, _, c in both):.3f}')
    if ratio:
        print(f'   interception: measured capture / (predicted interception + 0.5 s): median '
              f'{statistics.median(ratio):.3f}, range {min(ratio):.3f} .. {max(ratio):.3f}')


def main() -> None:
    """Run the pursuit benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--cases', type=int, default=100, help='closed-loop cases')
    args = parser.parse_args()
    bench_solves()
    bench_capture(args.cases)


if __name__ == '__main__':
    main()
