"""Search the default scenario's two scripted targets for the paper's Section V narrative.

    .venv/bin/python benchmarks/search_narrative.py [--seed 1] [--candidates 2000] [--runs 40]

What it searches: entries ``(point, heading, speed)`` drawn from the targets' random model
(:func:`mp_sim.evaders.draw_entries`: the paper's, point uniform along the perimeter, heading
uniform over the inward half-circle, speed uniform in [v_min, v_max]) for the two scripted
targets of ``paper.yaml``, at its entry times (2 s and 15 s), with the sensors, map and
everything else as ``paper.yaml`` has them. Each entry is rounded as the file stores it
(point to 1 mm, heading to 1e-4 rad, speed to 1 mm/s) before it is judged, so the printed
lines reproduce the run that was judged.

The criteria, cheapest first:

1. Geometry (no run): the target's straight line, sampled at the sensors' rate while it is
   in S, passes through exactly two discs of the standing sensors, each pass an event by
   the tracker's rule (:mod:`mp_tracker.events`), and stays in S at least ``--lead`` seconds
   after the second pass (time to observe it, confirm it and catch it). Two events make a
   hypothesis, not a track (``k_confirm`` is 3), so a sensor must move to observe it. And
   it passes no standing platform closer than the capture threshold plus the platform's
   side: a target that walks into a standing sensor is caught without a pursuit.
2. The full run (:func:`mp_bringup.runner.run_in_process`, the scenario's strategy, paper)
   of a pair, the i-th candidate of each slot together: both targets captured, each by a
   different pursuer, no collision, and the narrative in order, as
   ``tests/test_closed_loop.py`` checks it: every sensor stands still until the first
   detection; the first ``observe`` comes after some target's second detection event; two
   pursuits, none before the first observe, each at its track's confirmation (the same
   step); after its capture each pursuer goes back to ``detect``.

Of the pairs that pass, the one whose captures are nearest (squared error) to 46 s and 51 s,
the previous default run's, is printed as the ``scripted:`` lines to paste into
``paper.yaml``. ``--seed`` seeds the draws; ``paper.yaml`` ships what ``--seed 1`` with the
other defaults prints. Exit 2 on a bad option, 1 when no pair passes.
"""

import argparse
import math
import sys
import time

import numpy as np
import yaml

from mp_bringup.run_data import attribute_detections, detection_events, RunData
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import parse_scenario, Scenario, scenario_path
from mp_msgs_py.workspace import exit_time
from mp_sim.evaders import draw_entries
from mp_tracker.events import counted_events
from mp_tracker.tracker import TrackerConfig

ENTRY_TIMES = (2.0, 15.0)
PREFERRED_CAPTURES = (46.0, 51.0)


def rounded(x: float, y: float, heading: float, speed: float) -> tuple:
    """Return an entry as the scenario file stores it (heading in (-pi, pi])."""
    heading = math.atan2(math.sin(heading), math.cos(heading))
    return round(x, 3), round(y, 3), round(heading, 4), round(speed, 3)


def line_events(sc: Scenario, t_enter: float, entry: tuple) -> tuple[int, float, float]:
    """Return the events a straight line makes with the standing sensors, its lead, its gap.

    The lead is the time from the end of its second event to its exit from S (-inf with
    fewer than two events); the gap its least distance to a standing platform's centre.
    """
    x, y, heading, speed = entry
    vx, vy = speed * math.cos(heading), speed * math.sin(heading)
    t_exit = t_enter + exit_time(np.asarray(sc.boundary), x, y, vx, vy)
    period = 1.0 / sc.sensing.rate
    t = np.arange(math.ceil(t_enter / period - 1e-9), math.floor(t_exit / period) + 1) * period
    xy = np.c_[x + vx * (t - t_enter), y + vy * (t - t_enter)]
    sensors, stamps, gap = [], [], math.inf
    for i, p in enumerate(sc.pursuers):
        distance = np.hypot(xy[:, 0] - p.x, xy[:, 1] - p.y)
        gap = min(gap, float(distance.min(initial=math.inf)))
        inside = distance <= p.sensor_radius
        sensors += [i] * int(inside.sum())
        stamps += t[inside].tolist()
    found = counted_events(sensors, stamps, TrackerConfig.event_gap,
                           TrackerConfig.min_detections)
    lead = t_exit - found[1].end if len(found) >= 2 else -math.inf
    return len(found), lead, gap


def with_targets(tree: dict, entries: list[tuple]) -> Scenario:
    """Return the scenario of ``tree`` with ``entries`` (at ENTRY_TIMES) as its targets."""
    tree = dict(tree, targets=dict(tree['targets']))
    tree['targets']['scripted'] = [
        {'t_enter': t, 'entry': [x, y], 'heading': h, 'speed': v}
        for t, (x, y, h, v) in zip(ENTRY_TIMES, entries)]
    tree['targets'].pop('random', None)
    return parse_scenario(tree, 'search_narrative')


