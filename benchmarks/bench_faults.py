"""Capture rate against message loss (in process, through a faulty link; figures printed).

    .venv/bin/python benchmarks/bench_faults.py [--seeds N] [--scenarios M] [--workers W]
        [--figure docs/faults.png] [-p NODE.NAME=VALUE ...]

Every run goes through :class:`mp_bringup.faults.FaultyLink` with detections and poses
(every ``pursuer_<i>/detections``, ``pursuer_<i>/odom`` and ``pursuers/poses``, from which
the planner and the other robots' pursuits read a pursuer's pose) faulted, at each loss rate
(0, 10, 20, 30, 50 %) in two series: loss alone, and loss with 0.2 s of jitter (which
reorders: the sensors publish every 0.1 s, the odometry every 0.05 s) and 10 % duplicates.
The runs: the default scenario with the seed of all noise changed (seeds 1..N, 2 targets
each) and the first M random scenarios of the mission benchmark's ``default`` suite
(:mod:`mp_bringup.suites`: the paper's map, up to 4 arrivals in 100 s, 180 s runs). The
faults' seed is the run's. Reported per point: targets captured of those that entered
(Wilson 95 % interval, :mod:`mp_bringup.intervals`), targets confirmed, confirmed tracks
that are no target (phantoms: the first confirmed estimate further than 0.5 m from every
target then, or from where a target ended up to 1 s before: late detections can confirm a
track just after its target was caught) or a second track of one target, collisions, and
what the link did.
"""

import argparse
from concurrent.futures import ProcessPoolExecutor
import dataclasses
import math
from pathlib import Path
import time

import numpy as np

from mp_bringup.faults import FaultConfig, FaultModel, FaultyLink
from mp_bringup.intervals import wilson
from mp_bringup.launcher import node_parameters
from mp_bringup.runner import run_in_process, stage_configs
from mp_bringup.suites import build_scenario, optimised_poses, scenario_tree, SUITES
from mp_msgs_py.scenario import load_scenario

LOSSES = (0.0, 0.1, 0.2, 0.3, 0.5)
SERIES = {'loss': {}, 'loss + 0.2 s jitter + 10 % duplicates': {'jitter': 0.2,
                                                                  'duplicate': 0.1}}
PHANTOM_GATE = 0.5
"""A confirmed track first estimated further than this (m) from every target is a phantom."""


def scenarios(seeds: int, count: int) -> list[tuple[str, object]]:
    """Return ``(label, scenario)`` of the runs: the default scenario's, then the suite's."""
    base = load_scenario('paper')
    out = [(f'paper seed {s}', dataclasses.replace(base, seed=s)) for s in range(1, seeds + 1)]
    suite = SUITES['default']
    poses = optimised_poses(suite.family)
    out += [(f'default suite {s}', build_scenario(scenario_tree(suite.family, s, poses)))
            for s in suite.seeds(count)]
    return out


LATE = 1.0
"""Seconds after a target ended (caught, left S) in which a confirmation still counts as its:
late and reordered detections can confirm a track just after its target was caught."""


def nearest_target(run, t: float, x: float, y: float) -> tuple[float, int]:
    """Return the distance to the target nearest ``(x, y)`` at ``t``, and its id.

    A target that ended at most :data:`LATE` before ``t`` is taken where it ended.
    """
    best = (math.inf, -1)
    for tid, rows in run.targets.items():
        k = int(np.argmin(abs(rows[:, 0] - t)))
        if abs(rows[k, 0] - t) < 0.1 or (k == len(rows) - 1 and 0 <= t - rows[k, 0] <= LATE):
            best = min(best, (math.hypot(rows[k, 1] - x, rows[k, 2] - y), tid))
    return best


