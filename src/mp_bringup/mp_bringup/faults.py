"""Message faults: a seeded model that drops, delays, duplicates and reorders messages.

One model, two transports. In process, a :class:`FaultyLink` sits in the runner's bus
(``run_in_process(..., link=...)``): what a stage publishes is recorded as published, and
the link decides what each subscriber gets and when (in sim time, at the granularity of
the chain's steps). Over DDS, the ``fault_relay`` node (:mod:`mp_bringup.fault_relay_node`)
subscribes to a topic and republishes it, with the same faults, on the name the consumer
reads (its latencies in wall seconds).

Per message, in this order: lost with probability ``drop``; else delivered after
``delay`` plus a uniform draw in [0, ``jitter``] (a jitter beyond the publishing period
lets later messages overtake: reordering), and with probability ``duplicate`` delivered a
second time after its own latency. Each topic draws from its own stream, seeded by
``seed`` and the topic's name, and every message takes the same four draws, so what
happens to the n-th message of a topic depends only on the seed, the topic and n: the
relay and the link fault the same messages.
"""

from collections import Counter
from dataclasses import dataclass
from fnmatch import fnmatch
import heapq
import itertools
import math
import random
from typing import Any, Sequence

from mp_msgs_py import names
from mp_msgs_py.config import param, StageConfig

FAULTED_TOPICS = (f'{names.PURSUER_PREFIX}*/{names.DETECTIONS}',
                  f'{names.PURSUER_PREFIX}*/{names.ODOM}', names.PURSUER_POSES)
"""What :class:`FaultyLink` faults unless told otherwise: every sensor and pose stream."""


@dataclass(frozen=True)
class FaultConfig(StageConfig):
    """How messages are faulted (the ``fault_relay`` node's parameters, one to one)."""

    drop: float = param(0.0, 'Probability that a message is lost', low=0.0, high=1.0,
                        read_only=False)
    delay: float = param(0.0, 'Latency of every message delivered', unit='s', low=0.0,
                         high=60.0, read_only=False)
    jitter: float = param(0.0, 'A further latency, uniform in [0, jitter] per delivery; '
                          'beyond the publishing period it reorders messages', unit='s',
                          low=0.0, high=60.0, read_only=False)
    duplicate: float = param(0.0, 'Probability that a message delivered is delivered a '
                             'second time (with its own latency)', low=0.0, high=1.0,
                             read_only=False)
    seed: int = param(0, 'Seed of the faults (each topic draws its own stream from it)',
                      low=0, high=2 ** 31 - 1)


class FaultModel:
    """Decides, message by message, how often and how late each one is delivered."""

    def __init__(self, config: FaultConfig = FaultConfig()):
        self.config = config
        self._streams: dict[str, random.Random] = {}

    def latencies(self, topic: str) -> list[float]:
        """Return the latencies of the next message of ``topic``: [] lost, two duplicated."""
        rng = self._streams.get(topic)
        if rng is None:
            # A string seed is hashed by SHA-512: the same stream in every process.
            rng = self._streams[topic] = random.Random(f'{self.config.seed}:{topic}')
        lost, first, again, second = rng.random(), rng.random(), rng.random(), rng.random()
        c = self.config
        if lost < c.drop:
            return []
        out = [c.delay + c.jitter * first]
        if again < c.duplicate:
            out.append(c.delay + c.jitter * second)
        return out


class FaultyLink:
    """The in-process runner's faulty transport (``run_in_process(..., link=...)``).

    Topics matching one of ``topics`` (shell patterns on the run-relative name) published
    in ``[start, end)`` sim seconds are faulted by ``model``; every other message is
    delivered at once, in order, as without a link. ``FaultyLink(FaultModel(FaultConfig(
    drop=1.0)), ['pursuer_2/odom'], start=30.0)`` cuts pursuer_2's odometry at 30 s.
    """

    def __init__(self, model: FaultModel, topics: Sequence[str] = FAULTED_TOPICS,
                 start: float = 0.0, end: float = math.inf):
        self.model = model
        self.topics = tuple(topics)
        self.start, self.end = start, end
        self._queue: list[tuple[float, int, str, Any]] = []
        self._seq = itertools.count()
        self._faulted: dict[str, bool] = {}
        self.published: Counter = Counter()
        """Faulted messages published, by topic."""
        self.delivered: Counter = Counter()
        """Deliveries of faulted messages (a duplicate counts twice), by topic."""
        self.lost: Counter = Counter()
        """Faulted messages never delivered, by topic."""

    def faulted(self, topic: str) -> bool:
        """Return whether ``topic`` is one the link faults."""
        hit = self._faulted.get(topic)
        if hit is None:
            hit = self._faulted[topic] = any(fnmatch(topic, p) for p in self.topics)
        return hit

    def send(self, t: float, topic: str, msg: Any) -> None:
        """Take ``msg`` of ``topic`` published at ``t``; :meth:`due` hands it on."""
        if not (self.start <= t < self.end and self.faulted(topic)):
            heapq.heappush(self._queue, (t, next(self._seq), topic, msg))
            return
        self.published[topic] += 1
        latencies = self.model.latencies(topic)
        if not latencies:
            self.lost[topic] += 1
        for latency in latencies:
            self.delivered[topic] += 1
            heapq.heappush(self._queue, (t + latency, next(self._seq), topic, msg))

    def due(self, t: float) -> list[tuple[str, Any]]:
        """Return ``(topic, message)`` of every delivery due by ``t``, in delivery order."""
        out = []
        # A step's time is a float; a latency of 0 must land on the same step.
        while self._queue and self._queue[0][0] <= t + 1e-9:
            _, _, topic, msg = heapq.heappop(self._queue)
            out.append((topic, msg))
        return out

    @property
    def in_flight(self) -> int:
        """Deliveries not yet due."""
        return len(self._queue)
