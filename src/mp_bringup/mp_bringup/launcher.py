"""``marco_polo``: start every node of a scenario as its own process, and end the run.

Each node gets the scenario and its parameters through ``--ros-args``; their output is shown
line by line behind the node's name and kept in ``<output>/logs``. The run ends when the
simulator finishes (success) or when any node dies or Ctrl-C arrives; then every other node
is stopped (SIGINT, then SIGTERM, then SIGKILL, each with a deadline), the recorder last so
that the bag is closed with everything in it. Exit codes: 0 the run completed, 1 a node
failed (or ``--time-limit`` passed), 2 bad input, 3 the run completed degraded (the sim
stepped without every answer: a lockstep timeout, or the recorder fell behind; the sim's
status file says which steps; or a node was restarted), 130 interrupted.

With ``--respawn`` the planner and pursuits named are started again when they die before
the run ends (after ``--respawn-delay``, at most ``--respawn-limit`` times each, as
``launch_ros``'s ``respawn``): a restarted node gets back what it knew from latched and
periodic topics, and the run goes on, reported degraded with its restarts. The sim, the
recorder and the tracker are refused (:data:`NOT_RESPAWNABLE`).

The nodes die with the launcher however it ends, also by SIGKILL
(:func:`mp_msgs_py.nodes.die_with_launcher`: the launcher's pid in their environment), and
each node's log file is written line by line, so that it holds everything up to the end.
A bag that its recorder left incomplete (killed, crashed) is repaired at the end of the run
(:func:`mp_bringup.bag.repair_bag`, as ``bag_reindex`` does).

Each node's executable is found as ``ros2 run`` finds it, in the ament index (a colcon or
ROS install), else it is the node's module run by this Python (a pip install); never by
``PATH`` (:func:`executable_command`).

With ``--nodes`` a launcher starts only part of the run (:func:`select_nodes`), so that the
nodes of one run can be spread over several hosts: every host runs the launcher with the
same scenario and options and its own ``--nodes``. The sim holds its first step until the
nodes of every host are in the graph; a launcher without the sim follows it by ``/clock``
(:class:`SimWatch`) and ends when the sim has simulated the scenario's duration and left.
"""

import argparse
import contextlib
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from typing import Any, Collection, IO, Mapping, Optional, Sequence

from mp_msgs_py.config import ConfigError, from_parameters, params_of, unknown
from mp_msgs_py.parameter_text import rcl_value
from mp_msgs_py.scenario import DEFAULT_SCENARIO, load_scenario, Scenario, ScenarioError

RUN_MARKER = '.marco_polo_run'
"""File marking a folder as a launcher's output, so that a new run may replace it."""
SIM_STATUS = 'sim_status.json'
"""The sim's status file in the run folder (its ``status_file`` parameter)."""
DEGRADED = 3
"""Exit code of a run that completed degraded."""
LAUNCHER_PID = 'MARCO_POLO_LAUNCHER_PID'
"""What the nodes find the launcher's pid in (:data:`mp_msgs_py.nodes.LAUNCHER_PID`)."""


@dataclass
class NodeSpec:
    """One process of the run."""

    name: str
    executable: str
    package: str = ''
    """The ament package that installs ``executable``."""
    namespace: str = ''
    params: dict = field(default_factory=dict)
    essential: bool = True
    """If it exits before the run is over, the run has failed."""
    batch: bool = False
    """Run it under Linux's ``SCHED_BATCH`` (:func:`set_batch`)."""


def node_specs(scenario: Scenario, scenario_path: str, bag: Optional[Path], lockstep: bool,
               sim_only: bool = False,
               params: Optional[Mapping[str, Mapping[str, Any]]] = None,
               status_file: Optional[Path] = None) -> list[NodeSpec]:
    """Return the processes of a run, in start order (the recorder first, stopped last).

    ``params`` are the user's parameters by node (``sim``, ``tracker``, ``planner``,
    ``pursuit`` for every pursuit node), checked by :func:`node_parameters`; every other
    value is the node's own default, except the lockstep wiring set here. ``status_file``:
    where the sim writes how the run went (:func:`run` reads it). In lockstep every process
    but the sim runs as a batch process (:func:`set_batch`).
    """
    params = params or {}
    common = {'scenario': scenario_path}
    # In lockstep a stage acts on the step notices' stamps and reads no clock: off /clock,
    # each of them is spared a message (and the sim a reader) every step.
    timed = {**common, 'use_sim_time': not lockstep}
    specs = []
    if bag is not None:
        specs.append(NodeSpec('recorder', 'recorder', package='mp_bringup', batch=lockstep,
                              params={'output': str(bag), 'use_sim_time': True}))
    n = 0 if sim_only else len(scenario.pursuers)
    if not sim_only:
        specs.append(NodeSpec('tracker', 'tracker', package='mp_tracker', batch=lockstep, params={
            **timed, 'lockstep': lockstep, **params.get('tracker', {})}))
        specs.append(NodeSpec('planner', 'planner', package='mp_planner', batch=lockstep, params={
            **timed, 'lockstep': lockstep, **params.get('planner', {})}))
    for i in range(n):
        specs.append(NodeSpec(f'pursuit_{i}', 'pursuit', package='mp_pursuit',
                              namespace=f'pursuer_{i}', batch=lockstep, params={
                                  **timed, 'answer_odometry': lockstep,
                                  'wait_for_planner': lockstep, **params.get('pursuit', {})}))
    # The sim last: it holds its first step until the others (and the recorder) listen.
    specs.append(NodeSpec('sim', 'sim', package='mp_sim', params={
        **common, 'lockstep': lockstep, 'exit_at_end': True,
        'expected_controllers': n if lockstep else 0,
        'wait_for_stages': lockstep and not sim_only, 'wait_for_subscribers': bag is not None,
        **({'status_file': str(status_file)} if status_file is not None else {}),
        **params.get('sim', {})}))
    return specs