def one_run(job: tuple) -> dict:
    """Run one scenario through a faulty link; return its counts."""
    series, loss, label, sc, params = job
    link = FaultyLink(FaultModel(FaultConfig(drop=loss, seed=sc.seed, **SERIES[series])))
    start = time.perf_counter()
    run = run_in_process(sc, stage_configs(params), link=link)
    matched = [nearest_target(run, t, x, y) for t, x, y in run.confirmed.values()]
    real = {tid for d, tid in matched if d <= PHANTOM_GATE}
    return {'series': series, 'loss': loss, 'label': label, 'targets': len(run.targets),
            'captured': len({c.target_id for c in run.captures}),
            'confirmed': len(real), 'phantoms': sum(d > PHANTOM_GATE for d, _ in matched),
            'doubles': sum(d <= PHANTOM_GATE for d, _ in matched) - len(real),
            'collisions': len(run.collisions), 'published': sum(link.published.values()),
            'lost': sum(link.lost.values()), 'delivered': sum(link.delivered.values()),
            'wall': time.perf_counter() - start}


def figure(rows: list[dict], path: Path) -> None:
    """Write the capture rate against the loss rate, with Wilson intervals, to ``path``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(6.4, 4.0))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for k, series in enumerate(SERIES):
        points = []
        for loss in LOSSES:
            mine = [r for r in rows if r['series'] == series and r['loss'] == loss]
            p, lo, hi = wilson(sum(r['captured'] for r in mine),
                               sum(r['targets'] for r in mine))
            points.append((100 * loss + (k - 0.5) * 0.8, p, p - lo, hi - p))
        x, p, down, up = zip(*points)
        ax.errorbar(x, p, yerr=[down, up], marker='o', capsize=3, label=series)
    n = len({r['label'] for r in rows})
    ax.set_xlabel('detections and odometry lost (%)')
    ax.set_ylabel('targets captured / entered')
    ax.set_ylim(0.0, 1.05)
    ax.set_xticks([100 * loss for loss in LOSSES])
    ax.set_title(f'Capture rate against message loss ({n} runs per point, 95 % Wilson)')
    ax.grid(alpha=0.3)
    ax.legend(loc='lower left')
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    """Run every series and loss rate over the runs; print the table, write the figure."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seeds', type=int, default=8, help='default-scenario runs (seeds 1..N)')
    parser.add_argument('--scenarios', type=int, default=8,
                        help="random scenarios of the 'default' suite (seeds 0..M-1)")
    parser.add_argument('--workers', type=int, default=2, help='processes')
    parser.add_argument('--figure', type=Path, default=Path('docs/faults.png'))
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                        help='a stage parameter for every run, as the launcher takes it '
                        '(an ablation: -p pursuit.predict_pose=false)')
    args = parser.parse_args()
    params = node_parameters(args.param)
    runs = scenarios(args.seeds, args.scenarios)
    jobs = [(series, loss, label, sc, params) for series in SERIES for loss in LOSSES
            for label, sc in runs]
    print(f'{len(runs)} runs ({args.seeds} of the default scenario, {args.scenarios} of the '
          f"'default' suite) x {len(LOSSES)} loss rates x {len(SERIES)} series; detections "
          'and odometry faulted')
    start = time.perf_counter()
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(one_run, jobs))
    for series in SERIES:
        print(f'\n{series}:')
        print('  loss  captured/entered  rate [95 % CI]        confirmed  phantoms  doubles'
              '  collisions  lost/published')
        for loss in LOSSES:
            mine = [r for r in rows if r['series'] == series and r['loss'] == loss]
            k, n = sum(r['captured'] for r in mine), sum(r['targets'] for r in mine)
            p, lo, hi = wilson(k, n)
            tot = {key: sum(r[key] for r in mine) for key in
                   ('confirmed', 'phantoms', 'doubles', 'collisions', 'lost', 'published')}
            print(f'  {100 * loss:3.0f} %  {k:4d} / {n:<4d}       {p:.3f} [{lo:.3f}, {hi:.3f}]'
                  f'  {tot["confirmed"]:5d}     {tot["phantoms"]:5d}    {tot["doubles"]:5d}'
                  f'     {tot["collisions"]:5d}     {tot["lost"] / max(tot["published"], 1):.3f}')
    worse = [(r['series'], r['loss'], r['label']) for r in rows if r['phantoms']]
    print(f'\nruns with a phantom confirmed track: {worse if worse else "none"}')
    print(f'wall time {time.perf_counter() - start:.0f} s ({args.workers} workers), per run '
          f'median {np.median([r["wall"] for r in rows]):.1f} s')
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    figure(rows, args.figure)
    print(f'wrote {args.figure}')


if __name__ == '__main__':
    main()
