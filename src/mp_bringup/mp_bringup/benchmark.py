"""``mission_benchmark``: capture rate of the strategies on seeded suites of random scenarios.

Every (scenario, strategy) is one *job*: a simulated strategy is one run of the in-process
runner (:func:`mp_bringup.runner.run_in_process`), a bound is computed from the targets'
true lines (:mod:`mp_bringup.bounds`). Each finished job is one JSON line of the results
file, written as soon as it is done, so an interrupted sweep resumes where it stopped (a
row whose job changed, say a suite's duration, is run again). The jobs run on any
:class:`concurrent.futures.Executor`: local processes by default (one per core), or a Dask
``distributed`` cluster (``client.get_executor()``, ``--dask ADDRESS``). Then the table is
printed and, with ``--readme``, written into the README between its markers, with the
figures under ``--figures`` (:mod:`mp_bringup.benchmark_report`).
"""

import argparse
from concurrent.futures import as_completed, Executor, ProcessPoolExecutor
from dataclasses import dataclass
import hashlib
import json
import math
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import time
from typing import Any, Callable, Iterable, Optional, Sequence

from tqdm import tqdm

from mp_bringup.bounds import assignment_bound, entry_bound, LegSolver, target_lines
from mp_bringup.mission_metrics import run_metrics
from mp_bringup.strategies import DEFAULT_STRATEGIES, STRATEGIES
from mp_bringup.suites import (
    build_scenario,
    PlacementCache,
    random_placement,
    scenario_tree,
    Suite,
    SUITES,
)
from mp_planner.coverage import track_coverage

DEFAULT_RESULTS = Path('output/benchmark/results.jsonl')
DASK_CONNECT_TIMEOUT = '10s'
"""How long ``--dask ADDRESS`` tries to reach its scheduler."""
_COMMIT = ''
"""The commit of this process's code, once looked up (:func:`machine`)."""
QUICK_SCENARIOS = 4
DETECTION_ONLY_LIMIT = 600.0
"""s; a detection-only run goes on until every target has left S, at most this long."""