PURSUIT_GROUP = 'pursuit'
"""In ``--nodes``: every pursuit node of the run."""


def select_nodes(specs: list[NodeSpec], wanted: Sequence[str],
                 option: str = '--nodes') -> list[NodeSpec]:
    """Return the specs of ``wanted`` (this host's part of the run), in start order.

    A name is a node's (``recorder``, ``tracker``, ``planner``, ``sim``, ``pursuit_<i>``) or
    ``pursuit`` for every pursuit. The specs are those of the whole run, so that a part
    gets the same parameters as in a run on one host (the sim still waits for every
    controller, wherever it runs).

    Raises:
        ValueError: naming the first name that is not a node of this run.

    """
    known = [s.name for s in specs]
    pursuits = [s.name for s in specs if s.namespace]
    chosen: set[str] = set()
    for name in wanted:
        if name == PURSUIT_GROUP and pursuits:
            chosen.update(pursuits)
        elif name in known:
            chosen.add(name)
        else:
            offered = [n for n in known if n not in pursuits] + (
                [PURSUIT_GROUP, f'{pursuits[0]}..{pursuits[-1]}'] if pursuits else [])
            raise ValueError(f'{option}: no node {name!r} in this run (nodes: '
                             f'{", ".join(offered)})')
    if not chosen:
        raise ValueError(f'{option}: names no node')
    return [s for s in specs if s.name in chosen]


NOT_RESPAWNABLE = {
    'sim': 'its world is the run',
    'recorder': 'a new recorder would start a new bag',
    'tracker': 'a new tracker would number its tracks from 0 again, and the planner and '
               'the pursuits know the old tracks by those numbers',
}
"""The nodes that ``--respawn`` refuses, and why. The planner and the pursuits get back
what they knew from the others' latched and periodic topics (plans and targets latched,
captures kept for late joiners, tracks, event counts and odometry at every update)."""


def respawn_names(specs: list[NodeSpec], wanted: Sequence[str]) -> set[str]:
    """Return the names of the nodes of ``wanted`` that may be restarted (``--respawn``).

    Names as for :func:`select_nodes`, among ``specs`` (this host's part of the run).

    Raises:
        ValueError: naming a name that is not a node of ``specs``, or a node that cannot be
            restarted (:data:`NOT_RESPAWNABLE`), and why.

    """
    chosen = select_nodes(specs, wanted, option='--respawn')
    for spec in chosen:
        if spec.name in NOT_RESPAWNABLE:
            raise ValueError(f'--respawn: {spec.name} cannot be restarted: '
                             f'{NOT_RESPAWNABLE[spec.name]}')
    return {spec.name for spec in chosen}


def node_parameters(assignments: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Return ``NODE.NAME=VALUE`` assignments as {node: {parameter: value}}, each checked.

    A value is read as ``--ros-args -p`` reads it (:func:`mp_msgs_py.parameter_text.rcl_value`:
    ``1e3`` a float, ``y`` a bool); then it must be a parameter of
    that node's stage (:data:`mp_bringup.runner.STAGE_CONFIGS`) or of its node's transport
    (:class:`mp_sim.sim_node.SimNodeConfig`, :class:`mp_tracker.tracker_node.TrackerNodeConfig`),
    in its range. The values returned are the
    configs' own (``2`` for a float parameter becomes ``2.0``), so a node gets the type it
    declares.

    Raises:
        ConfigError: naming the assignment and why it cannot work.

    """
    if not assignments:
        return {}  # and no import of the nodes' modules (rclpy) for a run in process
    from mp_bringup.runner import STAGE_CONFIGS
    from mp_sim.sim_node import SimNodeConfig
    from mp_tracker.tracker_node import TrackerNodeConfig
    node_configs = {'sim': [SimNodeConfig], 'tracker': [TrackerNodeConfig]}
    raw: dict[str, dict[str, Any]] = {}
    for text in assignments:
        key, sep, value = text.partition('=')
        node, dot, name = key.partition('.')
        if not sep or not dot or not name:
            raise ConfigError(text, 'expected NODE.NAME=VALUE, for example tracker.k_confirm=2')
        try:
            raw.setdefault(node, {})[name] = rcl_value(value) if value else ''
        except ValueError:  # not one YAML value: the text itself (a node gets it quoted)
            raw.setdefault(node, {})[name] = value
    out: dict[str, dict[str, Any]] = {}
    for node, values in raw.items():
        if node not in STAGE_CONFIGS:
            raise ConfigError(f'{node}.*', f'no node {node!r} (nodes: '
                              f'{", ".join(STAGE_CONFIGS)})')
        classes = [STAGE_CONFIGS[node], *node_configs.get(node, [])]
        wired = WIRED.get(node, {})
        out[node] = {}
        for name, value in values.items():
            if name in wired:
                raise ConfigError(f'{node}.{name}', f'set by the launcher: {wired[name]}')
            owner = next((c for c in classes if name in c.__dataclass_fields__), None)
            if owner is None:
                raise ConfigError(f'{node}.{name}', unknown(name, [
                    n for c in classes for n, *_ in params_of(c) if n not in wired]))
            try:
                config = from_parameters(owner, {name: value})
            except ConfigError as exc:
                raise ConfigError(f'{node}.{exc.name}', exc.reason) from None
            out[node][name] = getattr(config, name)
    return out


WIRED = {
    'sim': {'lockstep': 'lockstep unless --no-lockstep',
            'expected_controllers': "the run's pursuits, in lockstep",
            'wait_for_stages': 'in lockstep, unless --sim-only',
            'wait_for_subscribers': 'when the run is recorded (not with --no-record)',
            'status_file': 'in the run folder, where the launcher reads how the run went',
            'exit_at_end': 'the run ends when the sim has simulated the duration'},
    'tracker': {'lockstep': 'lockstep unless --no-lockstep'},
}
"""The node parameters :func:`node_specs` sets for the run, by node, and how: given with
``-p`` they would undo the run's own wiring (a sim that never exits, one stage free-running
while the others wait for it)."""


def _ros_value(value: object) -> str:
    """Return ``value`` as ``-p name:=value`` text, which rcl reads as YAML."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        # Double-quoted with escapes, a string stays the string it is: plain, a path holding
        # ' #', ': ' or '[', or one that reads as a number or a bool ('2024', 'on'), would
        # not; nor would a line break or a control character, in single quotes.
        return ''.join(f'\\u{ord(c):04x}' if _yaml_escaped(ord(c)) else c
                       for c in json.dumps(value, ensure_ascii=False))
    return str(value)


