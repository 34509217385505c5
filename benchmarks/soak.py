"""Soak: hours of simulated time with continuous arrivals, in process (figures printed).

    .venv/bin/python benchmarks/soak.py [--hours H] [--rate R] [--wall-limit S] [--seed N]

The default suite's map and team (:mod:`mp_bringup.suites`) with targets arriving all the
run long (Poisson, ``rate`` per second; the default's 0.03/s), run by the in-process
runner with nothing recorded but captures and exits (a recording grows by design). Every
10 simulated minutes it prints the process's resident memory, the planner's time per
replan (median over the window), the live tracks (most at once; a track must end when its
target leaves or is caught) against the targets in S, and the sizes of what the stages
keep across steps (whatever grows with the run's length is a leak). At the end it fits
the trend of each over the second half of the run and flags growth. With ``--wall-limit``
the run stops there (the figures cover the time simulated).
"""

import argparse
from dataclasses import replace
import os
import statistics
import time

import numpy as np

from mp_bringup.runner import run_in_process
from mp_bringup.suites import build_scenario, optimised_poses, scenario_tree, SUITES

WINDOW = 600.0
"""Seconds of sim time per row."""
SAMPLE = 60.0
"""Seconds of sim time between samples."""


class WallLimitError(Exception):
    """The run reached its wall-time limit."""


def rss_mb() -> float:
    """Return this process's resident set size (MiB)."""
    with open('/proc/self/statm') as f:
        return int(f.read().split()[1]) * os.sysconf('SC_PAGE_SIZE') / 2 ** 20


def kept_sizes(stages: dict) -> dict[str, int]:
    """Return the sizes of what the stages keep across steps (by a short name)."""
    tr = stages['tracker'].stage.tracker
    co = stages['planner'].stage.coordinator
    pursuits = [p for name, p in stages.items() if name.startswith('pursuit_')]
    world = stages['sim'].stage.world
    return {
        'tracker.tracks': len(tr.tracks),
        'tracker.detections': sum(len(t.detections) for t in tr.tracks.values()),
        'tracker.seen': len(tr._seen),
        'tracker.confirmed_at': len(tr.confirmed_at),
        'planner.tracks': len(co.partial) + len(co.confirmed),
        'planner.events': len(co.events),
        'planner.captured': len(co.captured),
        'planner.latest': len(stages['planner']._latest),
        'pursuit.tracks': sum(len(p.stage.pursuer.tracks) for p in pursuits),
        'pursuit.latest': sum(len(p._latest) for p in pursuits),
        'sim.captured': len(world.captured),
        'sim.exited': len(world.exited),
    }


