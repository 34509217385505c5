"""Plumbing every Marco Polo node shares: parameter ranges and the ``main`` loop.

``run`` is the thin ``main`` of ros2/examples once: init, spin an explicit executor,
Ctrl-C and external shutdown end it quietly, a user mistake (a bad scenario, an existing
bag) is one line on stderr and exit code 2, and the node is destroyed and the context
shut down whatever happened.
"""

import signal
import sys
import threading
import time
from typing import Callable, Optional, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from mp_msgs_py.scenario import ScenarioError

N = TypeVar('N', bound=Node)

class ConfigurationError(ValueError):
    """A node was started with parameters or remappings that cannot work (says which)."""


USER_ERRORS = (ScenarioError, ConfigurationError, FileExistsError)
"""Errors that come from the user's input: reported in one line, exit code 2."""


def float_range(lo: float, hi: float) -> list[FloatingPointRange]:
    """Return a ParameterDescriptor's floating point range [lo, hi]."""
    return [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]


def int_range(lo: int, hi: int) -> list[IntegerRange]:
    """Return a ParameterDescriptor's integer range [lo, hi]."""
    return [IntegerRange(from_value=lo, to_value=hi, step=1)]


def run(make: Callable[[], N], name: str, args: Optional[list[str]] = None,
        done: Optional[Callable[[N], bool]] = None,
        on_exit: Optional[Callable[[N], None]] = None,
        drain: Optional[Callable[[N], int]] = None) -> int:
    """Create a node with ``make`` and spin it until shutdown, or until ``done(node)``.

    With ``drain`` (a count of the messages the node has handled), SIGINT and SIGTERM do not
    shut the context down at once: the node goes on taking what has already arrived until
    the count stops growing for ``DRAIN_QUIET`` wall seconds (at most ``DRAIN_LIMIT``), so
    that a recorder stopped right after the last publisher loses nothing.
    """
    stop = threading.Event()
    if drain is not None:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
    else:
        rclpy.init(args=args)
    node = None
    try:
        node = make()
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        if done is None and drain is None:
            executor.spin()
        else:
            while rclpy.ok() and not stop.is_set() and not (done is not None and done(node)):
                executor.spin_once(timeout_sec=0.1)
        if drain is not None and stop.is_set():
            _drain(executor, lambda: drain(node))
    except USER_ERRORS as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


DRAIN_QUIET = 0.5
"""Wall seconds without a new message that end a drain."""
DRAIN_LIMIT = 15.0
"""Wall seconds a drain may take at most."""


def _drain(executor: SingleThreadedExecutor, count: Callable[[], int]) -> None:
    end = time.monotonic() + DRAIN_LIMIT
    last, quiet_since = count(), time.monotonic()
    while time.monotonic() < end and time.monotonic() - quiet_since < DRAIN_QUIET:
        executor.spin_once(timeout_sec=0.05)
        if count() != last:
            last, quiet_since = count(), time.monotonic()