def _yaml_escaped(code: int) -> bool:
    """Return whether YAML wants code point ``code`` escaped where JSON leaves it as is."""
    return 0x7f <= code <= 0x9f or code in (0x2028, 0x2029, 0xfeff, 0xfffe, 0xffff)


def installed_executable(package: str, executable: str) -> Optional[str]:
    """Return ``<prefix>/lib/<package>/<executable>`` as ``ros2 run`` finds it, or None.

    The prefix is the package's in the ament index (``AMENT_PREFIX_PATH``: a colcon
    install, a ROS install); None when the index does not have the package or the package
    no such executable there.
    """
    from ament_index_python.packages import get_package_prefix, PackageNotFoundError
    try:
        prefix = get_package_prefix(package)
    except (PackageNotFoundError, OSError, ValueError):  # OSError: AMENT_PREFIX_PATH unset
        return None
    path = Path(prefix) / 'lib' / package / executable
    return str(path) if path.is_file() and os.access(path, os.X_OK) else None


def _distribution_key(name: str) -> str:
    return re.sub(r'[-_.]+', '_', name).lower()


def entry_point_module(package: str, executable: str) -> Optional[str]:
    """Return the module whose ``main`` the package's console script ``executable`` runs.

    Read from the installed distribution's entry points (setup.py: ``sim =
    mp_sim.sim_node:main``); None if this Python environment has no such script.
    """
    # Here, not at the top: some 20 ms of every start, a run in process never needs it.
    from importlib.metadata import entry_points
    for ep in entry_points(group='console_scripts', name=executable):
        if ep.dist is None or _distribution_key(ep.dist.name) == _distribution_key(package):
            return ep.module
    return None


def executable_command(spec: NodeSpec) -> list[str]:
    """Return the program (and its first arguments) that runs ``spec``'s node.

    The ROS way first: the package's executable in the ament index, where ``ros2 run``
    finds it. Otherwise (a pip or editable install, as ``scripts/bootstrap.sh`` makes, where
    the index may be unset or not have the package) the node's module with this Python
    (``python -m mp_sim.sim_node``; every node module ends in ``sys.exit(main())``). Never a
    program found on ``PATH``: an unrelated ``sim`` there is never started. An executable
    given as a path is run as it is.

    Raises:
        FileNotFoundError: when neither has the executable (the message says where it looked).

    """
    if os.sep in spec.executable:
        return [spec.executable]
    if not spec.package:
        raise FileNotFoundError(f'node {spec.name!r}: executable {spec.executable!r} has no '
                                'package to find it in')
    exe = installed_executable(spec.package, spec.executable)
    if exe is not None:
        return [exe]
    module = entry_point_module(spec.package, spec.executable)
    if module is not None:
        return [sys.executable, '-m', module]
    raise FileNotFoundError(
        f'node {spec.name!r}: package {spec.package!r} has no executable '
        f'{spec.executable!r}: not in the ament index (AMENT_PREFIX_PATH='
        f'{os.environ.get("AMENT_PREFIX_PATH", "")!r}) nor a console script of '
        f'{sys.executable}')


def command_line(spec: NodeSpec) -> list[str]:
    """Return the command that starts ``spec`` (see :func:`executable_command`)."""
    node_name = 'pursuit' if spec.namespace else spec.name
    cmd = [*executable_command(spec), '--ros-args', '-r', f'__node:={node_name}']
    if spec.namespace:
        cmd += ['-r', f'__ns:=/{spec.namespace}']
    for key, value in spec.params.items():
        cmd += ['-p', f'{key}:={_ros_value(value)}']
    return cmd


