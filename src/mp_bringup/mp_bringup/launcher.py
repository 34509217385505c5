"""``marco_polo``: start every node of a scenario as its own process, and end the run.

Each node gets the scenario and its parameters through ``--ros-args``; their output is shown
line by line behind the node's name and kept in ``<output>/logs``. The run ends when the
simulator finishes (success) or when any node dies or Ctrl-C arrives; then every other node
is stopped (SIGINT, then SIGTERM, then SIGKILL, each with a deadline), the recorder last so
that the bag is closed with everything in it. Exit codes: 0 the run completed, 1 a node
failed, 2 bad input, 130 interrupted.
"""

import argparse
from dataclasses import dataclass, field
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import IO, Optional

from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario, Scenario, ScenarioError

RUN_MARKER = '.marco_polo_run'
"""File marking a folder as a launcher's output, so that a new run may replace it."""


@dataclass
class NodeSpec:
    """One process of the run."""

    name: str
    executable: str
    namespace: str = ''
    params: dict = field(default_factory=dict)
    essential: bool = True
    """If it exits before the run is over, the run has failed."""


def node_specs(scenario: Scenario, scenario_path: str, bag: Optional[Path],
               real_time_factor: float, lockstep: bool,
               sim_only: bool = False) -> list[NodeSpec]:
    """Return the processes of a run, in start order (the recorder first, stopped last)."""
    common = {'scenario': scenario_path}
    timed = {**common, 'use_sim_time': True}
    specs = []
    if bag is not None:
        specs.append(NodeSpec('recorder', 'recorder',
                              params={'output': str(bag), 'use_sim_time': True}))
    n = 0 if sim_only else len(scenario.pursuers)
    if not sim_only:
        specs.append(NodeSpec('tracker', 'tracker', params={**timed, 'lockstep': lockstep}))
        specs.append(NodeSpec('planner', 'planner', params={**timed, 'lockstep': lockstep}))
    for i in range(n):
        specs.append(NodeSpec(f'pursuit_{i}', 'pursuit', namespace=f'pursuer_{i}', params={
            **timed, 'answer_odometry': lockstep, 'wait_for_planner': lockstep}))
    # The sim last: it holds its first step until the others (and the recorder) listen.
    specs.append(NodeSpec('sim', 'sim', params={
        **common, 'real_time_factor': real_time_factor, 'lockstep': lockstep,
        'expected_controllers': n if lockstep else 0, 'lockstep_timeout': 5.0,
        'wait_for_stages': lockstep and not sim_only,
        # It waits only as long as needed; a loaded machine can take long to start 9 nodes.
        'start_timeout': 120.0,
        'wait_for_subscribers': bag is not None}))
    return specs


