"""The nodes' speed, latency and memory, before and after, side by side in one run.

Every figure runs the real processes (``marco_polo``) of two trees one after the other, so
that both see the same machine: this tree and a git worktree of ``--base`` (default: the
commit this work started from), each on its own ``PYTHONPATH`` and ROS domain.

- ``lockstep``: nine processes in lockstep on the default scenario; the real-time factor is
  110 s over the wall time of a 120 s run minus that of a 10 s run (start-up, shutdown and
  the report cancel out).
- ``scale``: 20 pursuers x 50 targets (random arrivals, clutter; built below): the same
  difference, a ``--scale-duration`` run minus a 10 s run.
- ``latency``: free-running at 1x (``--no-lockstep --real-time-factor 1``), a probe in this
  process stamps (``time.monotonic``) every detection, tracker update, planner decision and
  ``cmd_vel`` as it arrives. A detection's *reacting* ``cmd_vel``: the tracker's first update
  (``tracks/events``, published at every update) arriving after the detection; when that
  update changed the event counts (a track appeared or gained an event: the planner replans
  at once), the detection caused a decision: the planner's first one (``planner/status``)
  arriving after that update; then the first ``cmd_vel`` of any pursuer arriving after that
  decision. Printed also over every detection (most cause no decision: the next one is
  then the 1 Hz replan). With ``--repeats``, that many runs of each tree, alternated, their
  chains pooled (one run has only a dozen detections that cause a decision). The legs are
  printed too:
  tracker (held to its ``update_rate`` grid), planner (replans at ``replan_rate`` or on an
  event), pursuit (its control timer), so what the cadences add is told apart from what
  the transport adds; and, before them, ``sim``: from the arrival of the step's ``/clock``
  (the first of its state the sim publishes) to that of the detection, ``to tracks``, from
  that ``/clock`` to the tracker's update, and ``from step``, the whole chain from that
  ``/clock`` to the ``cmd_vel``: these do not depend on where among the step's messages the
  sim puts the detections.
- ``startup`` (not in the default list): the wall of a 1 s lockstep run, start-up, the run
  and its report, and how long the sim held its first step and why (its log).
- ``memory``: the RSS of every node (psutil), sampled every few wall seconds over a
  ``--memory-duration`` lockstep run of the default map with targets arriving all the run
  long (``--memory-arrivals`` per second, the soak's rate) (this tree only): first sample after
  the warm-up (10 % of the run) against the last, per node, and the CPU seconds each node
  used (where the time goes).

Usage: ``python benchmarks/bench_nodes.py [--figures startup,lockstep,scale,latency,memory]``.
"""

import argparse
import bisect
from contextlib import contextmanager
import itertools
import os
from pathlib import Path
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from typing import Iterator, Optional

import psutil
import yaml

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
BASE = '0cb32d2'
"""The commit this work started from (before the nodes' executor change)."""
_domains = itertools.count(150 + os.getpid() % 40)