def set_batch(pid: int) -> bool:
    """Put process ``pid`` under ``SCHED_BATCH`` (Linux; no privilege needed); return if done.

    A batch process woken by a message does not preempt the one that sent it. In lockstep a
    stage publishes a step's messages (the sim some twenty: odometries, poses, detections,
    its notice) to processes that only wait for them, on a machine with fewer cores than
    processes; woken at each, they would interrupt it at each, and the chain waits for its
    last. The policy is kept across exec and by the threads made after it is set (DDS's
    are made once the node starts). Elsewhere (not Linux) the process stays as it is.
    """
    try:
        os.sched_setscheduler(pid, os.SCHED_BATCH, os.sched_param(0))
    except (AttributeError, OSError):  # not Linux, or the process is gone already
        return False
    return True


class Process:
    """A running node whose output is prefixed, shown and logged."""

    def __init__(self, spec: NodeSpec, env: dict, log_dir: Path, out: IO[str],
                 command: Optional[list[str]] = None, restart: int = 0):
        """Start ``spec``; ``restart`` > 0: its restart number (its log is appended to)."""
        self.spec = spec
        self.lines: list[str] = []
        self.command = command_line(spec) if command is None else command
        log_dir.mkdir(parents=True, exist_ok=True)
        # Line buffered: a launcher killed outright leaves every line written so far.
        self._log = open(log_dir / f'{spec.name}.log', 'a' if restart else 'w',
                         encoding='utf-8', buffering=1)
        if restart:
            self._log.write(f'--- marco_polo: restart {restart} ---\n')
        # The environment is passed through whole: the ROS wheels' bootstrap hook needs
        # LD_LIBRARY_PATH together with its guard variable.
        self.popen = subprocess.Popen(
            self.command, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True, bufsize=1, start_new_session=True)
        if spec.batch:
            set_batch(self.popen.pid)  # at once: its threads come later, as the node starts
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

    def close(self) -> None:
        """Wait for the output to drain and close the log."""
        self._reader.join(timeout=2.0)
        self._log.close()


def stop_all(procs: Sequence[Process], deadline: float = 5.0) -> None:
    """Stop processes together: SIGINT to all, then SIGTERM, then SIGKILL to those left.

    Each signal gets ``deadline`` seconds for every process it went to. A node's shutdown
    (its DDS participant leaving) takes some 0.2 s, which one after the other added up to
    1.4 s at the end of every run of nine processes.
    """
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
        alive = [p for p in procs if p.popen.poll() is None]
        if not alive:
            break
        for p in alive:
            try:
                p.popen.send_signal(sig)
            except ProcessLookupError:
                pass
        end = time.monotonic() + deadline
        for p in alive:
            try:
                p.popen.wait(timeout=max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    for p in procs:
        p.close()


OUTPUT_ROOT = Path('output')
"""Where a run's folder goes by default: ``output/<scenario name>``."""


def default_output(name: str, root: Path = OUTPUT_ROOT) -> Path:
    """Return ``root/name``, refusing a name that would lead out of ``root``.

    Scenario names are checked when a scenario loads (letters, digits, ``_ . -``); this
    holds even for a name that was not (a path, ``..``) or a symbolic link inside ``root``.
    """
    path = root / name
    if path.resolve().parent != root.resolve() or name in ('', '.', '..'):
        raise OSError(f'scenario name {name!r} does not name a folder inside {root}/: '
                      'choose --output')
    return path


def prepare_output(output: Path) -> None:
    """Create the run folder; replace only an earlier run's folder, never anything else."""
    if output.exists():
        if not (output / RUN_MARKER).exists():
            raise FileExistsError(
                f'{output} exists and is not a marco_polo run folder: choose another --output')
        shutil.rmtree(output)
    output.mkdir(parents=True)
    (output / RUN_MARKER).write_text('written by marco_polo\n')


def degradation(status_file: Path) -> Optional[str]:
    """Return what degraded a run by the sim's status file, None if nothing did.

    A lockstep timeout (the sim stepped without a stage's answer, applying the late
    pursuers' previous commands) or a wait for the recorder that timed out (the bag may
    miss messages). A missing or unreadable file is itself a degradation.
    """
    try:
        status = json.loads(status_file.read_text())
    except (OSError, ValueError) as exc:
        return f'the sim left no readable status ({status_file}: {exc})'
    parts = []
    timeouts = status.get('lockstep_timeouts', 0)
    if timeouts:
        steps = status.get('timed_out_steps', [])
        late = sorted({i for _, who in steps for i in who})
        shown = ', '.join(f'{t:.2f}' for t, _ in steps[:8]) + (', ...' if len(steps) > 8 else '')
        parts.append(f'{timeouts} lockstep timeouts: the steps after t = {shown} s were taken '
                     f"without every answer (late: {', '.join(f'pursuer_{i}' for i in late)}; "
                     'the sim applied their previous commands)')
    waits = status.get('recorder_wait_timeouts', 0)
    if waits:
        parts.append(f'{waits} waits for the recorder timed out (the bag may miss messages)')
    return '; '.join(parts) or None


END_GRACE = 10.0
"""Wall seconds a launcher without the sim waits, once the sim has simulated the end, for
it to leave the graph (in lockstep it steps no more once the pursuits answered the last
step; stopping them before that would make it time out)."""


class SimWatch:
    """Follows a sim that runs on another host: its time on ``/clock``, its presence.

    Its own participant (a private context, in the domain of ``ROS_DOMAIN_ID``) with one
    subscription; :meth:`poll` spins it.
    """

    def __init__(self, domain_id: Optional[int] = None):
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock as ClockMsg

        from mp_msgs_py import conversions as cv, names, qos
        from mp_msgs_py.startup import MatchReporter
        self.t: Optional[float] = None
        """The last sim time received (None before the first)."""
        self._context = Context()
        kwargs = {} if domain_id is None else {'domain_id': domain_id}
        rclpy.init(context=self._context, **kwargs)
        self._node = rclpy.create_node(f'marco_polo_{os.getpid()}', context=self._context,
                                       start_parameter_services=False)
        self._sub = self._node.create_subscription(
            ClockMsg, names.CLOCK, lambda msg: setattr(self, 't', cv.time_from_msg(msg.clock)),
            qos.CLOCK)
        # A reader of /clock, which a lockstep sim's start waits on: say whom it matched.
        self._reporter = MatchReporter(self._node)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)

    @property
    def present(self) -> bool:
        """Whether a ``/clock`` publisher (the sim) is in the graph."""
        return self._sub.get_publisher_count() > 0

    def poll(self, timeout: float) -> None:
        """Take what has arrived, waiting at most ``timeout`` wall seconds."""
        self._executor.spin_once(timeout_sec=timeout)

    def close(self) -> None:
        """Leave the graph."""
        self._executor.shutdown(timeout_sec=1.0)
        self._node.destroy_node()
        self._context.try_shutdown()


