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

That holds for messages already in this process's queues. Between hosts, a lost packet is
resent by DDS per writer, each on its own heartbeat, so after a cut link a step's notice
can overtake the data it follows (a pursuer's odometry coming after the planner's notice).
So each notice also says what the chain published in the step: its ``frame_id`` is a
*manifest*, ``topic=count`` pairs (run-relative topics, counts > 0, space-separated) of
the messages every stage up to the notice's publisher put out in that step; each stage adds
its own to what it got. A gate runs step ``t`` only once it has taken, on every topic it
reads, as many messages as the manifest says (and, as before, none is still queued). A
step whose messages never come (sent before this node was matched, or dropped) runs once a
later step's notice or stamped data is there, that is once the sim gave up waiting (a
lockstep timeout: the run is degraded anyway), with a warning; a node's first step is
never held (a restarted node missed what was sent before it was matched).
"""

from collections import Counter, deque
import time
from typing import Any, Callable, Mapping, Optional

from rclpy.executors import Executor
from rclpy.node import Node
from std_msgs.msg import Header

from mp_msgs_py import conversions as cv, qos
from mp_msgs_py.startup import MatchReporter


class StepGate:
    """Calls ``on_step(t)`` for each step ``t`` its upstream finished, in order."""

    def __init__(self, node: Node, upstream: str, done: Optional[str],
                 on_step: Callable[[float], None],
                 after: Optional[Callable[[float], None]] = None):
        """``after(t)`` runs once step ``t``'s notice is out: work no later stage waits for."""
        self._node = node
        self._on_step = on_step
        self._after = after
        self._steps: deque[tuple[float, dict[str, int]]] = deque()
        self._taken = 0
        self._mark = 0
        self._since: Counter = Counter()
        """Messages taken by topic since the last step ran (only topics ``counted`` names)."""
        self._reads: set[str] = set()
        self._outputs: Optional[Mapping[str, int]] = None
        self._last_done = Header()
        self._waiting = False
        self.steps_run = 0
        self.incomplete = 0
        """Steps run without every message their manifest listed (a newer notice came)."""
        self.waited = 0
        """Steps whose data came after their notice (resent between hosts) and waited for it."""
        self._held: Optional[tuple[float, dict[str, int]]] = None
        self._last: Optional[float] = None
        self._done_pub = node.create_publisher(Header, done, qos.LOCKSTEP) if done else None
        notice_subscription(node, upstream, self._on_upstream)
        # Whom this node's endpoints have matched, for the sim's start (until the first step).
        self.reporter = MatchReporter(node)
        # Made at the first look, once the executor is known (an EventsExecutor refuses one).
        self._guard = None

    def counted(self, callback: Callable[[Any], None],
                topic: Optional[str] = None) -> Callable[[Any], None]:
        """Wrap a subscription callback whose messages a step must have taken before it runs.

        With ``topic`` (run-relative, as in the manifests), a step also waits for as many
        messages of it as its notice's manifest lists.
        """
        if topic is None:
            def take(msg: Any) -> None:
                self._taken += 1
                callback(msg)
            return take
        self._reads.add(topic)

        def take_counted(msg: Any) -> None:
            self._taken += 1
            stamp = cv.header_stamp(msg) if self._steps else None
            if stamp is not None:
                self._overtaken(stamp)
                if self._steps:
                    self._arm()
            self._since[topic] += 1
            callback(msg)
            if self._waiting:
                self._waiting = False
                self._arm()  # the step waits for its manifest: this may be what it lacked
        return take_counted

    def count_outputs(self, published: Mapping[str, int]) -> None:
        """Add to this stage's notices what it published: ``published`` counts by topic."""
        self._outputs = published

    def _on_upstream(self, msg: Header) -> None:
        self._taken += 1
        t = cv.time_from_msg(msg.stamp)
        if t == self._last:
            # A repeated notice (the sim repeats one nobody answered: a stage further down
            # may have missed ours while still discovering us). Pass it on; never rerun.
            if self._done_pub is not None:
                self._done_pub.publish(self._last_done)
            return
        if any(t == s for s, _ in self._steps):
            return
        if self._last is not None and t < self._last:
            self._last = None  # time went back: a new run (the sim restarted)
            self._steps.clear()
            self._since.clear()
        self._steps.append((t, parse_manifest(msg.frame_id)))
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

    def _overtaken(self, stamp: float) -> None:
        """Run, as they are, the waiting steps before ``stamp``: a later step's data is here.

        Only after the sim stepped on without every answer (the run is degraded): what the
        waiting step lacks is lost (sent before this node was matched, or dropped), and this
        message and the ones after it belong to later steps.
        """
        while self._steps and self._steps[0][0] < stamp - 1e-9:
            self._run_head(self.missing(self._steps[0][1]), "a later step's data came")

    def missing(self, manifest: Mapping[str, int]) -> dict[str, int]:
        """Return how many messages of each topic it reads ``manifest`` lists and it lacks."""
        return {topic: n - self._since[topic] for topic, n in manifest.items()
                if topic in self._reads and self._since[topic] < n}

    def _on_guard(self) -> None:
        if not self._steps:
            return
        if self._taken != self._mark:
            self._arm()  # messages were still coming in: look again after one more wait
            return
        # The first step after a start may lack what was sent before this node was matched
        # (a restarted node): never waited for.
        lacking = self.missing(self._steps[0][1]) if self.steps_run else {}
        if lacking and len(self._steps) == 1:
            if self._held is None:
                self._held = (time.monotonic(), lacking)
            self._waiting = True  # the next message taken on a counted topic looks again
            return
        if self._held is not None and not lacking:
            since, what = self._held
            self.waited += 1
            self._node.get_logger().info(
                f'step t={self._steps[0][0]:.2f} s waited {time.monotonic() - since:.2f} s '
                'after its notice for ' + ', '.join(f'{topic} {n}' for topic, n in
                                                   sorted(what.items()))
                + f' ({self.waited} such steps so far)', throttle_duration_sec=1.0)
        self._run_head(lacking, 'a newer notice came')
        if self._steps:
            self._arm()

    def _run_head(self, lacking: Mapping[str, int], why: str) -> None:
        t, manifest = self._steps.popleft()
        self._waiting = False
        self._held = None
        if lacking:
            self.incomplete += 1
            self._node.get_logger().warn(
                f'step t={t:.2f} s run without {sum(lacking.values())} of its messages ('
                + ', '.join(f'{topic} {n}' for topic, n in sorted(lacking.items()))
                + f'): {why} ({self.incomplete} such steps so far)',
                throttle_duration_sec=5.0)
        self._last = t
        start = dict(self._outputs) if self._outputs is not None else {}
        self._on_step(t)
        self._since.clear()
        self.steps_run += 1
        self.reporter.stop()
        if self._done_pub is not None:
            counts = Counter(manifest)
            if self._outputs is not None:
                counts.update({topic: n - start.get(topic, 0)
                               for topic, n in self._outputs.items()})
            self._last_done = step_done(t, counts)
            self._done_pub.publish(self._last_done)
        if self._after is not None:
            self._after(t)