@dataclass(frozen=True)
class Job:
    """One scenario of a suite played by one strategy."""

    suite: str
    seed: int
    strategy: str
    tree: dict
    """The scenario, as loaded YAML (sensor poses and duration included)."""
    horizon: float
    """The suite's run length: what counts (a detection-only run may go on longer)."""

    @property
    def key(self) -> tuple[str, int, str]:
        """Return what identifies the job's row in the results."""
        return self.suite, self.seed, self.strategy

    @property
    def spec(self) -> str:
        """Return a hash of everything the job's result depends on."""
        strategy = STRATEGIES[self.strategy]
        text = json.dumps([self.strategy, self.tree, self.horizon, strategy.overrides,
                           strategy.bound], sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_jobs(suites: Sequence[Suite], strategies: Sequence[str],
              scenarios: Optional[int] = None,
              placements: Optional[PlacementCache] = None) -> list[Job]:
    """Return the jobs of ``suites`` x their seeds x ``strategies`` (placements computed once)."""
    placements = placements or PlacementCache()
    jobs = []
    for suite in suites:
        fam = suite.family
        for seed in suite.seeds(scenarios):
            for name in strategies:
                strategy = STRATEGIES[name]
                poses = random_placement(fam, seed) if strategy.placement == 'random' \
                    else placements.poses(fam)
                tree = scenario_tree(fam, seed, poses)
                if strategy.detection_only:
                    last = max((line.t_exit for line in target_lines(build_scenario(tree))),
                               default=0.0)
                    tree = scenario_tree(fam, seed, poses, duration=min(
                        DETECTION_ONLY_LIMIT, max(fam.duration, math.ceil(last + 1.0))))
                jobs.append(Job(suite.name, seed, name, tree, fam.duration))
    return jobs


def run_job(job: Job) -> dict:
    """Play one job and return its row (see the module doc)."""
    start = time.perf_counter()
    strategy = STRATEGIES[job.strategy]
    sc = build_scenario(job.tree)
    row = {'suite': job.suite, 'seed': job.seed, 'strategy': job.strategy, 'spec': job.spec,
           'pursuers': len(sc.pursuers), 'horizon': job.horizon}
    if strategy.bound is not None:
        bound = (assignment_bound if strategy.bound == 'assignment' else entry_bound)(
            sc, LegSolver(sc))
        caught = bound.captured
        row['targets'] = [{'id': line.target_id, 'entered': line.t_enter,
                           'left': line.t_exit, 'speed': line.speed,
                           'captured': caught.get(line.target_id) if caught.get(
                               line.target_id, math.inf) <= job.horizon else None}
                          for line in target_lines(sc)]
        row['legs'] = [[leg.pursuer, leg.target, round(leg.meet, 3)] for leg in bound.legs]
    else:
        # The runner passes every value through the topics' codecs (ROS message types):
        # imported here, in the worker, so that importing this module loads no ROS.
        from mp_bringup.runner import run_in_process, stage_configs

        pursuits: list[tuple[float, int, int]] = []
        known: dict[int, int] = {}

        def watch(stage: str, ports, t: float, seconds: float, box) -> None:
            if stage != 'planner':
                return
            for i, track in ports.stage.coordinator.assigned.items():
                if known.get(i) != track:
                    pursuits.append((t, i, track))
            known.clear()
            known.update(ports.stage.coordinator.assigned)

        run = run_in_process(sc, stage_configs(strategy.overrides), on_stage=watch)
        row.update(run_metrics(sc, run, job.horizon, pursuits))
        if strategy.detection_only:
            centres = [(p.x, p.y) for p in sc.pursuers]
            radii = [p.sensor_radius for p in sc.pursuers]
            row['predicted'] = {str(k): track_coverage(sc.boundary, centres, radii, k, tol=1e-5)
                                for k in (1, 2, 3)}
    row['wall'] = time.perf_counter() - start
    row['commit'] = _COMMIT or machine()['commit']  # the code that made the row
    return row


class ResultsError(ValueError):
    """A results file that is not one: names the file, the line and why."""


def read_rows(path: Path) -> dict[tuple[str, int, str], dict]:
    """Return the rows of a results file by key (a torn line is ignored).

    Raises:
        ResultsError: the file is not UTF-8 text, or a line is JSON but not a row.

    """
    rows = {}
    if not path.is_file():
        return rows
    try:
        text = path.read_text('utf-8')
    except UnicodeDecodeError as exc:
        raise ResultsError(f'{path}: not a results file (not UTF-8 text, byte {exc.start})') \
            from None
    for number, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except json.JSONDecodeError:
            if line.lstrip().startswith('{'):
                continue  # the line being written when a sweep was killed
            raise ResultsError(f'{path}:{number}: not a results file (a line that is not '
                               'JSON)') from None
        if not isinstance(row, dict) or not all(k in row for k in ('suite', 'seed', 'strategy')):
            raise ResultsError(f'{path}:{number}: not a row of mission_benchmark (a JSON object '
                               "with 'suite', 'seed' and 'strategy')")
        rows[(row['suite'], row['seed'], row['strategy'])] = row
    return rows


def sweep(jobs: Sequence[Job], results: Path, executor: Optional[Executor] = None,
          progress: bool = True, on_row: Optional[Callable[[dict], None]] = None) -> list[dict]:
    """Run the jobs without a row in ``results`` (or with a stale one) and return all rows.

    Rows are appended (and flushed) as jobs finish, in any order; the rows returned are in
    the jobs' order. ``executor`` defaults to one local process per core.
    """
    results.parent.mkdir(parents=True, exist_ok=True)
    done = read_rows(results)
    todo = [j for j in jobs if done.get(j.key, {}).get('spec') != j.spec]
    own = executor is None
    if own and todo:
        executor = ProcessPoolExecutor(max_workers=min(os.cpu_count() or 1, len(todo)))
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), unit='run', smoothing=0.05,
               disable=not progress, file=sys.stderr, desc='mission benchmark')
    futures = {}
    try:
        with results.open('a') as out:
            futures = {executor.submit(run_job, j): j for j in todo}
            for fut in as_completed(futures):
                row = fut.result()
                out.write(json.dumps(row) + '\n')
                out.flush()
                done[futures[fut].key] = row
                bar.update()
                if on_row is not None:
                    on_row(row)
    finally:
        for fut in futures:
            fut.cancel()
        bar.close()
        if own and executor is not None:
            executor.shutdown(wait=True, cancel_futures=True)
    return [done[j.key] for j in jobs]