def _domain(env: Mapping[str, str]) -> Optional[int]:
    try:
        return int(env['ROS_DOMAIN_ID'])
    except (KeyError, ValueError):
        return None


def run(specs: list[NodeSpec], output: Path, out: IO[str] = sys.stdout,
        env: Optional[dict] = None, time_limit: Optional[float] = None,
        end: Optional[float] = None, respawn: Collection[str] = frozenset(),
        respawn_delay: float = 1.0, respawn_limit: int = 3) -> int:
    """Start ``specs``, wait for the sim to finish or a node to fail, stop them all.

    Returns 0 when the sim finished, 3 when it finished but its status file says the run
    was degraded or a node was restarted, 1 when a node failed (or ``time_limit`` wall
    seconds passed), 130 on Ctrl-C. A node named in ``respawn`` (:func:`respawn_names`)
    that dies before the run ends is started again after ``respawn_delay`` wall seconds,
    at most ``respawn_limit`` times (as ``launch_ros``'s ``respawn``), except after exit
    code 2 (bad input: it would fail again); its log goes on in the same file. In lockstep
    the sim steps without it until it is back (lockstep timeouts), so the run is reported
    degraded. Without the sim among ``specs`` (it runs on another host), the sim is followed
    on ``/clock`` (:class:`SimWatch`): finished once its time reached ``end`` (the
    scenario's duration) and it left the graph, or :data:`END_GRACE` after that time; a
    sim that leaves before (its host ended, the link is down) is reported and waited for
    (its degradation, if any, is reported on its own host).
    """
    env = dict(os.environ if env is None else env)
    env[LAUNCHER_PID] = str(os.getpid())
    env.setdefault('PYTHONUNBUFFERED', '1')
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    env.setdefault('ROS_LOG_DIR', str(output / 'ros_log'))
    try:
        commands = [command_line(spec) for spec in specs]  # every one found before any starts
    except FileNotFoundError as exc:
        out.write(f'marco_polo: cannot start the run: {exc}\n')
        return 1
    procs: list[Process] = []
    status = 0
    watch = None
    if not any(spec.name == 'sim' for spec in specs):
        if end is None:
            raise ValueError('a run without the sim needs the sim time it ends at (end)')
        watch = SimWatch(_domain(env))
        out.write('marco_polo: the sim runs on another host: following it on /clock\n')
    remote = _RemoteSim(end if end is not None else 0.0, out)
    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    previous_term = signal.signal(signal.SIGTERM, lambda *_: interrupted.set())
    started = time.monotonic()
    restarts: dict[str, int] = {}
    """Restarts so far, by node."""
    pending: dict[str, float] = {}
    """Nodes to restart, by name: when (monotonic)."""
    try:
        for spec, command in zip(specs, commands):
            procs.append(Process(spec, env, output / 'logs', out, command))
            program = command[:command.index('--ros-args')]
            out.write(f'marco_polo: started {spec.name} (pid {procs[-1].popen.pid}): '
                      f'{" ".join(program)}\n')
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
            if watch is not None and remote.finished(watch.t, watch.present):
                break
            ended = [p for p in procs if p.popen.poll() is not None]
            sim = next((p for p in ended if p.spec.name == 'sim'), None)
            if sim is not None and sim.popen.returncode == 0:
                status_file = sim.spec.params.get('status_file')
                why = [degradation(Path(status_file)) if status_file else None]
                if restarts:
                    why.append('restarted ' + ', '.join(
                        f'{name} {k} time{"s" if k > 1 else ""}'
                        for name, k in sorted(restarts.items())))
                if any(why):
                    out.write(f'marco_polo: the run is degraded: '
                              f'{"; ".join(w for w in why if w)}\n')
                    status = DEGRADED
                break
            failed = [p for p in ended if p.spec.essential and p.spec.name not in pending]
            for p in [p for p in failed if _restartable(p, respawn, restarts, respawn_limit)]:
                failed.remove(p)
                p.close()
                restarts[p.spec.name] = restarts.get(p.spec.name, 0) + 1
                pending[p.spec.name] = time.monotonic() + respawn_delay
                out.write(f'marco_polo: node {p.spec.name!r} stopped with '
                          f'{_how(p.popen.returncode)} before the run ended; restarting it in '
                          f'{respawn_delay:g} s (restart {restarts[p.spec.name]} of at most '
                          f'{respawn_limit}); last output:\n')
                for line in p.lines[-10:]:
                    out.write(f'    {line}\n')
            if failed:
                p = failed[0]
                code = p.popen.returncode
                out.write(f'marco_polo: node {p.spec.name!r} stopped with {_how(code)} before '
                          f'the run ended; last output:\n')
                for line in p.lines[-10:]:
                    out.write(f'    {line}\n')
                status = 1 if code != 2 else 2
                break
            for name, at in list(pending.items()):
                if time.monotonic() >= at:
                    k = next(i for i, p in enumerate(procs) if p.spec.name == name)
                    procs[k] = Process(procs[k].spec, env, output / 'logs', out,
                                       procs[k].command, restart=restarts[name])
                    del pending[name]
                    out.write(f'marco_polo: restarted {name} (pid {procs[k].popen.pid})\n')
            if watch is not None:
                watch.poll(0.05)
            else:
                time.sleep(0.05)
    finally:
        if watch is not None:
            watch.close()
        # Every node but the recorder at once, then the recorder, which takes what has
        # already arrived before it closes the bag.
        running = [p for p in procs if p.popen.poll() is None]
        stop_all([p for p in procs if p.spec.name != 'recorder'], deadline=5.0)
        stop_all([p for p in procs if p.spec.name == 'recorder'], deadline=20.0)
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
        # A node stops on SIGINT with exit code 0: a crash in its teardown, or one that had to
        # be killed, is said, though what it made is complete. (Stopped before it set its
        # handlers, still starting, a node ends by SIGINT or SIGTERM itself: not said.)
        for p in running:
            if p.popen.returncode and -p.popen.returncode not in (signal.SIGINT, signal.SIGTERM):
                out.write(f'marco_polo: node {p.spec.name!r} ended with '
                          f'{_how(p.popen.returncode)} as it was stopped\n')
        for p in procs:
            if p.spec.name == 'recorder' and 'output' in p.spec.params:
                repair_if_needed(Path(p.spec.params['output']), p.popen.returncode, out)
    return status