def notice_subscription(node: Node, topic: str, callback: Callable[[Any], None]) -> Any:
    """Subscribe ``callback`` to the ``std_msgs/Header`` notices on ``topic`` (lockstep QoS).

    Taken serialized: ``callback`` gets the notice's fields (``stamp``, ``frame_id``) read off
    its bytes (:func:`mp_msgs_py.conversions.message_fields`), not an rclpy message.
    """
    return node.create_subscription(
        Header, topic, lambda data: callback(cv.message_fields(data, Header)), qos.LOCKSTEP,
        raw=True)


def counted_by(gate: Optional[StepGate]) -> Callable[..., Callable]:
    """Return ``gate.counted``, or no wrapping at all when the node runs free (no gate)."""
    return gate.counted if gate is not None else (lambda callback, topic=None: callback)


def step_done(t: float, published: Optional[Mapping[str, int]] = None) -> Header:
    """Return the notice that step ``t`` is finished, with the manifest of ``published``."""
    return Header(stamp=cv.time_to_msg(t), frame_id=manifest_text(published or {}))


def manifest_text(published: Mapping[str, int]) -> str:
    """Return the manifest of ``published`` (counts by topic): ``topic=count`` pairs."""
    return ' '.join(f'{topic}={n}' for topic, n in sorted(published.items()) if n > 0)


def parse_manifest(text: str) -> dict[str, int]:
    """Return the counts by topic of a manifest; a word that is not ``topic=count`` is none.

    A notice from elsewhere (``ros2 topic pub``, an older node) carries no manifest or an
    unreadable one: the gate then waits for nothing more than the queued messages.
    """
    counts: dict[str, int] = {}
    for word in text.split():
        topic, sep, n = word.rpartition('=')
        if sep and topic and n.isdigit() and len(n) <= 6:
            counts[topic] = counts.get(topic, 0) + int(n)
    return counts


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
    The run's first step (:meth:`begin` with ``warm_up``) waits ``first_timeout`` if that is
    longer: each stage's first step is its warm-up (the planner's first replan from scratch,
    with empty caches), which on a loaded machine can take longer than a timeout meant for
    the steps of a running chain.
    """

    def __init__(self, node: Node, notice: str, timeout: float, renotice: float = 1.0,
                 first_timeout: float = 0.0):
        self.publisher = node.create_publisher(Header, notice, qos.LOCKSTEP)
        self.timeout = timeout
        self.first_timeout = first_timeout
        self.renotice = renotice
        self._warm_up = False
        self.awaiting: set[int] = set()
        self.timeouts = 0
        self.late: list[int] = []
        """Who had not answered when the last timeout passed."""
        self.timed_out: list[tuple[float, list[int]]] = []
        """Every timeout: the step whose answers were missing and who had not answered."""
        self._since = 0.0
        self._noticed = 0.0
        self._t = 0.0
        self._notice = Header()
        self.discovered = False
        """Whether some step was answered by every answerer (renotices stop then)."""

    def notify(self, t: float, now: float,
               published: Optional[Mapping[str, int]] = None) -> None:
        """Publish that step ``t`` is finished (the chain starts from it).

        ``published``: what the sim published in the step, counts by topic (the manifest).
        """
        self._t, self._noticed = t, now
        self._notice = step_done(t, published)
        self.publisher.publish(self._notice)

    def _renotify(self, now: float) -> None:
        self._noticed = now
        self.publisher.publish(self._notice)

    def begin(self, answerers: set[int], now: float, warm_up: bool = False) -> None:
        """Wait for an answer from each of ``answerers`` to the step just notified.

        ``warm_up``: it is the run's first step (the state at t = 0), not merely the first
        one waited for (lockstep switched on mid-run waits ``timeout`` as every step does).
        """
        self.awaiting, self._since, self._warm_up = set(answerers), now, warm_up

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
        limit = max(self.timeout, self.first_timeout) if self._warm_up else self.timeout
        if now - self._since < limit:
            if not self.discovered and now - self._noticed > self.renotice:
                self._renotify(now)
            return False
        self.timeouts += 1
        self.late = sorted(self.awaiting)
        self.timed_out.append((self._t, self.late))
        self.awaiting.clear()
        return True