def machine() -> dict:
    """Return what the figures were measured on: commit, cores, Python, platform."""
    global _COMMIT
    if not _COMMIT:
        try:
            _COMMIT = subprocess.run(
                ['git', 'rev-parse', '--short', 'HEAD'], capture_output=True, text=True,
                check=True, cwd=Path(__file__).resolve().parent).stdout.strip()
        except (OSError, subprocess.CalledProcessError):
            _COMMIT = 'unknown'
    commit = _COMMIT
    return {'commit': commit, 'cores': os.cpu_count(), 'python': platform.python_version(),
            'platform': platform.platform(terse=True), 'processor': platform.machine()}


def sweep_log(results: Path) -> Path:
    """Return the file where each invocation that ran jobs notes how long it took."""
    return results.with_name(results.stem + '.sweeps.jsonl')


def read_sweeps(path: Path) -> list[dict]:
    """Return the invocations noted in a sweep log (none if there is no log)."""
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _workers(args: argparse.Namespace) -> Any:
    if args.dask is not None:
        return 'dask'
    return args.workers or os.cpu_count()


def _names(text: str, known: Iterable[str], what: str) -> list[str]:
    names = [n.strip() for n in text.split(',') if n.strip()]
    wrong = [n for n in names if n not in known]
    if wrong:
        raise SystemExit(f'mission_benchmark: error: unknown {what} {", ".join(wrong)} '
                         f'(known: {", ".join(known)})')
    return names