def narrative_fails(run: RunData, sc: Scenario) -> str:
    """Return why ``run`` does not tell the narrative (empty if it does)."""
    if sorted(c.target_id for c in run.captures) != [0, 1]:
        return f'captured {sorted(c.target_id for c in run.captures)}'
    if len({c.pursuer for c in run.captures}) != 2:
        return 'one pursuer caught both'
    if run.collisions:
        return 'collision'
    first_detection = run.detections[0, 0]
    for rows in run.pursuers.values():
        before = rows[rows[:, 0] <= first_detection + 1e-9]
        if np.any(before[:, 4] != 0.0) or np.ptp(before[:, 1]) != 0.0:
            return 'a sensor moved before the first detection'
    changes = [(t, i, m) for t, i, m in run.modes if t > 0.0]
    observes = [t for t, _, m in changes if m == 'observe']
    if not observes:
        return 'no observation'
    per_target = attribute_detections(run, gate=4 * sc.sensing.noise_sigma + 0.05)
    events_then = [detection_events(d[d[:, 0] <= observes[0] + 1e-9])
                   for d in per_target.values()]
    if max(events_then) < 2:
        return 'observed before a second event'
    pursue = sorted((t, i) for t, i, m in changes if m == 'pursue')
    confirmed_at = sorted(t for t, _, _ in run.confirmed.values())
    if len(pursue) != 2 or len(confirmed_at) != 2 or pursue[0][0] < observes[0]:
        return f'pursuits {pursue}, confirmations {confirmed_at}'
    if any(abs(t - tc) >= 0.051 for (t, _), tc in zip(pursue, confirmed_at)):
        return 'a pursuit not at its confirmation'
    for cap in run.captures:
        back = [t for t, i, m in changes
                if i == cap.pursuer and m == 'detect' and t >= cap.stamp - 1e-9]
        if not back or back[0] - cap.stamp >= 0.051:
            return f'pursuer_{cap.pursuer} not back to detect after its capture'
    return ''


def main(argv=None) -> int:
    """Search, print each full run's verdict and the best pair's scripted lines."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seed', type=int, default=1, help="the draws' seed")
    parser.add_argument('--candidates', type=int, default=2000,
                        help='entries drawn per target slot')
    parser.add_argument('--runs', type=int, default=40, help='full runs at most')
    parser.add_argument('--lead', type=float, default=25.0,
                        help='seconds in S after the second pass, at least')
    args = parser.parse_args(argv)
    if args.candidates < 1 or args.runs < 1 or not args.lead >= 0.0:
        print('search_narrative: error: --candidates and --runs must be >= 1, --lead >= 0',
              file=sys.stderr)
        return 2
    tree = yaml.safe_load(scenario_path('paper').read_text())
    sc = parse_scenario(tree, 'paper')
    rng = np.random.default_rng(args.seed)
    near = sc.capture_threshold + max(p.platform_side for p in sc.pursuers)
    slots = []
    for t_enter in ENTRY_TIMES:
        drawn = [rounded(*e) for e in draw_entries(np.asarray(sc.boundary), rng, args.candidates,
                                                   sc.targets.v_min, sc.targets.v_max)]
        kept = []
        for e in drawn:
            n, lead, gap = line_events(sc, t_enter, e)
            if n == 2 and lead >= args.lead and gap > near:
                kept.append(e)
        print(f'target entering at {t_enter:g} s: {len(kept)} of {len(drawn)} entries pass '
              f'the geometry')
        slots.append(kept)
    passed = []
    pairs = list(zip(*slots))[:args.runs]
    for k, pair in enumerate(pairs):
        start = time.perf_counter()
        run = run_in_process(with_targets(tree, list(pair)))
        why = narrative_fails(run, sc)
        caps = sorted((c.target_id, c.stamp, c.pursuer) for c in run.captures)
        print(f'run {k:3d} ({time.perf_counter() - start:.1f} s): captures '
              f'{[(round(s, 2), f"pursuer_{p}") for _, s, p in caps]}: {why or "narrative"}')
        if not why:
            score = sum((s - want) ** 2 for (_, s, _), want in zip(caps, PREFERRED_CAPTURES))
            passed.append((score, k, pair, caps))
    print(f'{len(passed)} of {len(pairs)} full runs tell the narrative')
    if not passed:
        return 1
    _, k, pair, caps = min(passed)
    print(f'best: run {k}, captures at {[round(s, 2) for _, s, _ in caps]} s')
    print('  scripted:')
    for t, (x, y, h, v) in zip(ENTRY_TIMES, pair):
        print(f'    - {{t_enter: {t:g}, entry: [{x:.3f}, {y:.3f}], heading: {h:.4f}, '
              f'speed: {v:.3f}}}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