def tree_env(tree: Path, domain: int) -> dict:
    """Return the environment that runs ``tree``'s packages in ROS domain ``domain``."""
    env = dict(os.environ)
    env.update(PYTHONPATH=os.pathsep.join(str(p) for p in sorted((tree / 'src').iterdir())),
               ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    return env


@contextmanager
def worktree(rev: str) -> Iterator[Path]:
    """Yield a temporary git worktree of ``rev``."""
    path = Path(tempfile.mkdtemp(prefix='bench-nodes-base-'))
    path.rmdir()
    subprocess.run(['git', '-C', str(ROOT), 'worktree', 'add', '--detach', str(path), rev],
                   check=True, capture_output=True)
    try:
        yield path
    finally:
        subprocess.run(['git', '-C', str(ROOT), 'worktree', 'remove', '--force', str(path)],
                       capture_output=True)


def scenario_file(folder: Path, name: str, duration: float, scale: bool = False,
                  arrivals: float = 0.0) -> Path:
    """Write the default scenario (or the 20 x 50 one) with ``duration``; return its path.

    With ``arrivals`` (per second) the scripted targets give way to the random entry model
    over the whole run, so a long run keeps tracking, replanning and capturing throughout.
    """
    tree = yaml.safe_load((ROOT / 'src/mp_msgs_py/mp_msgs_py/scenarios/paper.yaml')
                          .read_text())
    tree['name'] = name
    tree['simulation']['duration'] = duration
    if scale:
        side = 20.0
        tree['workspace'] = {'boundary': [[0.0, 0.0], [side, 0.0], [side, side], [0.0, side]],
                             'obstacles': []}
        tree['pursuers'] = [{'pose': [2.0 + 4.0 * i, 2.5 + 5.0 * j, 0.0],
                             'platform_side': 0.25, 'sensor_radius': 1.5, 'v_max': 0.5,
                             'w_max': 1.0} for j in range(4) for i in range(5)]
        tree['targets'] = {'v_min': 0.05, 'v_max': 0.3,
                           'random': {'rate': 1.0, 'max_count': 50, 'seed': 3,
                                      't_start': 0.0, 't_end': duration}}
        tree['sensing'].update(p_detect=0.9, clutter_rate=0.2)
    elif arrivals > 0.0:
        tree['targets'] = {'v_min': tree['targets']['v_min'], 'v_max': tree['targets']['v_max'],
                           'random': {'rate': arrivals, 'max_count': 10000, 'seed': 1,
                                      't_start': 0.0, 't_end': duration}}
    path = folder / f'{name}.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


class Run:
    """One ``marco_polo`` run of a tree; its wall time and its node processes."""

    def __init__(self, tree: Path, scenario: Path, out: Path, *extra: str,
                 on_nodes=None, time_limit: float = 3000.0):
        self.out = out
        cmd = [str(BIN / 'marco_polo'), '--scenario', str(scenario), '--output', str(out),
               '--no-animation', '--time-limit', f'{time_limit:g}', *extra]
        start = time.monotonic()
        log = open(out.with_suffix('.log'), 'w')
        proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                env=tree_env(tree, next(_domains)))
        if on_nodes is not None:
            on_nodes(proc)
        proc.wait()
        log.close()
        self.wall = time.monotonic() - start
        self.code = proc.returncode
        text = out.with_suffix('.log').read_text()
        self.ok = self.code == 0 and ', 0 lockstep timeouts' in text
        self.log = text


def rtf_turn(tree: Path, folder: Path, tag: str, long: Path, short: Path,
             k: int) -> tuple[Optional[tuple[float, float]], Optional[float], list[str]]:
    """Return one turn of a tree: the walls of its long and short runs, its in-run figure."""
    a = Run(tree, long, folder / f'{tag}-long-{k}')
    b = Run(tree, short, folder / f'{tag}-short-{k}')
    if not (a.ok and b.ok):
        # The folder goes with the benchmark: the failed run's log is kept apart.
        kept = Path(tempfile.mkdtemp(prefix=f'bench-nodes-{tag}-failed-'))
        for run in (a, b):
            shutil.copy2(run.out.with_suffix('.log'), kept)
        return None, None, [f'{tag}: a run failed or was degraded (exit {a.code}, {b.code}); '
                            f'its logs: {kept}']
    return (a.wall, b.wall), in_run_rtf(a.log), []


_SIM_LINE = re.compile(r'\[sim\s*\] \[INFO\] \[(?P<wall>[\d.]+)\] \[sim\]: '
                       r'(?:target_\d+ entered S|finished:) (?:at )?t=(?P<t>[\d.]+) s')


def in_run_rtf(log: str) -> Optional[float]:
    """Return sim seconds per wall second between the sim's first target entry and its end.

    Read from the sim's own log lines (their wall stamps), so start-up never counts: a
    second figure next to the difference of two runs, whose start-ups vary under load.
    """
    marks = [(float(m['wall']), float(m['t'])) for m in _SIM_LINE.finditer(log)]
    if len(marks) < 2 or marks[-1][0] <= marks[0][0]:
        return None
    return (marks[-1][1] - marks[0][1]) / (marks[-1][0] - marks[0][0])


def _fmt(x: Optional[float], unit: str = 'x') -> str:
    return '-' if x is None else f'{x:.2f}{unit}'


