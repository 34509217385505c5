"""Speed of the in-process side (issue 15), before and after, side by side (figures printed).

    .venv/bin/python benchmarks/bench_speed.py [--base 0cb32d2] [--repeats 3]
        [--team-duration 20] [--suite-scenarios 2] [--only runner,whole,replan,team,suite]
        (and start_sim,start_tracker,start_planner,start_pursuit)

The code at ``--base`` (a git worktree made under /tmp if there is none) and this tree run
in turns, one child process each, in the same script run, so that both see the same load
on a shared machine; each figure is the median of ``--repeats`` turns, and the ratio is
base over this tree; each is printed by wall time and by the child's CPU time (less
sensitive to other processes on a loaded machine). Figures:

- ``runner``: the in-process runner on the default scenario, start-up excluded: a 120 s run
  minus a 1 s run in one process, as real-time factor (simulated seconds per wall second);
- ``whole``: the whole default run in process, start-up and figure included
  (``marco_polo --in-process --no-animation``, the child's wall time);
- ``replan``: one replan from scratch (a new coordinator: empty caches) with 20 pursuers and
  5 hypothesised tracks, the ``paper`` strategy (the median of 3 in each child);
- ``team``: 20 pursuers x 50 targets (random arrivals, P_d 0.9, 0.5 false alarms per second
  per sensor; :func:`bench_scaling.team_tree`) in process, a ``--team-duration`` run minus a
  1 s run, as real-time factor;
- ``suite``: the mission benchmark's default suite, its first ``--suite-scenarios``
  scenarios, every default strategy, one job after the other (``run_job``); printed as the
  sum of the jobs' wall times and that scaled to the suite's 100 scenarios on 2 workers (an
  extrapolation: the suite itself is not run). The rows are compared between the trees;
- ``start_sim``, ``start_tracker``, ``start_planner``, ``start_pursuit``: the import of
  that node's module in a fresh interpreter (the start of a ``ros2 run`` before its node
  exists), in ms.

Both trees run this tree's default scenario file (``runner``, ``whole``). The ``suite``
figure's default map takes each tree's own ``paper.yaml`` poses: its runs differ when the
shipped placement changed between the two commits (printed as DIFFERENT).

Each child also reports what its run gave (captures, detections), so a speed-up that
changed a run shows.

With ``--instructions`` (for ``runner``, ``replan`` and ``team``) each tree's work is
counted in CPU instructions instead, under valgrind's callgrind (Debian's ``valgrind``),
with one BLAS thread: the same to about 0.1 % from one run to the next, whatever else the
machine does (not a check that the runs are the same: the timed turns say so). Each figure is
two processes per tree, the same start-up and warm-up with and without the work measured
(three replans; a run of the scenario's duration against a 1 s run), so the difference is
the work alone. Instructions are not time (a cache miss or a vector instruction counts one),
so this tells a change apart from the noise of a shared machine, and the timed turns say
what it is worth.
"""

import argparse
import json
import os
from pathlib import Path
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

from bench_scaling import team_tree

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SCENARIO = str(ROOT / 'src' / 'mp_msgs_py' / 'mp_msgs_py' / 'scenarios' / 'paper.yaml')
"""This tree's default scenario: both trees run this file (the shipped one may differ)."""
STARTING_COMMIT = '0cb32d2'
"""The commit before issue 15's in-process work: the default base."""

_RUNNER = """
import json, sys, time
from dataclasses import replace
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import load_scenario, parse_scenario
arg = json.loads(sys.argv[1])
sc = load_scenario(arg['path']) if arg['tree'] is None else parse_scenario(arg['tree'], '<team>')
walls, cpus = {}, {}
for d in (1.0, sc.duration):
    start, cpu = time.perf_counter(), time.process_time()
    run = run_in_process(replace(sc, duration=d))
    walls[d], cpus[d] = time.perf_counter() - start, time.process_time() - cpu
print(json.dumps({'value': (sc.duration - 1.0) / (walls[sc.duration] - walls[1.0]),
                  'cpu': (sc.duration - 1.0) / (cpus[sc.duration] - cpus[1.0]),
                  'run': [[(c.stamp, c.pursuer, c.target_id) for c in run.captures],
                          len(run.detections)]}))
"""

