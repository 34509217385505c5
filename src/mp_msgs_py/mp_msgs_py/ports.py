"""A stage's topics: what it takes from which topic and what it puts on which.

Every stage package has a ``ports.py`` whose class owns the stage and binds it to the
contract: :meth:`take` decodes a message of one of its ``subscriptions`` (through
:mod:`mp_msgs_py.conversions`, validating it) into the stage's next inputs, and
:meth:`step` runs the stage on them and returns the messages to publish, in order. The node
and the in-process runner both drive a stage only through these, so the two transports
carry the same values by construction. Topic names are relative to the run's namespace
(``pursuer_<i>/odom``, ``tracks/confirmed``); a node in a pursuer's namespace resolves them
with :func:`mp_msgs_py.names.system_topic`.
"""

from collections import Counter
from dataclasses import dataclass, field
from functools import partial
from typing import Any, Callable, Optional, Protocol

from rclpy.qos import QoSProfile

from mp_msgs_py import cdr
from mp_msgs_py.conversions import serialized_message

Outbox = list[tuple[str, Any]]
"""Messages to publish: ``(topic, message)`` in publishing order."""


@dataclass(frozen=True)
class Topic:
    """A topic of the contract as a stage uses it."""

    name: str
    msg_type: type
    qos: QoSProfile


class Ports(Protocol):
    """What the node and the runner know of a stage."""

    subscriptions: list[Topic]
    publications: list[Topic]

    def take(self, topic: str, msg: Any) -> None:
        """Decode ``msg`` of ``topic`` into the stage's next inputs."""

    def step(self, t: float) -> Outbox:
        """Run the stage at ``t`` on the inputs taken so far; return what to publish."""


def connect(node: Any, ports: Ports,
            counted: Callable[..., Callable] = lambda callback, topic=None: callback,
            resolve: Callable[[str], str] = lambda topic: topic,
            on_taken: Optional[Callable[[str], None]] = None) -> 'Connection':
    """Create ``node``'s subscriptions and publishers for ``ports``.

    Every subscription hands its messages to ``ports.take`` (wrapped by ``counted(callback,
    topic)``, the lockstep gate's count of taken messages), then calls ``on_taken(topic)``;
    ``resolve`` maps a run-relative topic to the name the node uses (a node in a pursuer's
    namespace). A type :mod:`mp_msgs_py.cdr` reads is taken serialized and handed on as
    :func:`mp_msgs_py.conversions.serialized_message`: the decoders read its bytes, and
    rclpy never builds the message unless a field is read another way.
    A message the ports refused (their ``refused``, :class:`mp_msgs_py.validation.Refusals`)
    is logged as a warning with the count so far, at most once a second.
    """
    refused = getattr(ports, 'refused', None)

    def take(topic: str, msg: Any) -> None:
        ports.take(topic, msg)
        if refused is not None and refused.count != refused.logged:
            news = refused.news()
            if news is not None:
                node.get_logger().warn(news, throttle_duration_sec=1.0)
        if on_taken is not None:
            on_taken(topic)

    def subscribe(topic: Topic) -> Any:
        callback = counted(partial(take, topic.name), topic.name)
        if not cdr.readable(topic.msg_type):
            return node.create_subscription(topic.msg_type, resolve(topic.name), callback,
                                            topic.qos)
        msg_type = topic.msg_type
        return node.create_subscription(
            msg_type, resolve(topic.name),
            lambda data: callback(serialized_message(data, msg_type)), topic.qos, raw=True)

    return Connection(
        {topic.name: subscribe(topic) for topic in ports.subscriptions},
        {topic.name: node.create_publisher(topic.msg_type, resolve(topic.name), topic.qos)
         for topic in ports.publications})


@dataclass
class Connection:
    """A node's subscriptions and publishers for its ports, by run-relative topic name."""

    subscriptions: dict[str, Any]
    publishers: dict[str, Any]
    published: Counter = field(default_factory=Counter)
    """Messages published so far, by topic (what a lockstep notice's manifest lists)."""

    def publish(self, box: Outbox) -> None:
        """Publish every message of ``box`` on its topic's publisher, in order."""
        for topic, msg in box:
            self.publishers[topic].publish(msg)
            self.published[topic] += 1