def figure_rtf(base: Path, folder: Path, repeats: int, scale: bool, duration: float) -> None:
    """Print the lockstep real-time factor of both trees (the default or the 20 x 50 run)."""
    name = 'scale' if scale else 'paper'
    long = scenario_file(folder, f'{name}_long', duration, scale)
    short = scenario_file(folder, f'{name}_short', 10.0, scale)
    # The trees take turns, in the order base, this, this, base, ...: both see the same
    # machine, and a load that drifts through the run weighs on both alike.
    walls: dict = {'base': [], 'this': []}
    inner: dict = {'base': [], 'this': []}
    notes: list[str] = []
    for k in range(repeats):
        trees = (('base', base), ('this', ROOT))
        for tag, tree in (trees if k % 2 == 0 else trees[::-1]):
            pair, figure, more = rtf_turn(tree, folder, f'{name}-{tag}', long, short, k)
            notes += more
            if pair is not None:
                walls[tag].append(pair)
            if figure is not None:
                inner[tag].append(figure)
    result = {}
    for tag in ('base', 'this'):
        if walls[tag]:
            notes.append(f'{name}-{tag}: walls ' + ', '.join(
                f'{a:.1f} s - {b:.1f} s' for a, b in walls[tag]))
            diff = statistics.median(a - b for a, b in walls[tag])
            result[tag] = (duration - 10.0) / diff if diff > 0 else None
        else:
            result[tag] = None
        if inner[tag]:
            notes.append(f'{name}-{tag}: in the long run, from the first target entering to '
                         'the end: ' + ', '.join(f'{x:.2f}x' for x in inner[tag]) +
                         f' (median {statistics.median(inner[tag]):.2f}x)')
    for note in notes:
        print('   ', note)
    b, t = result['base'], result['this']
    label = ('20 pursuers x 50 targets' if scale else 'nine processes, default scenario')
    ratio = f'{t / b:.2f}' if b and t else '-'
    print(f'{label}, lockstep, real-time factor: base {_fmt(b)}, this {_fmt(t)}, '
          f'this/base {ratio}')


_STARTED = re.compile(r'\[sim\s*\] \[INFO\] \[[\d.]+\] \[sim\]: starting after (?P<s>[\d.]+) s: '
                      r'(?P<rule>.*)')


def figure_startup(base: Path, folder: Path, repeats: int) -> None:
    """Print the wall of a 1 s lockstep run of both trees: start-up, the run, its report.

    The sim's own count of its wait (from its node's creation to the first step) where it
    logs one, and by which rule it started.
    """
    scenario = scenario_file(folder, 'startup', 1.0)
    walls: dict = {'base': [], 'this': []}
    for k in range(repeats):
        trees = (('base', base), ('this', ROOT))
        for tag, tree in (trees if k % 2 == 0 else trees[::-1]):
            run = Run(tree, scenario, folder / f'startup-{tag}-{k}')
            if not run.ok:
                print(f'    startup-{tag}: a run failed or was degraded (exit {run.code})')
                continue
            walls[tag].append(run.wall)
            m = _STARTED.search(run.log)
            print(f'    startup-{tag}: {run.wall:.2f} s' + (
                f'; the sim waited {m["s"]} s: {m["rule"][:120]}' if m else ''), flush=True)
    b, t = (statistics.median(walls[tag]) if walls[tag] else None for tag in ('base', 'this'))
    ratio = f'{b / t:.2f}x faster' if b and t else '-'
    print(f'a 1 s run in lockstep, start-up and report included (medians of {repeats}): base '
          f'{_fmt(b, " s")}, this {_fmt(t, " s")}: {ratio}')


