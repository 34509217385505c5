"""Writing and reading rosbag2 bags with ``rosbags`` (no rosbag2_py needed).

Bags are MCAP (Jazzy's default) or SQLite3, with each topic's message definition and RIHS01
type hash, so ``ros2 bag info``/``play``, Foxglove and other readers open them.
"""

from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Optional

from rosbags.highlevel import AnyReader
from rosbags.interfaces import (
    Connection,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

_STORAGE = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_ZERO = QosTime(0, 0)


def offered_qos(reliable: bool, transient_local: bool, depth: int) -> Qos:
    """Return the QoS a topic was offered with, as the bag's metadata records it."""
    return Qos(QosHistory.KEEP_LAST, depth,
               QosReliability.RELIABLE if reliable else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if transient_local else QosDurability.VOLATILE,
               _ZERO, _ZERO, QosLiveliness.AUTOMATIC, _ZERO, False)


class BagWriter:
    """A rosbag2 bag being written from serialized (CDR) messages."""

    def __init__(self, path: Path, storage: str = 'mcap'):
        if storage not in _STORAGE:
            raise ValueError(f'storage must be one of {sorted(_STORAGE)}, got {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists: a bag is never overwritten')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self._writer = Writer(self.path, version=9, storage_plugin=_STORAGE[storage])
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def knows_type(self, msgtype: str) -> bool:
        """Return whether the type's definition is known (only those can be recorded)."""
        return msgtype in self._typestore.fielddefs

    def add_topic(self, topic: str, msgtype: str, qos: Optional[Qos] = None) -> None:
        """Declare a topic before writing to it."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore,
            offered_qos_profiles=[qos] if qos is not None else [])
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """Write one serialized message received at ``stamp_ns``."""
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.counts[topic] += 1

    def close(self) -> None:
        """Finish the bag (footer, metadata.yaml); safe to call twice."""
        if not self.closed:
            self.closed = True
            self._writer.close()


@dataclass(frozen=True)
class TopicSummary:
    """One topic of a bag."""

    topic: str
    msgtype: str
    count: int


def summarize(path: Path) -> tuple[list[TopicSummary], float, float]:
    """Return the topics of a bag with their counts, and its start and end time (s)."""
    with AnyReader([Path(path)]) as reader:
        counts: dict[tuple[str, str], int] = {}
        for c in reader.connections:
            key = (c.topic, c.msgtype)
            counts[key] = counts.get(key, 0) + c.msgcount
        topics = [TopicSummary(t, m, n) for (t, m), n in sorted(counts.items())]
        return topics, reader.start_time * 1e-9, reader.end_time * 1e-9


def messages(path: Path, topics: Optional[list[str]] = None) -> Iterator[tuple[str, int, object]]:
    """Yield ``(topic, stamp_ns, message)`` of a bag in time order, decoded by rosbags."""
    with AnyReader([Path(path)]) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, stamp, reader.deserialize(raw, conn.msgtype)
