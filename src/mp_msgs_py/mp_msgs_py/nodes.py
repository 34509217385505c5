"""Plumbing every Marco Polo node shares: parameter ranges and the ``main`` loop.

``run`` is the thin ``main`` of ros2/examples once: init, spin an explicit executor (rclpy's
``EventsExecutor``: a callback costs a fraction of a wait-set executor's round),
Ctrl-C and external shutdown end it quietly, a user mistake (a bad scenario, an existing
bag) is one line on stderr and exit code 2, and the node is destroyed and the context
shut down whatever happened. A node started by the launcher dies with it, however the
launcher ends (:func:`die_with_launcher`).
"""

import ast
import ctypes
import faulthandler
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time
from typing import Callable, Optional, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, SetParametersResult
import rclpy
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterUninitializedException,
)
from rclpy.executors import Executor, ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from mp_msgs_py.config import ConfigError, unknown
from mp_msgs_py.scenario import ScenarioError

N = TypeVar('N', bound=Node)

class ConfigurationError(ValueError):
    """A node was started with parameters or remappings that cannot work (says which)."""


PARAMETER_ERRORS = (InvalidParameterValueException, InvalidParameterTypeException,
                    ParameterUninitializedException)
"""What rclpy raises for a parameter given a value out of its range, of the wrong type, or
none at all (``--ros-args -p name:=value`` and parameter files)."""

USER_ERRORS = (ScenarioError, ConfigurationError, ConfigError, FileExistsError) + PARAMETER_ERRORS
"""Errors that come from the user's input: reported in one line, exit code 2."""


CLOCK_FIXED = ('use_sim_time is fixed while the node runs: the times it stamps and keeps come '
               'from one clock (set it at start)')
"""Why :func:`keep_clock` refuses a change."""


def keep_clock(node: Node) -> None:
    """Refuse any change of ``node``'s ``use_sim_time`` once it runs.

    rclpy switches a running node's clock at once: what it stamps, and the ages and periods
    it keeps, would jump between sim seconds and the epoch's (a bag's receive times, a
    track's age, a watchdog's timeout).
    """
    def check(params: list) -> SetParametersResult:
        for p in params:
            if p.name == 'use_sim_time' and p.value != node.get_parameter('use_sim_time').value:
                return SetParametersResult(successful=False, reason=CLOCK_FIXED)
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(check)


def float_range(lo: float, hi: float) -> list[FloatingPointRange]:
    """Return a ParameterDescriptor's floating point range [lo, hi]."""
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def int_range(lo: int, hi: int) -> list[IntegerRange]:
    """Return a ParameterDescriptor's integer range [lo, hi]."""
    return [IntegerRange(from_value=lo, to_value=hi, step=1)]


