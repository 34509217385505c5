"""Time per simulated second against the team's size, in process (figure and figures printed).

    .venv/bin/python benchmarks/bench_scaling.py [--sizes 5x4,10x10,20x20,20x50]
        [--duration 30] [--processes 5x4,10x10] [--figure docs/scaling.png]

Each size ``PxT`` is a team scenario (:func:`team_tree`): P pursuers (the paper's five
radii, repeated) on a square map scaled to keep the paper's area per pursuer (its
obstacles scaled with it), T targets arriving at random (Poisson) over the first 80 % of
the run, P_d 0.9 and 0.5 false alarms per second per sensor. In process: the seconds of the
in-process runner per simulated second, start-up excluded (a ``--duration`` run minus a
1 s run of the same scenario, in one process). With ``--processes``: the same for the
nodes through the launcher (``marco_polo --no-animation``, the run's wall time minus a 1 s
run's). The figure plots them (and the in-process CPU seconds, which the load of a shared
machine moves less) against P x T.
"""

import argparse
import json
import math
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Any

import yaml

from mp_bringup.suites import Family, PAPER_RADII, random_placement, scenario_tree
from mp_msgs_py.scenario import load_scenario

_PAPER = load_scenario('paper')


def team_tree(pursuers: int, targets: int, duration: float, seed: int = 1,
              clutter: float = 0.5, p_detect: float = 0.9) -> dict[str, Any]:
    """Return the scenario tree (loaded YAML) of a team of ``pursuers`` and ``targets``."""
    scale = math.sqrt(pursuers / len(_PAPER.pursuers))
    side = 10.0 * scale
    family = Family(
        f'team_{pursuers}x{targets}',
        boundary=((0.0, 0.0), (side, 0.0), (side, side), (0.0, side)),
        obstacles=tuple(tuple((round(x * scale, 4), round(y * scale, 4)) for x, y in o)
                        for o in _PAPER.obstacles),
        radii=tuple(PAPER_RADII[i % len(PAPER_RADII)] for i in range(pursuers)), poses=None,
        rate=targets / (0.8 * duration), max_count=targets, t_end=0.8 * duration,
        duration=duration, p_detect=p_detect, clutter_rate=clutter, margin=1.0)
    return scenario_tree(family, seed, random_placement(family, seed))


def parse_sizes(text: str) -> list[tuple[int, int]]:
    """Return ``[(P, T), ...]`` of ``'PxT,PxT'``."""
    return [tuple(int(v) for v in s.split('x')) for s in text.split(',') if s]


_CHILD = """
import json, sys, time
from dataclasses import replace
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import parse_scenario
tree = json.loads(sys.argv[1])
sc = parse_scenario(tree, '<team>')
out = {}
for d in (1.0, sc.duration):
    start, cpu = time.perf_counter(), time.process_time()
    run = run_in_process(replace(sc, duration=d))
    out[str(d)] = time.perf_counter() - start
    out['cpu ' + str(d)] = time.process_time() - cpu
out['captures'] = len(run.captures)
out['detections'] = len(run.detections)
print(json.dumps(out))
"""


def in_process(tree: dict, env: dict | None = None) -> dict:
    """Return the in-process runner's seconds of a 1 s run and the whole run (a child)."""
    proc = subprocess.run([sys.executable, '-c', _CHILD, json.dumps(tree)], env=env,
                          capture_output=True, text=True, check=True)
    return json.loads(proc.stdout.strip().splitlines()[-1])


def multi_process(tree: dict) -> float:
    """Return the nodes' wall seconds per simulated second (launcher, 1 s run subtracted)."""
    walls = []
    for duration in (1.0, tree['simulation']['duration']):
        arrivals = tree['targets']['random']
        t = {**tree, 'simulation': {**tree['simulation'], 'duration': duration},
             'targets': {**tree['targets'], 'random': {
                 **arrivals, 't_end': min(arrivals['t_end'], duration)}}}
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / 'team.yaml'
            path.write_text(yaml.safe_dump(t))
            start = time.perf_counter()
            proc = subprocess.run([sys.executable, '-m', 'mp_bringup.launcher', '--scenario',
                                   str(path), '--no-animation', '--output',
                                   str(Path(tmp) / 'out')],
                                  capture_output=True, text=True, timeout=3600)
            if proc.returncode:
                raise RuntimeError(proc.stdout[-2000:] + proc.stderr[-2000:])
            walls.append(time.perf_counter() - start)
    return (walls[1] - walls[0]) / (tree['simulation']['duration'] - 1.0)


def main() -> None:
    """Measure every size and draw the figure."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--sizes', default='5x4,5x20,10x10,10x25,20x20,20x50')
    parser.add_argument('--duration', type=float, default=30.0, help='simulated s per run')
    parser.add_argument('--processes', default='', help='sizes also run as nodes')
    parser.add_argument('--figure', type=Path, default=Path('docs/scaling.png'))
    args = parser.parse_args()
    rows = []
    print(f'{"size":>7} {"map":>8} {"s per sim s":>12} {"x real time":>12} '
          f'{"CPU s per sim s":>16} {"captures":>9} {"detections":>10}')
    for p, n in parse_sizes(args.sizes):
        tree = team_tree(p, n, args.duration)
        r = in_process(tree)
        per = (r[str(args.duration)] - r['1.0']) / (args.duration - 1.0)
        cpu = (r[f'cpu {args.duration}'] - r['cpu 1.0']) / (args.duration - 1.0)
        side = tree['workspace']['boundary'][1][0]
        rows.append((p, n, per, cpu))
        print(f'{p:>3}x{n:<3} {side:>6.1f} m {per:>12.4f} {1.0 / per:>12.1f} {cpu:>16.4f} '
              f'{r["captures"]:>9} {r["detections"]:>10}', flush=True)
    procs = []
    for p, n in parse_sizes(args.processes):
        per = multi_process(team_tree(p, n, args.duration))
        procs.append((p, n, per, math.nan))
        print(f'{p:>3}x{n:<3} nodes (launcher): {per:.3f} s per sim s, '
              f'{1.0 / per:.2f}x real time', flush=True)
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    # A wall time minus a start-up's can come out <= 0 on a loaded machine: not drawn.
    series = (('in process, wall', rows, 2, 'o'), ('in process, CPU', rows, 3, 'x'),
              ('nodes (launcher), wall', procs, 2, 's'))
    for label, data, col, marker in series:
        data = [(r[0], r[1], r[col]) for r in data if r[col] > 0.0]
        if data:
            ax.plot([p * n for p, n, _ in data], [s for _, _, s in data], marker=marker,
                    linestyle='', label=label)
            for p, n, s in data:
                ax.annotate(f'{p}x{n}', (p * n, s), textcoords='offset points',
                            xytext=(4, 4), fontsize=8)
    ax.axhline(1.0, color='grey', lw=0.8, ls=':')
    ax.text(ax.get_xlim()[0], 1.0, ' real time', va='bottom', fontsize=8, color='grey')
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlabel('pursuers x targets')
    ax.set_ylabel('seconds per simulated second')
    ax.set_title(f'Time per simulated second ({args.duration:g} s runs, start-up excluded)')
    ax.legend()
    fig.tight_layout()
    args.figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=120)
    print(f'figure: {args.figure}')


if __name__ == '__main__':
    main()