def _how(code: int) -> str:
    return f'signal {-code}' if code < 0 else f'exit code {code}'


def _restartable(p: Process, respawn: Collection[str], restarts: Mapping[str, int],
                 limit: int) -> bool:
    return (p.spec.name in respawn and p.popen.returncode != 2
            and restarts.get(p.spec.name, 0) < limit)


class _RemoteSim:
    """What the launcher says of a sim on another host, and when that sim has finished."""

    def __init__(self, end: float, out: IO[str]):
        self.end = end
        self._out = out
        self._was_present = False
        self._end_seen: Optional[float] = None

    def finished(self, t: Optional[float], present: bool) -> bool:
        """Return whether the sim has finished, by its time ``t`` and its ``present``."""
        now = time.monotonic()
        if present != self._was_present and (t is None or t < self.end - 1e-6):
            shown = 'before its first step' if t is None else f'at t = {t:.2f} s'
            self._out.write(
                f'marco_polo: the sim is in the graph ({shown})\n' if present else
                f'marco_polo: the sim left the graph {shown} before the end '
                f'({self.end:g} s): its host stopped or the link is down; waiting for it\n')
        self._was_present = present
        if t is None or t < self.end - 1e-6:
            return False
        if self._end_seen is None:
            self._end_seen = now
        if not present or now - self._end_seen > END_GRACE:
            self._out.write(f'marco_polo: the sim (on another host) simulated the end '
                            f'(t = {t:.2f} s)\n')
            return True
        return False


def repair_if_needed(bag: Path, code: Optional[int], out: IO[str]) -> None:
    """Repair the bag of a recorder that did not close it (killed, crashed)."""
    from mp_bringup.bag import is_complete, repair_bag
    if not bag.exists() or is_complete(bag):
        return
    how = f'signal {-code}' if code is not None and code < 0 else f'exit code {code}'
    out.write(f'marco_polo: the recorder ended with {how} and left the bag incomplete: '
              'repairing it (bag_reindex)\n')
    try:
        out.write(f'marco_polo: {repair_bag(bag).text()}\n')
    except (ValueError, OSError) as exc:
        out.write(f'marco_polo: the bag cannot be repaired: {exc}\n')