class Probe:
    """Stamps, in a thread of this process, what arrives on the latency chain's topics."""

    def __init__(self, domain: int, pursuers: int):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Int32MultiArray

        from mp_msgs_py import names, qos
        from mp_msgs_py.conversions import time_from_msg
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        node = Node('latency_probe', context=self.context)
        q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.seen: list[tuple[float, str, object]] = []
        """``(monotonic arrival, kind, value)``: detection, plan, clock (their sim stamps),
        track (the event counts), cmd (-1)."""

        def stamp(kind, sim_time=lambda m: -1.0):
            def on(msg):
                self.seen.append((time.monotonic(), kind, sim_time(msg)))
            return on
        def header(msg) -> float:
            return time_from_msg(msg.header.stamp)
        # The step's clock: when its state (the detections among it) started going out. Made
        # first: a wait with it and a detection ready handles them in this order.
        node.create_subscription(Clock, names.CLOCK, stamp(
            'clock', lambda m: time_from_msg(m.clock)), qos.CLOCK)
        for i in range(pursuers):
            node.create_subscription(PoseWithCovarianceStamped,
                                     names.pursuer_topic(i, names.DETECTIONS),
                                     stamp('detection', header), q)
            node.create_subscription(Twist, names.pursuer_topic(i, names.CMD_VEL),
                                     stamp('cmd'), q)
        # tracks/events: every tracker update publishes it (no stamp of its own).
        node.create_subscription(Int32MultiArray, names.TRACK_EVENTS,
                                 stamp('track', lambda m: tuple(m.data)), q)
        node.create_subscription(DiagnosticArray, names.PLANNER_STATUS, stamp('plan', header),
                                 q)
        self._node = node
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        """Stop the probe's thread and its context."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        self._node.destroy_node()
        self.context.try_shutdown()


def chain_latencies(seen: list[tuple[float, str, object]], caused: bool
                    ) -> dict[str, list[float]]:
    """Return, per leg and in total, the wall seconds of each detection's reaction chain.

    With ``caused``, only the detections whose tracker update changed the event counts (a
    track appeared or gained an event: what the planner replans on at once); otherwise all.
    """
    by_kind: dict[str, list[tuple[float, object]]] = {'detection': [], 'track': [],
                                                      'plan': [], 'cmd': [], 'clock': []}
    for w, kind, value in sorted(seen, key=lambda row: row[0]):
        by_kind[kind].append((w, value))
    clock_at = {}  # sim time -> the first arrival of its /clock
    for w, value in by_kind['clock']:
        clock_at.setdefault(value, w)
    times = {kind: [w for w, _ in rows] for kind, rows in by_kind.items()}

    def first_after(kind: str, w0: float) -> Optional[int]:
        k = bisect.bisect_right(times[kind], w0)
        return k if k < len(times[kind]) else None
    legs: dict[str, list[float]] = {'sim': [], 'tracker': [], 'planner': [], 'pursuit': [],
                                    'total': [], 'to tracks': [], 'from step': []}
    for w, t_det in by_kind['detection']:
        k = first_after('track', w)
        tracks = by_kind['track']
        if k is None or (caused and k > 0 and tracks[k][1] == tracks[k - 1][1]):
            continue
        w_track = times['track'][k]
        k_plan = first_after('plan', w_track)
        k_cmd = first_after('cmd', times['plan'][k_plan]) if k_plan is not None else None
        if k_cmd is None:
            continue
        w_plan, w_cmd = times['plan'][k_plan], times['cmd'][k_cmd]
        legs['tracker'].append(w_track - w)
        legs['planner'].append(w_plan - w_track)
        legs['pursuit'].append(w_cmd - w_plan)
        legs['total'].append(w_cmd - w)
        if t_det in clock_at:
            legs['sim'].append(w - clock_at[t_det])
            legs['to tracks'].append(w_track - clock_at[t_det])
            legs['from step'].append(w_cmd - clock_at[t_det])
    return legs


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def figure_latency(base: Path, folder: Path, duration: float, repeats: int = 1) -> None:
    """Print the detection -> cmd_vel chain's legs and total for both trees.

    ``repeats`` runs of each tree, alternated; each run's chains are found on its own, then
    pooled (a run has only a dozen detections that cause a decision).
    """
    scenario = scenario_file(folder, 'latency', duration)
    runs: dict[str, list[tuple[int, list]]] = {'base': [], 'this': []}
    for k in range(repeats):
        for tag, tree in (('base', base), ('this', ROOT)):
            domain = next(_domains)
            env = tree_env(tree, domain)
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
            probe = Probe(domain, 5)
            out = folder / f'latency-{tag}-{k}'
            cmd = [str(BIN / 'marco_polo'), '--scenario', str(scenario), '--output', str(out),
                   '--no-animation', '--no-lockstep', '--real-time-factor', '1',
                   '--time-limit', f'{duration + 300:g}']
            with open(out.with_suffix('.log'), 'w') as log:
                code = subprocess.run(cmd, stdout=log, stderr=subprocess.STDOUT,
                                      env=env).returncode
            probe.close()
            runs[tag].append((code, probe.seen))
    for caused in (True, False):
        which = ('detections whose update changed the event counts' if caused else
                 'every detection')
        print(f'detection -> reacting cmd_vel, free-running at 1x, {duration:g} s of the '
              f'default scenario, {repeats} run(s) of each tree, {which} '
              '(ms: median / p99; n):')
        legs_of = {}
        for tag, tag_runs in runs.items():
            legs_of[tag] = {}
            for _, seen in tag_runs:
                for leg, values in chain_latencies(seen, caused).items():
                    legs_of[tag].setdefault(leg, []).extend(values)
        for leg in ('sim', 'tracker', 'planner', 'pursuit', 'total', 'to tracks', 'from step'):
            cells = []
            for tag in ('base', 'this'):
                v = legs_of[tag].get(leg, [])
                codes = sorted({code for code, _ in runs[tag]})
                cells.append(f'{tag} {1e3 * statistics.median(v):.1f} / '
                             f'{1e3 * _pct(v, 0.99):.1f} (n {len(v)})' if v else
                             f'{tag} - (exit {codes})')
            print(f'  {leg:9s} ' + ';  '.join(cells))


def figure_memory(folder: Path, duration: float, period: float, arrivals: float) -> None:
    """Print every node's RSS after the warm-up and at the end of a long run (this tree)."""
    scenario = scenario_file(folder, 'memory', duration, arrivals=arrivals)
    samples: dict[str, list[tuple[float, int]]] = {}
    cpu: dict[str, float] = {}

    def watch(proc: subprocess.Popen) -> None:
        launcher = psutil.Process(proc.pid)
        start = time.monotonic()
        while proc.poll() is None:
            try:
                children = launcher.children()
            except psutil.NoSuchProcess:
                break
            for child in children:
                try:
                    argv = child.cmdline()
                    rss = child.memory_info().rss
                    times = child.cpu_times()
                except (psutil.NoSuchProcess, psutil.AccessDenied):
                    continue
                name = _node_name(argv)
                if name is not None:
                    samples.setdefault(name, []).append((time.monotonic() - start, rss))
                    cpu[name] = times.user + times.system
            time.sleep(period)
    run = Run(ROOT, scenario, folder / 'memory', on_nodes=lambda p: threading.Thread(
        target=watch, args=(p,), daemon=True).start(), time_limit=duration * 3 + 600)
    finished = next((ln.split('finished: ', 1)[1] for ln in run.log.splitlines()
                     if '[sim]: finished: ' in ln), 'no end of run in its log')
    print(f'memory, {duration:g} s simulated in lockstep, {run.wall:.0f} s wall (exit '
          f'{run.code}; the sim: {finished}): RSS after the warm-up (10 % of the samples) '
          '-> at the end')
    for name in sorted(samples):
        s = samples[name]
        first = s[max(0, len(s) // 10)][1]
        last = s[-1][1]
        peak = max(r for _, r in s[len(s) // 10:])
        print(f'  {name:10s} {first / 2**20:7.1f} MB -> {last / 2**20:7.1f} MB '
              f'({100 * (last - first) / first:+.1f} %, peak {peak / 2**20:.1f} MB, '
              f'{len(s)} samples; {cpu[name]:.0f} s of CPU by the last sample)')


def _node_name(argv: list[str]) -> Optional[str]:
    for a in argv:
        if a.startswith('__node:='):
            node = a.split(':=', 1)[1]
            ns = next((b.split(':=/', 1)[1] for b in argv if b.startswith('__ns:=')), None)
            return f'{ns}' if ns else node
    return None


def main(argv: Optional[list[str]] = None) -> int:
    """Run the chosen figures and print them."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--figures', default='lockstep,scale,latency,memory')
    parser.add_argument('--base', default=BASE, help='the commit to compare with')
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--scale-duration', type=float, default=40.0)
    parser.add_argument('--latency-duration', type=float, default=60.0)
    parser.add_argument('--memory-duration', type=float, default=3600.0)
    parser.add_argument('--memory-period', type=float, default=5.0)
    parser.add_argument('--memory-arrivals', type=float, default=0.03,
                        help='targets per second over the memory run (0: the two scripted)')
    args = parser.parse_args(argv)
    figures = args.figures.split(',')
    with tempfile.TemporaryDirectory(prefix='bench-nodes-') as tmp, worktree(args.base) as base:
        folder = Path(tmp)
        print(f'this tree: {ROOT} (HEAD {_head(ROOT)}, uncommitted changes included); base: '
              f'{args.base}; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores')
        if 'startup' in figures:
            figure_startup(base, folder, args.repeats)
        if 'lockstep' in figures:
            figure_rtf(base, folder, args.repeats, False, 120.0)
        if 'scale' in figures:
            figure_rtf(base, folder, args.repeats, True, args.scale_duration)
        if 'latency' in figures:
            figure_latency(base, folder, args.latency_duration, args.repeats)
        if 'memory' in figures:
            figure_memory(folder, args.memory_duration, args.memory_period,
                          args.memory_arrivals)
    return 0


def _head(tree: Path) -> str:
    return subprocess.run(['git', '-C', str(tree), 'rev-parse', '--short', 'HEAD'],
                          capture_output=True, text=True).stdout.strip()


if __name__ == '__main__':
    sys.exit(main())
