"""Lockstep stages: a node runs its part of a step once the stage before it has finished it.

The sim publishes a step's state and then :data:`names.SIM_STEP_DONE`; the tracker, the
planner and the pursuits each wait for the notice of the stage before them, then for every
message published before that notice to be taken, run their step and say so. rclpy's
wait-set executors take one message per subscription per wait and handle guard conditions
after subscriptions, so a wait in which the gate's guard fires and no counted message was
taken means that the queues are empty: only then does the step run. rclpy's
``EventsExecutor`` (what the nodes spin, :func:`mp_msgs_py.nodes.run`: it supports no
guard condition) runs its events in the order they arrived, so there the look again is a
task queued behind every message that arrived before the notice (and before the look).
The outcome is then the same whatever the processes' timing, which is what makes runs
reproducible.
"""

from collections import deque
from typing import Any, Callable, Optional

from rclpy.executors import Executor
from rclpy.node import Node
from std_msgs.msg import Header

from mp_msgs_py import conversions as cv, qos


class StepGate:
    """Calls ``on_step(t)`` for each step ``t`` its upstream finished, in order."""

    def __init__(self, node: Node, upstream: str, done: Optional[str],
                 on_step: Callable[[float], None],
                 after: Optional[Callable[[float], None]] = None):
        """``after(t)`` runs once step ``t``'s notice is out: work no later stage waits for."""
        self._node = node
        self._on_step = on_step
        self._after = after
        self._steps: deque[float] = deque()
        self._taken = 0
        self._mark = 0
        self.steps_run = 0
        self._last: Optional[float] = None
        self._done_pub = node.create_publisher(Header, done, qos.LOCKSTEP) if done else None
        node.create_subscription(Header, upstream, self._on_upstream, qos.LOCKSTEP)
        # Made at the first look, once the executor is known (an EventsExecutor refuses one).
        self._guard = None

    def counted(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        """Wrap a subscription callback whose messages a step must have taken before it runs."""
        def take(msg: Any) -> None:
            self._taken += 1
            callback(msg)
        return take

    def _on_upstream(self, msg: Header) -> None:
        self._taken += 1
        t = cv.time_from_msg(msg.stamp)
        if t == self._last:
            # A repeated notice (the sim repeats one nobody answered: a stage further down
            # may have missed ours while still discovering us). Pass it on; never rerun.
            if self._done_pub is not None:
                self._done_pub.publish(step_done(t))
            return
        if t in self._steps:
            return
        if self._last is not None and t < self._last:
            self._last = None  # time went back: a new run (the sim restarted)
            self._steps.clear()
        self._steps.append(t)
        self._arm()

    def _arm(self) -> None:
        self._mark = self._taken
        executor = self._node.executor
        if executor is not None and not isinstance(executor, Executor):
            executor.create_task(self._on_guard)  # an EventsExecutor: behind what came in
            return
        if self._guard is None:
            self._guard = self._node.create_guard_condition(self._on_guard)
        self._guard.trigger()

    def _on_guard(self) -> None:
        if not self._steps:
            return
        if self._taken != self._mark:
            self._arm()  # messages were still coming in: look again after one more wait
            return
        t = self._steps.popleft()
        self._last = t
        self._on_step(t)
        self.steps_run += 1
        if self._done_pub is not None:
            self._done_pub.publish(step_done(t))
        if self._after is not None:
            self._after(t)
        if self._steps:
            self._arm()


def counted_by(gate: Optional[StepGate]) -> Callable[[Callable], Callable]:
    """Return ``gate.counted``, or no wrapping at all when the node runs free (no gate)."""
    return gate.counted if gate is not None else (lambda callback: callback)


def step_done(t: float) -> Header:
    """Return the notice that step ``t`` is finished."""
    return Header(stamp=cv.time_to_msg(t))


class StepMaster:
    """The sim's side of lockstep: the next step waits for every answer to the last one.

    After publishing a step the sim calls :meth:`begin` with the answerers it expects (the
    pursuits that publish ``cmd_vel``); :meth:`answered` marks one; :meth:`ready` says
    whether the sim may step. Until a step has been answered by all, a notice nobody
    answered within ``renotice`` wall seconds is published again (a stage may have missed it
    while still discovering its neighbours; stages that already ran the step pass it on,
    never rerun it); once the whole chain has answered, its topics are matched and reliable,
    so a slow step is waited for, not renoticed (a repeat would only add notices to the
    bag). After ``timeout`` wall
    seconds the sim steps anyway: counted in ``timeouts`` (and the run is then degraded).
    """

    def __init__(self, node: Node, notice: str, timeout: float, renotice: float = 1.0):
        self.publisher = node.create_publisher(Header, notice, qos.LOCKSTEP)
        self.timeout = timeout
        self.renotice = renotice
        self.awaiting: set[int] = set()
        self.timeouts = 0
        self.late: list[int] = []
        """Who had not answered when the last timeout passed."""
        self.timed_out: list[tuple[float, list[int]]] = []
        """Every timeout: the step whose answers were missing and who had not answered."""
        self._since = 0.0
        self._noticed = 0.0
        self._t = 0.0
        self.discovered = False
        """Whether some step was answered by every answerer (renotices stop then)."""

    def notify(self, t: float, now: float) -> None:
        """Publish that step ``t`` is finished (the chain starts from it)."""
        self._t, self._noticed = t, now
        self.publisher.publish(step_done(t))

    def begin(self, answerers: set[int], now: float) -> None:
        """Wait for an answer from each of ``answerers`` to the step just notified."""
        self.awaiting, self._since = set(answerers), now

    def answered(self, index: int) -> bool:
        """Mark ``index``'s answer; return whether that was the last one awaited."""
        if index not in self.awaiting:
            return False
        self.awaiting.discard(index)
        if not self.awaiting:
            self.discovered = True
        return not self.awaiting

    def ready(self, now: float) -> bool:
        """Return whether the next step may be taken at wall time ``now``."""
        if not self.awaiting:
            return True
        if now - self._since < self.timeout:
            if not self.discovered and now - self._noticed > self.renotice:
                self.notify(self._t, now)
            return False
        self.timeouts += 1
        self.late = sorted(self.awaiting)
        self.timed_out.append((self._t, self.late))
        self.awaiting.clear()
        return True
