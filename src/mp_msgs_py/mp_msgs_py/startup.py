"""The start-up handshake: each node of a lockstep run says whom its endpoints have matched.

A step's messages are volatile: a writer that has not matched a reader yet when the sim
publishes step 0 loses them for that reader, and the chain stalls on them until a lockstep
timeout. What a node sees of the others (the graph) comes from discovery, before the
endpoints match, and only a writer knows which readers it has matched. So every lockstep
stage, the recorder, the sim itself and a launcher's watch of a sim on another host publish,
latched on :data:`names.STARTUP_MATCHES`, their endpoints on the run's topics (and
``/clock``) with the peers each has matched: DDS's matched counts
(``Publisher.get_subscription_count``, ``Subscription.get_publisher_count``), not the
graph's. The sim starts once every node with an endpoint on those topics has reported, the
reports hold the endpoints its graph has, and, over the reports and its own endpoints,
every writer has matched exactly the readers of its topic and every reader the writers
(:func:`unmatched`). A node that does not report (a relay, a tool listening in) leaves the
start to the sim's older rule, the graph unchanged for a while: named once the sim's graph
has it, and a match with it, before that, shows as one match too many.
"""

from collections import Counter, defaultdict
from typing import Mapping, Optional

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from mp_msgs_py import names, qos

WRITER = 'writer'
READER = 'reader'
REPORT_PERIOD = 0.05
"""Wall seconds between a reporter's looks at its endpoints (it publishes on a change)."""

Endpoints = dict[tuple[str, str], tuple[int, ...]]
"""(kind, fully qualified topic) -> the matched count of each such endpoint of one node."""


def node_name(namespace: str, name: str) -> str:
    """Return the fully qualified name of node ``name`` in ``namespace`` (as a report has it)."""
    return f'{namespace.rstrip("/")}/{name}'


def run_topic(topic: str, run_namespace: str) -> bool:
    """Return whether ``topic`` (fully qualified) is one of the run's: its own or ``/clock``.

    ``run_namespace`` as :func:`names.run_namespace` gives it (``/``, ``/run_1/``).
    """
    return topic == names.CLOCK or (topic.startswith(run_namespace) and qos.run_profile(
        topic[len(run_namespace):]) is not None)


def endpoints(node: Node) -> Endpoints:
    """Return ``node``'s endpoints on its run's topics, with what each has matched now."""
    run = names.run_namespace(node.get_namespace())
    found: dict[tuple[str, str], list[int]] = defaultdict(list)
    for kind, items, matched in ((WRITER, node.publishers, 'get_subscription_count'),
                                 (READER, node.subscriptions, 'get_publisher_count')):
        for endpoint in items:
            if run_topic(endpoint.topic_name, run):
                found[kind, endpoint.topic_name].append(getattr(endpoint, matched)())
    return {key: tuple(sorted(counts)) for key, counts in found.items()}


def report_msg(name: str, table: Endpoints) -> DiagnosticStatus:
    """Return the report of node ``name`` (fully qualified) on its endpoints ``table``."""
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=name,
        message=f"{sum(map(len, table.values()))} endpoints on the run's topics",
        values=[KeyValue(key=f'{kind} {topic}', value=' '.join(map(str, counts)))
                for (kind, topic), counts in sorted(table.items())])


def report_from_msg(msg: DiagnosticStatus,
                    run_namespace: Optional[str] = None) -> tuple[str, Endpoints]:
    """Return ``(node name, endpoints)`` of a report; ValueError naming what is wrong.

    With ``run_namespace``, every topic must be one of that run's (:func:`run_topic`): a
    report is read from the network, by whatever wrote it.
    """
    if not msg.name.startswith('/'):
        raise ValueError(f'name: {msg.name!r} is not a fully qualified node name')
    table: Endpoints = {}
    for item in msg.values:
        kind, _, topic = item.key.partition(' ')
        if kind not in (WRITER, READER) or not topic.startswith('/'):
            raise ValueError(f'{msg.name}: key {item.key!r} is not "writer <topic>" or '
                             '"reader <topic>"')
        if run_namespace is not None and not run_topic(topic, run_namespace):
            raise ValueError(f'{msg.name}: key {item.key!r}: {topic!r} is no topic of the run '
                             f'in {run_namespace}')
        try:
            counts = tuple(int(c) for c in item.value.split())
        except ValueError:
            counts = ()
        if not counts or min(counts) < 0:
            raise ValueError(f'{msg.name}: {item.key}: value {item.value!r} is not the '
                             'matched counts (integers >= 0, space-separated)')
        table[kind, topic] = counts
    return msg.name, table


def endpoint_counts(reports: Mapping[str, Endpoints]) -> Counter:
    """Return how many endpoints ``reports`` hold, by (kind, topic)."""
    total: Counter = Counter()
    for table in reports.values():
        for key, counts in table.items():
            total[key] += len(counts)
    return total


def unmatched(reports: Mapping[str, Endpoints]) -> list[str]:
    """Return what has not matched yet over ``reports`` (node -> endpoints); empty: all has.

    On each topic every writer must have matched exactly the readers the reports hold, and
    every reader the writers: one matched more has a peer that does not report (a tool
    listening in, a relay), maybe not even on the caller's graph yet.
    """
    total = endpoint_counts(reports)
    out = []
    for node, table in sorted(reports.items()):
        for (kind, topic), counts in sorted(table.items()):
            peers = total[READER if kind == WRITER else WRITER, topic]
            if counts[0] < peers:
                out.append(f'a {kind} of {node} on {topic} matched {counts[0]} of {peers}')
            elif counts[-1] > peers:
                out.append(f'a {kind} of {node} on {topic} matched {counts[-1]}, more than '
                           f'the {peers} reported')
    return out


class MatchReporter:
    """Publishes its node's :func:`endpoints` on :data:`names.STARTUP_MATCHES` as they change.

    Until :meth:`stop` (a stage's first step, the sim's start: the start is over); the last
    report stays latched, for a late echo or recorder.
    """

    def __init__(self, node: Node, period: float = REPORT_PERIOD):
        self._node = node
        # The run's topic also from a pursuer's namespace.
        topic = names.run_namespace(node.get_namespace()) + names.STARTUP_MATCHES
        self._publisher = node.create_publisher(DiagnosticStatus, topic, qos.LATCHED_STATE)
        self._last: Optional[Endpoints] = None
        self._timer = node.create_timer(period, self.report,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def reporting(self) -> bool:
        """Whether it still looks at the endpoints (not stopped)."""
        return self._timer is not None

    def report(self) -> None:
        """Publish the endpoints if they changed since the last report."""
        table = endpoints(self._node)
        if table != self._last:
            self._last = table
            self._publisher.publish(report_msg(self._node.get_fully_qualified_name(), table))

    def stop(self) -> None:
        """Stop looking (the last report stays latched)."""
        if self._timer is not None:
            self._node.destroy_timer(self._timer)
            self._timer = None