_REPLAN_SETUP = """
import json, math, sys, time
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import parse_scenario
from mp_planner.coordinator import Coordinator
from mp_planner.stage import PlannerConfig
sc = parse_scenario(json.loads(sys.argv[1])['tree'], '<team>')
config = PlannerConfig(strategy='paper')
(x0, y0), (x1, y1) = sc.boundary[0], sc.boundary[2]
def coordinator():
    c = Coordinator(sc, config)
    for i, p in enumerate(sc.pursuers):
        c.set_pose(i, UnicycleState(p.x, p.y, p.theta))
    events = {}
    for j in range(5):  # five lines across S, each with enough events to be hypothesised
        y = y0 + (j + 0.5) * (y1 - y0) / 5
        c.set_track(TrackEstimate(j, 10.0, x0 + 0.3 * (x1 - x0), y, 0.2, 0.02 * (j - 2),
                                  (0.01, 0.0, 0.0, 0.01), (1e-3, 0.0, 0.0, 1e-3)), False)
        events[j] = config.hypothesis_events
    c.set_events(events)
    return c
"""
"""A replan child's start: a new coordinator (empty caches) with 20 pursuers and 5 tracks."""

_REPLAN = _REPLAN_SETUP + """
walls, cpus = [], []
for _ in range(3):
    c = coordinator()
    start, cpu = time.perf_counter(), time.process_time()
    d = c.replan(10.0)
    walls.append(time.perf_counter() - start)
    cpus.append(time.process_time() - cpu)
print(json.dumps({'value': sorted(walls)[1] * 1000.0, 'cpu': sorted(cpus)[1] * 1000.0,
                  'run': [d.hypotheses, sorted(d.modes.items()), sorted(
                      (i, [list(map(float, w)) for w in p]) for i, p in d.plans.items())]}))
"""

_START = """
import json, sys, time
start, cpu = time.perf_counter(), time.process_time()
__import__(json.loads(sys.argv[1])['module'])
print(json.dumps({'value': 1000.0 * (time.perf_counter() - start),
                  'cpu': 1000.0 * (time.process_time() - cpu), 'run': None}))
"""

_SUITE = """
import json, sys, time
from mp_bringup.benchmark import make_jobs, run_job
from mp_bringup.strategies import DEFAULT_STRATEGIES
from mp_bringup.suites import SUITES
n = json.loads(sys.argv[1])['scenarios']
jobs = make_jobs([SUITES['default']], DEFAULT_STRATEGIES, n)
cpu = time.process_time()
rows = [run_job(j) for j in jobs]
print(json.dumps({'value': sum(r['wall'] for r in rows), 'cpu': time.process_time() - cpu,
                  'run': [{k: v for k, v in r.items() if k not in ('wall', 'commit')}
                          for r in rows]}))
"""


def tree_env(root: Path) -> dict:
    """Return the environment that imports the packages of the tree at ``root``."""
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(str(p) for p in sorted((root / 'src').iterdir())
                                        if p.is_dir())
    return env


def base_tree(ref: str) -> Path:
    """Return a worktree of ``ref`` (made under /tmp if absent)."""
    sha = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', ref],
                         capture_output=True, text=True, check=True).stdout.strip()
    path = Path(tempfile.gettempdir()) / f'bench-speed-{sha}'
    if not (path / 'src').is_dir():
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', str(path),
                        sha], capture_output=True, check=True)
    return path