def main() -> None:
    """Run the soak and print its rows and trends."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--hours', type=float, default=2.0, help='simulated hours')
    parser.add_argument('--rate', type=float, default=0.03, help='arrivals per second')
    parser.add_argument('--wall-limit', type=float, default=600.0,
                        help='stop after this many wall seconds (0: none)')
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args()
    duration = args.hours * 3600.0
    suite = SUITES['default']
    family = replace(suite.family, rate=args.rate, t_end=duration, duration=duration,
                     max_count=min(10000, int(3 * args.rate * duration) + 10))
    sc = build_scenario(scenario_tree(family, args.seed, optimised_poses(suite.family)))
    stages: dict = {}
    replans: list[tuple[float, float]] = []
    samples: list[dict] = []
    live_max = [0, 0]  # most live tracks, most targets in S, since the last sample
    start = time.perf_counter()

    def on_stage(name, ports, t, seconds, box):
        stages[name] = ports
        if name == 'planner' and box:
            replans.append((t, seconds))
        if name == 'tracker' and box:
            live_max[0] = max(live_max[0], len(ports.last.partial) + len(ports.last.confirmed))
        if name == 'sim':
            live_max[1] = max(live_max[1], len(ports.stage.world.active))

    def on_step(t):
        if t + 1e-9 < SAMPLE * (len(samples) + 1) or 'sim' not in stages:
            return
        row = {'t': t, 'rss': rss_mb(), 'live': live_max[0], 'in_s': live_max[1],
               'wall': time.perf_counter() - start, **kept_sizes(stages)}
        samples.append(row)
        live_max[:] = [0, 0]
        if len(samples) % round(WINDOW / SAMPLE) == 0:
            print_row(samples, replans)
        if args.wall_limit and row['wall'] > args.wall_limit:
            raise WallLimitError

    print(f'soak: {sc.name}, {args.hours:g} h simulated, arrivals {args.rate:g}/s, step '
          f'{sc.step:g} s, {len(sc.pursuers)} pursuers; wall limit {args.wall_limit:g} s')
    print('   sim min  RSS MiB  replan ms (median, n)  live tracks  targets in S  '
          'tracker: tracks   seen  planner: tracks  pursuits: tracks  captured exited'
          '  wall s')
    try:
        run_in_process(sc, on_step=on_step, on_stage=on_stage,
                       keep=lambda topic: topic.endswith('/captures'))
        stopped = 'the run ended'
    except WallLimitError:
        stopped = 'the wall-time limit'
    if len(samples) % round(WINDOW / SAMPLE):
        print_row(samples, replans)
    print(f'stopped by {stopped} at {samples[-1]["t"] / 60:.0f} sim min '
          f'({samples[-1]["wall"]:.0f} s wall)')
    trends(samples, replans)


def print_row(samples: list[dict], replans: list[tuple[float, float]]) -> None:
    """Print the window that ends at the last sample."""
    per = round(WINDOW / SAMPLE)
    mine = samples[-(len(samples) % per or per):]
    end = mine[-1]
    lo = mine[0]['t'] - SAMPLE
    times = [s for t, s in replans if lo < t <= end['t']]
    med = statistics.median(times) * 1e3 if times else float('nan')
    print(f'  {end["t"] / 60:7.0f}  {end["rss"]:7.1f}  {med:9.1f} ({len(times):4d})'
          f'       {max(s["live"] for s in mine):5d}        {max(s["in_s"] for s in mine):5d}'
          f'          {end["tracker.tracks"]:5d} {end["tracker.seen"]:6d}'
          f'           {end["planner.tracks"]:5d}'
          f'             {end["pursuit.tracks"]:5d}    {end["sim.captured"]:5d} '
          f'{end["sim.exited"]:5d}  {end["wall"]:6.0f}')


def trends(samples: list[dict], replans: list[tuple[float, float]]) -> None:
    """Print each figure's growth per simulated hour over the run's second half."""
    half = [s for s in samples if s['t'] >= samples[-1]['t'] / 2]
    if len(half) < 3:
        print('too short for trends')
        return
    t = np.array([s['t'] for s in half]) / 3600.0
    span = t[-1] - t[0]
    print('trend over the second half (least squares, per simulated hour; GROWS: the fitted '
          'rise over the half beats 3 residual sigmas and a quarter of the mean):')
    records = {'sim.captured', 'sim.exited', 'planner.captured', 'tracker.confirmed_at'}
    for key in ['rss', 'live', *(k for k in half[0] if '.' in k)]:
        y = np.array([s[key] for s in half], dtype=float)
        slope, icept = np.polyfit(t, y, 1)
        rise = float(slope) * span
        noise = float(np.std(y - (slope * t + icept)))
        flag = ''
        if key in records:
            flag = '  (a record, one entry per event: grows by design)'
        elif rise > 3.0 * noise and rise > 0.25 * max(float(np.mean(y)), 1.0) and \
                (key != 'rss' or rise > 5.0):
            flag = '  <- GROWS'
        unit = ' MiB' if key == 'rss' else ''
        print(f'  {key:22s} mean {np.mean(y):10.1f}{unit}  slope {slope:+10.2f}{unit}/h'
              f'{flag}')
    lo, hi = samples[-1]['t'] / 2, samples[-1]['t']
    first = [s for tt, s in replans if tt <= lo]
    second = [s for tt, s in replans if lo < tt <= hi]
    if first and second:
        a, b = statistics.median(first) * 1e3, statistics.median(second) * 1e3
        print(f'  replan median: first half {a:.1f} ms, second half {b:.1f} ms '
              f'(ratio {b / a:.2f}){"  <- GROWS" if b > 1.25 * a else ""}')


if __name__ == '__main__':
    main()