def main(argv: Optional[list[str]] = None) -> int:
    """Run the benchmark sweep, print the table, write the README section and figures."""
    parser = argparse.ArgumentParser(prog='mission_benchmark', description=__doc__.split(
        '\n')[0].split(': ', 1)[1])
    parser.add_argument('--suites', default=','.join(SUITES),
                        help=f'comma-separated suites (default: all: {", ".join(SUITES)})')
    parser.add_argument('--strategies', default=','.join(DEFAULT_STRATEGIES),
                        help='comma-separated strategies (default: all)')
    parser.add_argument('--scenarios', type=int, default=None,
                        help="scenarios per suite (default: each suite's own count)")
    parser.add_argument('--quick', action='store_true',
                        help=f'smoke run: the default suite, {QUICK_SCENARIOS} scenarios')
    parser.add_argument('--results', type=Path, default=DEFAULT_RESULTS,
                        help=f'results file, JSON lines (default: {DEFAULT_RESULTS}); '
                        'existing rows are kept (resume)')
    parser.add_argument('--workers', type=int, default=None,
                        help='local worker processes (default: one per core)')
    parser.add_argument('--dask', metavar='ADDRESS', default=None,
                        help="run on a Dask distributed scheduler ('local' starts a "
                        'LocalCluster on this machine)')
    parser.add_argument('--readme', type=Path, default=None,
                        help='write the table into this README (between its markers)')
    parser.add_argument('--figures', type=Path, default=Path('docs/benchmark'),
                        help='folder of the figures (written with --readme)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    parser.add_argument('--report-only', action='store_true',
                        help='run nothing: tabulate (and with --readme write) the rows of '
                        'these jobs already in the results file (a sweep running or stopped; '
                        'rows of an earlier definition of their job too, counted as such)')
    args = parser.parse_args(argv)
    suites = ['default'] if args.quick else _names(args.suites, SUITES, 'suite')
    strategies = _names(args.strategies, STRATEGIES, 'strategy')
    scenarios = QUICK_SCENARIOS if args.quick and args.scenarios is None else args.scenarios
    if scenarios is not None and scenarios < 1:
        parser.error('--scenarios must be at least 1')
    if args.workers is not None and args.workers < 1:
        parser.error('--workers must be at least 1')
    problem = _results_problem(args.results, args.report_only)
    if problem:
        parser.error(problem)
    try:
        return _run(args, suites, strategies, scenarios)
    except ResultsError as exc:
        print(f'mission_benchmark: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, a folder gone while it runs
        where = f'{exc.filename}: ' if exc.filename else ''
        print(f'mission_benchmark: error: {where}{exc.strerror or exc}', file=sys.stderr)
        return 1


def _results_problem(results: Path, report_only: bool) -> str:
    """Return why ``--results`` cannot serve, '' if it can."""
    if results.is_dir():
        return f'--results {results} is a folder, not a file'
    parent = next((p for p in results.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        return f'--results {results}: {parent} is a file, not a folder'
    if report_only and not results.is_file():
        return f'--results {results}: no such file (--report-only reads its rows)'
    return ''


def _run(args: argparse.Namespace, suites: list[str], strategies: list[str],
         scenarios: Optional[int]) -> int:
    """Sweep the jobs of these suites and strategies (or tabulate them); return the exit."""
    from mp_bringup import benchmark_report as report

    started = time.perf_counter()
    placements = PlacementCache(args.results.parent / 'placements.json')
    jobs = make_jobs([SUITES[s] for s in suites], strategies, scenarios, placements)
    client = executor = None
    if args.report_only:
        # Every row of these jobs, also one made for an earlier definition of its job (a
        # strategy's parameters since changed): counted in the header, not hidden.
        done = read_rows(args.results)
        rows = [done[j.key] for j in jobs if j.key in done]
        info = {**machine(), 'elapsed': 0.0, 'jobs': len(jobs), 'workers': 0,
                'sweeps': read_sweeps(sweep_log(args.results)),
                'stale': sum(done[j.key].get('spec') != j.spec for j in jobs if j.key in done)}
        return _report(report, rows, info, args)
    # A stop request (kill, a batch system's time limit) ends the sweep as Ctrl-C does:
    # the rows done are kept and its time is noted. (A background job may ignore SIGINT.)
    signal.signal(signal.SIGTERM, _interrupt)
    if args.dask is not None:
        from distributed import Client, LocalCluster

        try:
            client = Client(LocalCluster()) if args.dask == 'local' else Client(
                args.dask, timeout=DASK_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            what = 'no local cluster' if args.dask == 'local' else 'no scheduler there'
            print(f'mission_benchmark: error: --dask {args.dask}: {what}: '
                  f'{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}',
                  file=sys.stderr)
            return 2
        executor = client.get_executor()
    elif args.workers is not None:
        executor = ProcessPoolExecutor(max_workers=args.workers)
    before = read_rows(args.results)
    pending = sum(before.get(j.key, {}).get('spec') != j.spec for j in jobs)
    log = sweep_log(args.results)
    try:
        rows = sweep(jobs, args.results, executor, progress=not args.no_progress)
    except KeyboardInterrupt:
        print(f'mission_benchmark: interrupted; the rows done are in {args.results} (run '
              'the same command again to resume)', file=sys.stderr)
        return 130
    finally:
        if pending:  # how long the sweep took, for the tables (interrupted ones too)
            with log.open('a') as f:
                f.write(json.dumps({'elapsed': time.perf_counter() - started,
                                    'pending': pending, 'done': len(read_rows(args.results)),
                                    'workers': _workers(args), 'commit': machine()['commit']})
                        + '\n')
        if executor is not None and client is None:
            executor.shutdown(wait=False, cancel_futures=True)
        if client is not None:
            client.close()
    elapsed = time.perf_counter() - started
    info = {**machine(), 'elapsed': elapsed, 'jobs': len(jobs), 'workers': _workers(args),
            'sweeps': read_sweeps(log)}
    return _report(report, rows, info, args)


def _report(report: Any, rows: list[dict], info: dict, args: argparse.Namespace) -> int:
    """Print the tables; with ``--readme`` also write them there, and the figures."""
    text = report.tables(rows, info)
    print(text)
    if args.readme is not None:
        if not rows:
            print(f'mission_benchmark: error: no rows of these jobs in {args.results}: '
                  f'nothing to write into {args.readme}', file=sys.stderr)
            return 1
        figures = report.figures(rows, args.figures)
        report.write_readme(args.readme, text, figures)
        print(f'wrote {args.readme} and {", ".join(str(f) for f in figures)}')
    return 0


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


if __name__ == '__main__':
    sys.exit(main())