def _ros_value(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    return str(value)


def command_line(spec: NodeSpec) -> list[str]:
    """Return the command that starts ``spec`` (an executable of this environment)."""
    exe = shutil.which(spec.executable) or str(Path(sys.executable).parent / spec.executable)
    node_name = 'pursuit' if spec.namespace else spec.name
    cmd = [exe, '--ros-args', '-r', f'__node:={node_name}']
    if spec.namespace:
        cmd += ['-r', f'__ns:=/{spec.namespace}']
    for key, value in spec.params.items():
        cmd += ['-p', f'{key}:={_ros_value(value)}']
    return cmd


class Process:
    """A running node whose output is prefixed, shown and logged."""

    def __init__(self, spec: NodeSpec, env: dict, log_dir: Path, out: IO[str]):
        self.spec = spec
        self.lines: list[str] = []
        log_dir.mkdir(parents=True, exist_ok=True)
        self._log = open(log_dir / f'{spec.name}.log', 'w', encoding='utf-8')
        self.popen = subprocess.Popen(
            command_line(spec), env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, bufsize=1, start_new_session=True)
        self._reader = threading.Thread(target=self._pump, args=(out,), daemon=True)
        self._reader.start()

    def _pump(self, out: IO[str]) -> None:
        width = 10
        for line in self.popen.stdout:
            line = line.rstrip('\n')
            self.lines = (self.lines + [line])[-20:]
            self._log.write(line + '\n')
            out.write(f'[{self.spec.name:<{width}}] {line}\n')
            out.flush()

    def stop(self, deadline: float = 5.0) -> Optional[int]:
        """Stop the process (SIGINT, then SIGTERM, then SIGKILL); return its exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            if self.popen.poll() is not None:
                break
            try:
                self.popen.send_signal(sig)
                self.popen.wait(timeout=deadline)
            except subprocess.TimeoutExpired:
                continue
            except ProcessLookupError:
                break
        self.close()
        return self.popen.returncode

    def close(self) -> None:
        """Wait for the output to drain and close the log."""
        self._reader.join(timeout=2.0)
        self._log.close()


def prepare_output(output: Path) -> None:
    """Create the run folder; replace only an earlier run's folder, never anything else."""
    if output.exists():
        if not (output / RUN_MARKER).exists():
            raise FileExistsError(
                f'{output} exists and is not a marco_polo run folder: choose another --output')
        shutil.rmtree(output)
    output.mkdir(parents=True)
    (output / RUN_MARKER).write_text('written by marco_polo\n')


def run(specs: list[NodeSpec], output: Path, out: IO[str] = sys.stdout,
        env: Optional[dict] = None, time_limit: Optional[float] = None) -> int:
    """Start ``specs``, wait for the sim to finish or a node to fail, stop them all.

    Returns 0 when the sim finished, 1 when a node failed (or ``time_limit`` wall seconds
    passed), 130 on Ctrl-C.
    """
    env = dict(os.environ if env is None else env)
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.setdefault('ROS_LOG_DIR', str(output / 'ros_log'))
    procs: list[Process] = []
    status = 0
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    previous_term = signal.signal(signal.SIGTERM, lambda *_: interrupted.set())
    started = time.monotonic()
    try:
        for spec in specs:
            procs.append(Process(spec, env, output / 'logs', out))
            if spec.name == 'recorder':
                time.sleep(0.3)  # let it join the graph before the others publish
        while True:
            if interrupted.is_set():
                out.write('marco_polo: interrupted, stopping all nodes\n')
                status = 130
                break
            if time_limit is not None and time.monotonic() - started > time_limit:
                out.write(f'marco_polo: the run took longer than {time_limit:g} s, stopping\n')
                status = 1
                break
            ended = [p for p in procs if p.popen.poll() is not None]
            sim = next((p for p in ended if p.spec.name == 'sim'), None)
            if sim is not None and sim.popen.returncode == 0:
                break
            failed = [p for p in ended if p.spec.essential]
            if failed:
                p = failed[0]
                code = p.popen.returncode
                why = f'signal {-code}' if code < 0 else f'exit code {code}'
                out.write(f'marco_polo: node {p.spec.name!r} stopped with {why} before the run '
                          f'ended; last output:\n')
                for line in p.lines[-10:]:
                    out.write(f'    {line}\n')
                status = 1 if code != 2 else 2
                break
            time.sleep(0.05)
    finally:
        # Stop in reverse start order: the recorder (first started) closes its bag last.
        for p in reversed(procs):
            # The recorder takes what has already arrived before it closes the bag.
            p.stop(deadline=20.0 if p.spec.name == 'recorder' else 5.0)
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
    return status


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line interface of ``marco_polo``."""
    parser = argparse.ArgumentParser(
        prog='marco_polo', description='Run a Marco Polo scenario: every node as its own '
        'process over DDS, a recorded bag, a summary and a figure.')
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help='scenario file, or a shipped scenario name (default: %(default)s)')
    parser.add_argument('--output', type=Path, default=None,
                        help='run folder (default: output/<scenario name>)')
    parser.add_argument('--real-time-factor', type=float, default=0.0,
                        help='sim seconds per wall second, 0 = as fast as the lockstep chain '
                        'goes (default: %(default)s); 1 to watch it live')
    parser.add_argument('--no-lockstep', dest='lockstep', action='store_false',
                        help='let every node run free on sim-time timers (runs then depend '
                        'on timing) instead of the lockstep chain sim -> tracker -> planner '
                        '-> pursuits -> sim')
    parser.add_argument('--in-process', action='store_true',
                        help='no DDS: step the same cores in this process (the deterministic '
                        'runner; the same run as the nodes in lockstep), no bag')
    parser.add_argument('--no-record', dest='record', action='store_false',
                        help='do not record a bag (no summary or figure either)')
    parser.add_argument('--no-animation', dest='animation', action='store_false',
                        help='do not write run.gif (it takes about 15 s)')
    parser.add_argument('--sim-only', action='store_true',
                        help='run the simulator (and recorder) alone: the robots stand still')
    parser.add_argument('--time-limit', type=float, default=None,
                        help='wall seconds after which the run is stopped as failed')
    return parser


def main(argv: Optional[list[str]] = None) -> int:
    """Run a scenario end to end."""
    args = build_parser().parse_args(argv)
    if args.real_time_factor < 0:
        print('marco_polo: error: --real-time-factor must be >= 0', file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f'marco_polo: error: {exc}', file=sys.stderr)
        return 2
    output = args.output or Path('output') / scenario.name
    try:
        prepare_output(output)
    except (FileExistsError, OSError) as exc:
        print(f'marco_polo: error: {exc}', file=sys.stderr)
        return 2
    if args.in_process:
        from mp_bringup.report import write_report
        from mp_bringup.runner import run_in_process
        print(f'marco_polo: {scenario.name}: in-process runner -> {output}')
        try:
            run_data = run_in_process(scenario)
        except KeyboardInterrupt:
            print('marco_polo: interrupted (exit 130)')
            return 130
        report = write_report(scenario, run_data, output, args.animation)
        print(report.text)
        print('marco_polo: run completed (exit 0)')
        return 0
    bag = output / 'bag' if args.record else None
    specs = node_specs(scenario, scenario.source, bag, args.real_time_factor, args.lockstep,
                       args.sim_only)
    print(f'marco_polo: {scenario.name}: {", ".join(s.name for s in specs)} -> {output}')
    status = run(specs, output, time_limit=args.time_limit)
    if status == 0 and bag is not None:
        from mp_bringup.report import write_report
        report = write_report(scenario, bag, output, args.animation)
        print(report.text)
    print(f'marco_polo: {"run completed" if status == 0 else "run failed"} (exit {status})')
    return status


if __name__ == '__main__':
    sys.exit(main())
