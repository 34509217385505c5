"""Tracker benchmarks over random runs of the simulator's sensing model (figures printed).

    .venv/bin/python benchmarks/bench_tracker.py [--runs N]

Runs: the paper's five parked sensors, random targets (Poisson arrivals, the paper's entry
model), clutter, 120 s each. Reported: the fraction of confirmable targets confirmed (a
target is confirmable when, by the truth labels, k of its passes gave >= min_detections
detections), false confirmed tracks per hour, the delay from the k-th event's
min_detections-th detection to confirmation, the line error at confirmation, and the update
time per detection as the number of targets grows.
"""

import argparse
import dataclasses
import math
import statistics
import time

import numpy as np

from mp_msgs_py.scenario import load_scenario, RandomTargets, Sensing
from mp_sim.sensing import CLUTTER
from mp_sim.world import World
from mp_tracker.tracker import Tracker, TrackerConfig


def truth_events(dets, gap, min_detections):
    """Per target: sorted completion times of its passes (the min_detections-th sample)."""
    by = {}
    for d in dets:
        by.setdefault((d.truth, d.detection.sensor), []).append(d.detection.stamp)
    out = {}
    for (tid, _), times in by.items():
        if tid == CLUTTER:
            continue
        times.sort()
        runs, start = [], 0
        for i in range(1, len(times) + 1):
            if i == len(times) or times[i] - times[i - 1] > gap:
                if i - start >= min_detections:
                    runs.append(times[start + min_detections - 1])
                start = i
        out.setdefault(tid, []).extend(runs)
    return {tid: sorted(v) for tid, v in out.items()}


def one_run(seed, clutter, k):
    """Return the run's figures (confirmable, confirmed, false, delays, errors)."""
    sc = load_scenario('paper')
    sc = dataclasses.replace(
        sc, seed=seed, k_confirm=k,
        sensing=Sensing(10.0, 0.05, 0.95, clutter),
        targets=dataclasses.replace(sc.targets, scripted=(), random=RandomTargets(
            0.05, 100, 1000 + seed, 0.0, 100.0)))
    world = World(sc)
    config = TrackerConfig(k_confirm=k, v_max=sc.targets.v_max, sigma=0.05)
    tracker = Tracker(config, sc.boundary)
    all_dets, owner = [], {}
    while not world.finished:
        ev = world.step([0.0] * 5, [0.0] * 5)
        if ev.sampled:
            all_dets += ev.detections
            for d in ev.detections:
                owner[id(d.detection)] = d.truth
            tracker.process([d.detection for d in ev.detections])
            tracker.prune(ev.t)
    events = truth_events(all_dets, config.event_gap, config.min_detections)
    confirmable = {tid: ev[k - 1] for tid, ev in events.items() if len(ev) >= k}
    tracks = {t.track_id: t for t in [*tracker.tracks.values(), *tracker.deleted]}
    confirmed, false, delays, errors = set(), 0, [], []
    evaders = {e.target_id: e for e in world.evaders}
    for tid, t_conf in tracker.confirmed_at.items():
        labels = [owner[id(d)] for d in tracks[tid].detections]
        best = max(set(labels), key=labels.count)
        if best == CLUTTER or labels.count(best) < 0.9 * len(labels):
            false += 1
            continue
        confirmed.add(best)
        if best in confirmable:
            delays.append(t_conf - confirmable[best])
        est = tracks[tid].estimate(t_conf)
        x, y = evaders[best].at(t_conf)
        errors.append((math.hypot(est.x - x, est.y - y),
                       math.hypot(est.vx - evaders[best].vx, est.vy - evaders[best].vy)))
    return len(confirmable), len(confirmed & set(confirmable)), false, delays, errors, \
        sc.duration


def bench_quality(runs):
    """Print confirmation, false tracks, delay and error over random runs."""
    for clutter in (0.0, 0.5, 2.0):
        total, hit, false, delays, errors, hours = 0, 0, 0, [], [], 0.0
        for seed in range(runs):
            a, b, c, d, e, dur = one_run(seed, clutter, 2)
            total, hit, false = total + a, hit + b, false + c
            delays += d
            errors += e
            hours += dur / 3600.0
        print(f'   clutter {clutter:3.1f}/s/sensor, k = 2: {hit}/{total} confirmable targets '
              f'confirmed ({hit / max(total, 1):.1%}); {false} false confirmed '
              f'({false / hours:.1f} per hour); delay after the k-th event: median '
              f'{statistics.median(delays) if delays else float("nan"):.2f} s, max '
              f'{max(delays) if delays else float("nan"):.2f} s; error at confirmation: '
              f'position {statistics.median(e[0] for e in errors) if errors else 0:.3f} m, '
              f'velocity {statistics.median(e[1] for e in errors) if errors else 0:.4f} m/s')


def bench_speed():
    """Print the update time per detection as targets grow (all entering at once)."""
    sc = load_scenario('paper_open')
    for n in (1, 5, 20, 50):
        rng = np.random.default_rng(n)
        sc_n = dataclasses.replace(sc, duration=40.0, targets=dataclasses.replace(
            sc.targets, scripted=(), random=RandomTargets(n / 2.0, n, int(rng.integers(1e6)),
                                                          0.0, 2.0)))
        world = World(sc_n)
        tracker = Tracker(TrackerConfig(k_confirm=2, v_max=0.3, sigma=0.05), sc_n.boundary)
        spent, count = 0.0, 0
        while not world.finished:
            ev = world.step([0.0] * 5, [0.0] * 5)
            if ev.sampled and ev.detections:
                dets = [d.detection for d in ev.detections]
                t = time.perf_counter()
                tracker.process(dets)
                tracker.prune(ev.t)
                spent += time.perf_counter() - t
                count += len(dets)
        print(f'   {n:2d} targets: {count:5d} detections, {1e3 * spent / max(count, 1):.3f} ms '
              f'per detection, {len(tracker.tracks) + len(tracker.deleted)} tracks')


def main() -> None:
    """Run the tracker benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--runs', type=int, default=10)
    args = parser.parse_args()
    print(f'1. quality over {args.runs} random runs of 120 s each (P_d 0.95, sigma 5 cm)')
    bench_quality(args.runs)
    print('2. update time per detection')
    bench_speed()


if __name__ == '__main__':
    main()