def run(make: Callable[[], N], name: str, args: Optional[list[str]] = None,
        done: Optional[Callable[[N], bool]] = None,
        on_exit: Optional[Callable[[N], None]] = None,
        drain: Optional[Callable[[N], int]] = None,
        settled: Optional[Callable[[N], bool]] = None,
        discard: Optional[Callable[[N], None]] = None) -> int:
    """Create a node with ``make`` and spin it until SIGINT or SIGTERM, or ``done(node)``.

    A signal ends the spin between two callbacks (none is cut short), a second one at once
    (:func:`_on_stop_signal`); then ``on_exit(node)`` runs, the node is destroyed and the
    context shut down. With ``drain`` (a count of the messages the node has handled), the
    node first goes on taking what has already arrived until
    the count stops growing for ``DRAIN_QUIET`` wall seconds (at most ``DRAIN_LIMIT``), so
    that a recorder stopped right after the last publisher loses nothing. ``settled(node)``
    True (no publisher left to send more: a run's other nodes all stopped) ends it after
    ``DRAIN_SETTLED`` seconds without a new message instead. ``discard(node)`` undoes what
    making the node left behind (a recorder's new bag) when it is refused before it runs: a
    ``-p`` name it does not have.
    """
    # A flag, not a threading.Event: a second SIGTERM (the kernel's, then the watcher's)
    # may run the handler inside the first one, and Event.set takes a lock it would hold.
    stop = [False]
    die_with_launcher()
    # rcl logs its own line about arguments it cannot parse; the one line below says it.
    rcl_level = rclpy.logging.get_logger_level('rcl')
    rclpy.logging.set_logger_level('rcl', rclpy.logging.LoggingSeverity.FATAL)
    try:
        # SIGINT and SIGTERM set a flag the loop below reads between callbacks (rclpy's own
        # handlers shut the context down at once, and Python's raises KeyboardInterrupt in
        # whichever callback runs: the executor logged it as a FATAL exception, with its
        # traceback, and a callback still running found its context gone).
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except (_rclpy.UnknownROSArgsError, _rclpy.RCLError) as exc:
        message = ros_args_error(exc)
        if message is None:
            raise
        print(f'{name}: error: {message}', file=sys.stderr)
        return 2
    finally:
        if not any(str(a).startswith('--log-level') for a in (sys.argv if args is None
                                                               else args)):
            rclpy.logging.set_logger_level('rcl', rcl_level)
    argv = sys.argv[1:] if args is None else list(args)
    stray = stray_arguments(argv)
    if stray:
        print(f'{name}: error: unexpected argument{"s" if len(stray) > 1 else ""} '
              f'{" ".join(stray)}: the node takes ROS arguments only, after --ros-args '
              f'({name} --ros-args -p NAME:=VALUE -r FROM:=TO ...)', file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    # Before the handlers below: the executor installs its own (a shutdown on SIGINT/SIGTERM).
    executor = EventsExecutor()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _: _on_stop_signal(stop, signum))
    node = None
    try:
        node = make()
        for given in command_line_parameters(argv, node.get_name()):
            if not node.has_parameter(given):
                if discard is not None:
                    discard(node)
                raise ConfigError(given, unknown(given, sorted(node.get_parameters_by_prefix(''))))
        executor.add_node(node)
        # Never EventsExecutor.spin(): in rclpy 7.1.5 it stops taking messages.
        while rclpy.ok() and not stop[0] and not (done is not None and done(node)):
            executor.spin_once(timeout_sec=0.1)
        if drain is not None and stop[0]:
            how = _drain(executor, lambda: drain(node),
                         None if settled is None else lambda: settled(node))
            node.get_logger().debug(f'drained ({how}): {drain(node)} messages')
    except USER_ERRORS as exc:
        print(f'{name}: error: {user_error(exc)}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            _log_refused(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _on_stop_signal(stop: list, signum: int) -> None:
    """Stop at the next callback's end; a second SIGINT, or SIGTERM after one, stops now.

    That raises KeyboardInterrupt wherever the node is (a callback stuck), as Python's own
    handler does at once: Ctrl-C twice, or the launcher's SIGTERM after its SIGINT went
    unanswered. A second SIGTERM after a SIGTERM does not: a node whose launcher died gets
    one from the kernel and one from its watcher (:func:`die_with_launcher`), and a recorder
    is then draining.
    """
    if stop[0] and (signum == signal.SIGINT or stop[0] == signal.SIGINT):
        raise KeyboardInterrupt
    stop[0] = stop[0] or signum


def stray_arguments(argv: list[str]) -> list[str]:
    """Return the arguments of ``argv`` (no program name) that are not ROS arguments.

    A node takes none: ``sim -p scenario:=x`` (no ``--ros-args``) would run the default
    scenario, the ``-p`` ignored, and rcl reads ``scenario:=x`` before ``--ros-args`` as a
    remapping (deprecated, with a warning): every argument before ``--ros-args`` is stray.
    """
    first = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    return argv[:first] + remove_ros_args(['node', *argv[first:]])[1:]


def command_line_parameters(argv: list[str], node_name: str) -> list[str]:
    """Return the names ``-p``/``--param`` give in the ROS arguments of ``argv`` for the node.

    Those given for all nodes (``-p name:=value``) or for this one (``-p node:name:=value``),
    not a parameters file's, which may hold other nodes' parameters too.
    """
    names, ros, i = [], False, 0
    while i < len(argv):
        a = argv[i]
        if a == '--ros-args':
            ros = True
        elif a == '--':
            ros = False
        elif ros and a in ('-p', '--param') and i + 1 < len(argv):
            i += 1
            target, _, name = argv[i].partition(':=')[0].rpartition(':')
            if not target or target == node_name:
                names.append(name)
        i += 1
    return names


def _log_refused(node: Node) -> None:
    """Log how many messages the node's ports refused, by topic (nothing if none)."""
    refused = getattr(getattr(node, 'ports', None), 'refused', None)
    if refused is not None and refused.count:
        # The context may be shut down already (a signal): log without /rosout.
        rclpy.logging.get_logger(node.get_name()).warn(
            f'{refused.count} messages refused in all: ' + ', '.join(
                f'{topic} {n}' for topic, n in refused.by_topic.most_common(5)))


_TYPE_NAMES = {
    'BOOL': 'a bool', 'INTEGER': 'an integer', 'DOUBLE': 'a double', 'STRING': 'a string',
    'BYTE_ARRAY': 'a byte array', 'BOOL_ARRAY': 'a bool array',
    'INTEGER_ARRAY': 'an integer array', 'DOUBLE_ARRAY': 'a double array',
    'STRING_ARRAY': 'a string array', 'NOT_SET': 'no value'}
# The texts of rclpy 7 (Jazzy): rclpy.exceptions and Node._apply_*_range.
_WRONG_TYPE = re.compile(r"Trying to set parameter '(?P<name>[^']*)' to '(?P<value>.*)' of "
                         r"type '(?P<got>\w+)', expecting type '(?P<want>\w+)'")
_BAD_VALUE = re.compile(r'Invalid parameter value \((?P<value>.*)\) for parameter\. '
                        r'Reason: (?P<reason>.*): (?P<name>[^:\s]+)$', re.DOTALL)
_OUT_OF_RANGE = re.compile(r'out of range\.? Min: (?P<lo>[^,]+), Max: (?P<hi>[^,]+), value')
_UNINITIALIZED = re.compile(r"The parameter '(?P<name>[^']*)' is not initialized")
_OPEN_END = 1e300
"""A range end at least this large is open (a descriptor cannot say "unbounded")."""


def _number(text: str) -> tuple[float, str]:
    value = float(text)
    return value, (str(int(value)) if value.is_integer() and abs(value) < 1e15 else f'{value:g}')


def user_error(exc: Exception) -> str:
    """Return the one-line message of a user error: for a parameter, which one and why."""
    text = str(exc)
    if isinstance(exc, InvalidParameterTypeException):
        m = _WRONG_TYPE.match(text)
        if m:
            got, want = m['got'], m['want']
            value = repr(m['value']) if got == 'STRING' else m['value']
            hint = f' (write {value}.0)' if (got, want) == ('INTEGER', 'DOUBLE') else ''
            return (f"parameter {m['name']}: {value} is {_TYPE_NAMES.get(got, got)}, expected "
                    f'{_TYPE_NAMES.get(want, want)}{hint}')
    elif isinstance(exc, InvalidParameterValueException):
        m = _BAD_VALUE.match(text)
        if m:
            name, value, reason = m['name'], m['value'], m['reason']
            r = _OUT_OF_RANGE.search(reason)
            if r:
                (lo, lo_text), (hi, hi_text) = _number(r['lo']), _number(r['hi'])
                if hi >= _OPEN_END or hi >= 2**62:
                    return f'parameter {name}: {value} is out of range (must be >= {lo_text})'
                if lo <= -_OPEN_END or lo <= -2**62:
                    return f'parameter {name}: {value} is out of range (must be <= {hi_text})'
                return f'parameter {name}: {value} is out of range [{lo_text}, {hi_text}]'
            return f'parameter {name}: {value} is refused: {reason}'
    elif isinstance(exc, ParameterUninitializedException):
        m = _UNINITIALIZED.match(text)
        if m:
            return f"parameter {m['name']}: required, and no value was given"
    return ' '.join(text.split())


def ros_args_error(exc: Exception) -> Optional[str]:
    """Return the one-line message of unusable ``--ros-args``, or None for another failure."""
    if isinstance(exc, _rclpy.UnknownROSArgsError):
        try:
            unknown = ' '.join(ast.literal_eval(str(exc)))
        except (ValueError, SyntaxError, TypeError):
            unknown = str(exc)
        return f'unknown ROS arguments: {unknown}'
    text = str(exc)
    m = re.search(r"(Couldn't parse .*?)(?:, at /|$)", text, re.DOTALL)
    if m is None:
        return None
    return '--ros-args: ' + ' '.join(m[1].split())


LAUNCHER_PID = 'MARCO_POLO_LAUNCHER_PID'
"""Environment variable by which the launcher gives its children its process id."""
ORPHAN_GRACE = 25.0
"""Wall seconds an orphaned node has to stop on SIGTERM (a recorder drains, closes its
bag) before it exits anyway."""
_PR_SET_PDEATHSIG = 1


def die_with_launcher(poll: float = 0.2) -> bool:
    """Make this process stop when the launcher that started it dies, however it dies.

    Only when started by the launcher (:data:`LAUNCHER_PID` is the parent's pid); a node run
    by hand is left alone. Two mechanisms, either of which suffices: the kernel sends
    SIGTERM when the parent dies (``prctl(PR_SET_PDEATHSIG)``; a parent already gone when
    it is set is seen at once), and a watcher thread that sees the parent change (the
    process reparented) sends SIGTERM itself, then ends the process :data:`ORPHAN_GRACE`
    seconds later if it has not stopped (SIGTERM caught but the node stuck). SIGTERM stops a
    node cleanly, a recorder closing its bag. Returns whether the watch was set up.
    """
    try:
        launcher = int(os.environ.get(LAUNCHER_PID, ''))
    except ValueError:
        return False
    if os.getppid() != launcher:
        if launcher == 0 or not _alive(launcher):
            os.kill(os.getpid(), signal.SIGTERM)  # the launcher died before we got here
        return False  # started by someone else (a node's own child): not ours to watch
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # not Linux: the watcher alone
    if os.getppid() != launcher:  # it died between the two looks
        os.kill(os.getpid(), signal.SIGTERM)

    def watch() -> None:
        while os.getppid() == launcher:
            time.sleep(poll)
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(ORPHAN_GRACE)
        _dump_stuck()
        for hook in _last_words:
            try:
                hook()
            except Exception:  # noqa: BLE001 (exiting anyway; the others still get their turn)
                pass
        os._exit(1)

    threading.Thread(target=watch, name='die_with_launcher', daemon=True).start()
    return True


_last_words: list[Callable[[], None]] = []


def when_stuck(hook: Callable[[], None]) -> None:
    """Have ``hook()`` called before this process ends, stuck after SIGTERM, as an orphan.

    The watcher thread calls it :data:`ORPHAN_GRACE` after the launcher died. The main
    thread is stuck then, so a hook should hand its work to another process (a recorder
    starts the repair of its bag, to run once this process is gone).
    """
    _last_words.append(hook)


def _dump_stuck() -> Optional[Path]:
    """Write where every thread is to ``<ROS log dir>/<program>_<pid>_stuck.txt``.

    An orphan still running after :data:`ORPHAN_GRACE` has no one to tell (its output went
    to the dead launcher): the file says where SIGTERM did not get through.
    """
    try:
        folder = Path(rclpy.logging.get_logging_directory())
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f'{Path(sys.argv[0]).stem}_{os.getpid()}_stuck.txt'
        with open(path, 'w') as f:
            f.write(f'{" ".join(sys.argv)}: still running {ORPHAN_GRACE:g} s after SIGTERM '
                    '(its launcher died); every thread:\n')
            f.flush()
            faulthandler.dump_traceback(f, all_threads=True)
        return path
    except Exception:  # noqa: BLE001 (exiting anyway: nothing else to do with it)
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


DRAIN_QUIET = 0.5
"""Wall seconds without a new message that end a drain."""
DRAIN_SETTLED = 0.1
"""Wall seconds without a new message that end a drain once no publisher is left (what was
sent is then in this process's queues: two of the executor's empty waits tell)."""
DRAIN_LIMIT = 15.0
"""Wall seconds a drain may take at most."""


def _drain(executor: Executor, count: Callable[[], int],
           settled: Optional[Callable[[], bool]] = None) -> str:
    """Spin until ``count()`` stops growing; return how it ended (quiet, settled, limit)."""
    end = time.monotonic() + DRAIN_LIMIT
    last, quiet_since = count(), time.monotonic()
    while time.monotonic() < end:
        quiet = time.monotonic() - quiet_since
        if quiet >= DRAIN_QUIET:
            return 'quiet'
        if settled is not None and quiet >= DRAIN_SETTLED and settled():
            return 'settled'
        executor.spin_once(timeout_sec=0.05)
        if count() != last:
            last, quiet_since = count(), time.monotonic()
    return 'limit'