def _refused_options(args: argparse.Namespace) -> str:
    """Return why these options cannot go together, '' if they can."""
    if args.time_limit is not None and not args.time_limit > 0.0:
        return f'--time-limit must be a number of seconds > 0, got {args.time_limit:g}'
    if args.in_process:
        for given, option, why in (
                (args.nodes is not None, '--nodes', 'starts node processes; --in-process has '
                 'none'),
                (args.respawn is not None, '--respawn', 'restarts node processes; '
                 '--in-process has none'),
                (args.sim_only, '--sim-only', 'runs the sim node alone; --in-process steps '
                 'every stage'),
                (not args.record, '--no-record', 'drops the bag and the report drawn from it; '
                 '--in-process records no bag and always writes its report'),
                (not args.lockstep, '--no-lockstep', 'lets the nodes run free; --in-process '
                 'steps every stage in turn, always'),
                (args.real_time_factor is not None, '--real-time-factor', 'paces the sim '
                 'node; --in-process runs as fast as it can')):
            if given:
                return f'{option} {why}'
    return ''


def _node_only(params: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Return the ``NODE.NAME`` of ``params`` that only a node has (no stage's field)."""
    from mp_bringup.runner import STAGE_CONFIGS
    return [f'{node}.{name}' for node, values in params.items() for name in values
            if name not in STAGE_CONFIGS[node].__dataclass_fields__]


def _os_reason(exc: OSError) -> str:
    """Return an OSError's reason and the file it names, without its errno."""
    reason = exc.strerror or str(exc)
    return f'{reason} ({exc.filename})' if exc.filename else reason


def _finite(text: str) -> float:
    """Return a finite number (an argparse type: 'nan' or 'inf' is no time, no factor)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'{text!r} is not a finite number')
    return value


def _inside(path: Path, folder: Path) -> bool:
    """Return whether ``path`` is ``folder`` or lies under it, as named or links resolved.

    Either way counts: replacing the folder removes a link inside it as well as a file.
    """
    def under(p: Path, f: Path) -> bool:
        return p == f or f in p.parents

    named = under(Path(os.path.abspath(path)), Path(os.path.abspath(folder)))
    try:
        return named or under(path.resolve(), folder.resolve())
    except (OSError, RuntimeError):  # a loop of links
        return named


class _TimeLimitError(Exception):
    """The in-process run passed ``--time-limit`` at simulated time ``t``."""

    def __init__(self, t: float):
        super().__init__(t)
        self.t = t


@contextlib.contextmanager
def _in_process_steps(limit: Optional[float], duration: float, show: bool):
    """Yield the ``on_step`` of an in-process run: its ``limit`` (wall seconds) and its bar.

    The bar (``show``: a terminal) goes to stderr, as the benchmark's does: a long scenario
    otherwise runs for minutes without a word.
    """
    deadline = None if limit is None else time.monotonic() + limit
    bar = None
    if show:
        from tqdm import tqdm
        bar = tqdm(total=round(duration, 3), unit='sim s', file=sys.stderr, leave=False,
                   desc='in-process run', bar_format='{desc}: {percentage:3.0f}%|{bar}| '
                   '{n:.1f}/{total:g} sim s [{elapsed}<{remaining}]', mininterval=0.5)

    def on_step(t: float) -> None:
        if deadline is not None and time.monotonic() > deadline:
            raise _TimeLimitError(t)
        if bar is not None and t - bar.n >= 1.0:
            bar.update(t - bar.n)

    try:
        yield on_step if (deadline is not None or bar is not None) else None
    finally:
        if bar is not None:
            bar.close()


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line interface of ``marco_polo``."""
    parser = argparse.ArgumentParser(
        prog='marco_polo', description='Run a Marco Polo scenario: every node as its own '
        'process over DDS, a recorded bag, a summary and a figure.')
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help='scenario file, or a shipped scenario name (default: %(default)s)')
    parser.add_argument('--output', type=Path, default=None,
                        help='run folder (default: output/<scenario name>)')
    parser.add_argument('--real-time-factor', type=_finite, default=None,
                        help='sim seconds per wall second, 0 = as fast as the lockstep chain '
                        "goes (default: the sim node's, 0); 1 to watch it live (the same as "
                        '-p sim.real_time_factor=1)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NODE.NAME=VALUE',
                        help='a node parameter (repeatable), for the nodes and the in-process '
                        'runner alike: NODE is sim, tracker, planner or pursuit (every pursuit '
                        'node), for example -p tracker.k_confirm=2 -p planner.replan_rate=2')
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
                        help='do not write run.gif (it takes some seconds)')
    parser.add_argument('--sim-only', action='store_true',
                        help='run the simulator (and recorder) alone: the robots stand still')
    parser.add_argument('--time-limit', type=_finite, default=None,
                        help='wall seconds (> 0) after which the run is stopped as failed '
                        '(exit 1), in process too')
    parser.add_argument('--nodes', default=None, metavar='NODE[,NODE...]',
                        help='start only these nodes, the part of the run on this host '
                        '(recorder, sim, tracker, planner, pursuit = every pursuit, or '
                        'pursuit_<i>); the other hosts run the rest with the same scenario '
                        'and options (default: every node)')
    parser.add_argument('--respawn', default=None, metavar='NODE[,NODE...]',
                        help='restart these nodes when they die before the run ends '
                        '(planner, pursuit = every pursuit, or pursuit_<i>); the run then '
                        'ends degraded (exit 3), the restarts reported')
    parser.add_argument('--respawn-delay', type=_finite, default=1.0, metavar='S',
                        help='wall seconds before a restart (default: %(default)s)')
    parser.add_argument('--respawn-limit', type=int, default=3, metavar='N',
                        help='restarts of each node at most (default: %(default)s)')
    return parser