def child(code: str, arg: dict, env: dict) -> dict:
    """Run ``code`` in a child process of ``env``; return its JSON answer."""
    proc = subprocess.run([sys.executable, '-c', code, json.dumps(arg)], env=env, cwd='/tmp',
                          capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(proc.stderr[-3000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


_IR_REPLAN = _REPLAN_SETUP + """
coordinator().replan(10.0)
count = json.loads(sys.argv[1])['count']
for _ in range(count):
    coordinator().replan(10.0)
print(json.dumps({'units': count}))
"""
"""What a replan child (:data:`_REPLAN`) does, ``count`` times after one warm-up replan."""

_IR_RUNNER = """
import json, sys
from dataclasses import replace
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import load_scenario, parse_scenario
arg = json.loads(sys.argv[1])
sc = load_scenario(arg['path']) if arg['tree'] is None else parse_scenario(arg['tree'], '<team>')
run_in_process(replace(sc, duration=1.0))
duration = sc.duration if arg['count'] else 1.0
run_in_process(replace(sc, duration=duration))
print(json.dumps({'units': duration}))
"""
"""A 1 s warm-up run, then the scenario's whole run (``count`` 1) or a 1 s run (0)."""


def instructions(code: str, arg: dict, env: dict) -> tuple[int, float]:
    """Return the CPU instructions of ``code`` in a child process and its units of work.

    Counted by callgrind across an exec (``--trace-children``: the ROS wheels' start-up hook
    starts the interpreter again, in the same process), the child's own count: a process it
    forked would print its own, which includes the parent's up to the fork. With one BLAS
    thread: numpy's OpenBLAS workers spin for a varying while, and callgrind counts them.
    """
    env = {**env, 'OPENBLAS_NUM_THREADS': '1'}
    with tempfile.TemporaryDirectory() as tmp:
        proc = subprocess.run(
            ['valgrind', '--tool=callgrind', '--trace-children=yes',
             f'--callgrind-out-file={tmp}/callgrind.%p', sys.executable, '-c', code,
             json.dumps(arg)], env=env, cwd='/tmp', capture_output=True, text=True)
    if proc.returncode:
        raise RuntimeError(proc.stderr[-3000:])
    pid = None
    counts = []
    for line in proc.stderr.splitlines():
        if line.startswith('=='):
            this = line.split('==')[1]
            pid = this if pid is None else pid
            if this == pid and 'Collected :' in line:
                counts.append(int(line.rsplit(':', 1)[1].replace(',', '')))
    if not counts:
        raise RuntimeError(f"no instruction count in valgrind's output: {proc.stderr[-2000:]}")
    return counts[-1], json.loads(proc.stdout.strip().splitlines()[-1])['units']


def count_figures(names: list[str], trees: dict, team: str, duration: float) -> None:
    """Print each figure of ``names`` counted in instructions on both trees (--instructions).

    Per unit of work: the difference of a child with the work (``count`` 3 replans, or the
    whole run) and one without, over the difference of their units.
    """
    figures = {
        'replan': ('replan from scratch, 20 pursuers, 5 hypotheses', 'a replan', _IR_REPLAN,
                   {'tree': team}, 3),
        'runner': ('in-process runner, default scenario, start-up excluded',
                   'a simulated second', _IR_RUNNER, {'tree': None, 'path': DEFAULT_SCENARIO},
                   1),
        'team': (f'20 pursuers x 50 targets in process ({duration:g} s run, start-up '
                 'excluded)', 'a simulated second', _IR_RUNNER, {'tree': team, 'path': None},
                 1),
    }
    for name in names:
        if name not in figures:
            print(f'{name}: not counted in instructions (only {", ".join(figures)})')
            continue
        label, unit, code, arg, count = figures[name]
        per = {}
        for which, env in trees.items():
            (big, units), (small, none) = (instructions(code, {**arg, 'count': c}, env)
                                           for c in (count, 0))
            per[which] = (big - small) / (units - none)
        print(f'{label}: base {per["base"] / 1e6:.1f} M instructions {unit}, this '
              f'{per["this"] / 1e6:.1f} M: {per["base"] / per["this"]:.3f}x fewer', flush=True)


def whole(arg: dict, env: dict) -> dict:
    """Time ``marco_polo --in-process --no-animation`` (start-up and figure included)."""
    with tempfile.TemporaryDirectory() as tmp:
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, '-m', 'mp_bringup.launcher', '--in-process',
                               '--no-animation', '--scenario', arg['path'],
                               '--output', str(Path(tmp) / 'out')],
                              env=env, cwd='/tmp', capture_output=True, text=True)
        wall = time.perf_counter() - start
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
        if proc.returncode:
            raise RuntimeError(proc.stdout[-2000:] + proc.stderr[-2000:])
        summary = (Path(tmp) / 'out' / 'summary.json').read_text()
    return {'value': wall, 'cpu': cpu, 'run': summary}


def main() -> None:
    """Measure every figure on both trees, in turns, and print them side by side."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--base', default=STARTING_COMMIT, help='the code to compare with')
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--team-duration', type=float, default=20.0)
    parser.add_argument('--suite-scenarios', type=int, default=2)
    parser.add_argument('--only', default='runner,whole,replan,team,suite')
    parser.add_argument('--instructions', action='store_true',
                        help='count CPU instructions under valgrind instead of timing turns '
                        '(runner, replan, team)')
    args = parser.parse_args()
    if args.team_duration <= 1.0:
        parser.error('--team-duration must be more than 1 s (the figure is a run minus a 1 s '
                     f'run), got {args.team_duration:g}')
    if args.instructions and shutil.which('valgrind') is None:
        sys.exit('bench_speed.py: --instructions needs valgrind (Debian: apt install valgrind)')
    roots = {'base': base_tree(args.base), 'this': ROOT}
    # Both trees' modules are compiled before: a shell with PYTHONDONTWRITEBYTECODE set (or a
    # fresh worktree) would otherwise compile every module of one tree on each start, and
    # the start-up figures would compare compilers instead of the code.
    for root in roots.values():
        subprocess.run([sys.executable, '-m', 'compileall', '-q', str(root / 'src')],
                       check=True, capture_output=True)
    trees = {which: tree_env(root) for which, root in roots.items()}
    team = team_tree(20, 50, args.team_duration)
    figures = {
        'runner': ('in-process runner, default scenario, start-up excluded', 'x real time',
                   lambda env: child(_RUNNER, {'tree': None, 'path': DEFAULT_SCENARIO}, env),
                   True),
        'whole': ('whole 120 s default run in process, start-up and figure included', 's',
                  lambda env: whole({'path': DEFAULT_SCENARIO}, env), False),
        'replan': ('replan from scratch, 20 pursuers, 5 hypotheses', 'ms',
                   lambda env: child(_REPLAN, {'tree': team}, env), False),
        'team': (f'20 pursuers x 50 targets in process ({args.team_duration:g} s run, '
                 'start-up excluded)', 'x real time',
                 lambda env: child(_RUNNER, {'tree': team, 'path': None}, env), True),
        'suite': (f'mission benchmark default suite, {args.suite_scenarios} scenarios x '
                  'every default strategy, serial', 's',
                  lambda env: child(_SUITE, {'scenarios': args.suite_scenarios}, env), False),
    }
    for node, module in (('sim', 'mp_sim.sim_node'), ('tracker', 'mp_tracker.tracker_node'),
                         ('planner', 'mp_planner.planner_node'),
                         ('pursuit', 'mp_pursuit.pursuit_node')):
        figures[f'start_{node}'] = (
            f'import of the {node} node ({module}, a fresh interpreter)', 'ms',
            lambda env, module=module: child(_START, {'module': module}, env), False)
    commit = subprocess.run(['git', '-C', str(ROOT), 'rev-parse', '--short', 'HEAD'],
                            capture_output=True, text=True).stdout.strip()
    if args.instructions:
        print(f'base {args.base} against this tree (HEAD {commit}, with its uncommitted '
              'edits), counted by callgrind')
        count_figures(args.only.split(','), trees, team, args.team_duration)
        return
    print(f'base {args.base} against this tree (HEAD {commit}, with its uncommitted edits); '
          f'medians of {args.repeats} turns; {os.cpu_count()} cores, load '
          f'{os.getloadavg()[0]:.1f} at the start')
    for name in args.only.split(','):
        label, unit, measure, higher = figures[name]
        values: dict[str, list] = {'base': [], 'this': []}
        cpus: dict[str, list] = {'base': [], 'this': []}
        runs: dict[str, object] = {}
        for _ in range(args.repeats):
            for which, env in trees.items():
                out = measure(env)
                values[which].append(out['value'])
                cpus[which].append(out['cpu'])
                runs[which] = out['run']
        b, t = (statistics.median(values[k]) for k in ('base', 'this'))
        gain = t / b if higher else b / t
        cb, ct = (statistics.median(cpus[k]) for k in ('base', 'this'))
        cpu_gain = ct / cb if higher else cb / ct
        same = 'the same' if runs['base'] == runs['this'] else 'DIFFERENT'
        print(f'{label}: base {b:.3g} {unit}, this {t:.3g} {unit}: {gain:.2f}x faster '
              f'(runs {same}; turns: base {[round(v, 3) for v in values["base"]]}, '
              f'this {[round(v, 3) for v in values["this"]]})', flush=True)
        print(f'   by CPU time: base {cb:.3g} {unit}, this {ct:.3g} {unit}: {cpu_gain:.2f}x',
              flush=True)
        if name == 'suite':
            print(f'   extrapolated to the suite (100 scenarios, 2 workers): base '
                  f'{b * 100 / args.suite_scenarios / 2 / 60:.1f} min, this '
                  f'{t * 100 / args.suite_scenarios / 2 / 60:.1f} min', flush=True)
        if same != 'the same':
            print(f'   base run: {str(runs["base"])[:400]}\n   this run: '
                  f'{str(runs["this"])[:400]}')


if __name__ == '__main__':
    main()