def main(argv: Optional[list[str]] = None) -> int:
    """Run a scenario end to end."""
    args = build_parser().parse_args(argv)
    refused = _refused_options(args)
    if refused:
        print(f'marco_polo: error: {refused}', file=sys.stderr)
        return 2
    if args.real_time_factor is not None:
        args.param.append(f'sim.real_time_factor={args.real_time_factor!r}')
    try:
        params = node_parameters(args.param)
        scenario = load_scenario(args.scenario)
    except (ConfigError, ScenarioError) as exc:
        print(f'marco_polo: error: {exc}', file=sys.stderr)
        return 2
    only = _node_only(params) if args.in_process else []
    if only:
        print(f'marco_polo: error: -p {only[0]} is a parameter of the node, not of its stage: '
              '--in-process has no nodes', file=sys.stderr)
        return 2
    try:
        output = args.output or default_output(scenario.name)
    except OSError as exc:
        print(f'marco_polo: error: {exc}', file=sys.stderr)
        return 2
    bag = output / 'bag' if args.record else None
    specs = node_specs(scenario, scenario.source, bag, args.lockstep, args.sim_only, params,
                       status_file=output / SIM_STATUS)
    part = ''
    if args.nodes is not None:
        try:
            specs = select_nodes(specs, [n.strip() for n in args.nodes.split(',') if n.strip()])
        except ValueError as exc:
            print(f'marco_polo: error: {exc}', file=sys.stderr)
            return 2
        part = " (this host's part of the run: --nodes)"
    respawn: set[str] = set()
    if args.respawn is not None:
        if not (0.0 <= args.respawn_delay <= 600.0) or not (1 <= args.respawn_limit <= 1000):
            print('marco_polo: error: --respawn-delay must be in [0, 600] s and '
                  '--respawn-limit in [1, 1000]', file=sys.stderr)
            return 2
        try:
            respawn = respawn_names(specs, [n.strip() for n in args.respawn.split(',')
                                            if n.strip()])
        except ValueError as exc:
            print(f'marco_polo: error: {exc}', file=sys.stderr)
            return 2
    # Only a run folder is replaced (prepare_output refuses any other).
    if (output / RUN_MARKER).exists() and _inside(Path(scenario.source), output):
        print(f'marco_polo: error: --scenario {scenario.source} lies inside --output {output}, '
              'which this run replaces: copy it out or choose another --output',
              file=sys.stderr)
        return 2
    try:
        prepare_output(output)
    except FileExistsError as exc:
        print(f'marco_polo: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:
        print(f'marco_polo: error: --output {output}: cannot make the run folder: '
              f'{_os_reason(exc)}', file=sys.stderr)
        return 2
    if args.in_process:
        from mp_bringup.report_ahead import ReportAhead
        from mp_bringup.runner import run_in_process, stage_configs
        print(f'marco_polo: {scenario.name}: in-process runner -> {output}')
        with ReportAhead() as reporter:  # imports the plotting alongside the run
            try:
                with _in_process_steps(args.time_limit, scenario.duration,
                                       sys.stderr.isatty()) as on_step:
                    run_data = run_in_process(scenario, stage_configs(params), on_step=on_step)
                try:
                    report = reporter.write(scenario, run_data, output, args.animation)
                except OSError as exc:  # a full disk, the folder removed under the run
                    print(f'marco_polo: error: the report cannot be written to {output}: '
                          f'{_os_reason(exc)}', file=sys.stderr)
                    print('marco_polo: run failed (exit 1)')
                    return 1
            except KeyboardInterrupt:
                print('marco_polo: interrupted (exit 130)')
                return 130
            except _TimeLimitError as exc:
                print(f'marco_polo: the run took longer than {args.time_limit:g} s, stopped '
                      f'at {exc.t:g} s simulated')
                print('marco_polo: run failed (exit 1)')
                return 1
        print(report.text)
        print('marco_polo: run completed (exit 0)')
        return 0
    print(f'marco_polo: {scenario.name}: {", ".join(s.name for s in specs)} -> {output}{part}')
    recording = any(s.name == 'recorder' for s in specs)
    from mp_bringup.report_ahead import ReportAhead
    # Forked before the nodes start (no thread of ours yet): it imports the plotting and
    # the bag reader while they run, then writes the report from the bag.
    with ReportAhead(bag=True) if recording else contextlib.nullcontext() as reporter:
        status = run(specs, output, time_limit=args.time_limit, end=scenario.duration,
                     respawn=respawn, respawn_delay=args.respawn_delay,
                     respawn_limit=args.respawn_limit)
        if status in (0, DEGRADED) and recording:
            try:
                report = reporter.write(scenario, bag, output, args.animation)
            except KeyboardInterrupt:  # the worker is killed as the block ends
                print('marco_polo: interrupted (exit 130)')
                return 130
            except OSError as exc:  # the run itself went as its status says
                print(f'marco_polo: error: the report cannot be written to {output}: '
                      f'{_os_reason(exc)}', file=sys.stderr)
                status = status if status == DEGRADED else 1
            else:
                print(report.text)
    outcome = {0: 'run completed', DEGRADED: 'run degraded',
               130: 'run interrupted'}.get(status, 'run failed')
    print(f'marco_polo: {outcome} (exit {status})')
    return status


if __name__ == '__main__':
    sys.exit(main())
