"""Writing and reading rosbag2 bags with ``rosbags`` (no rosbag2_py needed).

Bags are MCAP (Jazzy's default) or SQLite3, with each topic's message definition and RIHS01
type hash, so ``ros2 bag info``/``play``, Foxglove and other readers open them.
"""

from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Iterator, Optional, Sequence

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
from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
from rosbags.typesys import get_typestore, Stores

_STORAGE = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
INFINITE_NS = 2**63 - 1
"""rmw's infinite duration (deadline, lifespan, lease), in nanoseconds."""


def _qos_time(ns: Optional[int]) -> QosTime:
    sec, nsec = divmod(INFINITE_NS if ns is None else int(ns), 10**9)
    return QosTime(sec, nsec)


def offered_qos(reliability: str, durability: str, history: str = 'unknown', depth: int = 0,
                deadline_ns: Optional[int] = None, lifespan_ns: Optional[int] = None,
                liveliness: str = 'automatic', lease_ns: Optional[int] = None,
                avoid_ros_namespace_conventions: bool = False) -> Qos:
    """Return one publisher's offered QoS, as a bag's metadata records it.

    Policies by their rmw names (``reliable``, ``best_effort``, ``transient_local``,
    ``volatile``, ``keep_last``, ``keep_all``, ``unknown``, ...), durations in nanoseconds
    (None: infinite). DDS discovery does not carry a writer's history and depth: what a
    recorder sees of another process's publisher is ``unknown`` and 0 (as in rosbag2's bags).
    """
    return Qos(QosHistory[history.upper()], int(depth), QosReliability[reliability.upper()],
               QosDurability[durability.upper()], _qos_time(deadline_ns),
               _qos_time(lifespan_ns), QosLiveliness[liveliness.upper()], _qos_time(lease_ns),
               bool(avoid_ros_namespace_conventions))


class _McapStorage(McapWriter):
    """rosbags' MCAP storage with each channel's metadata as rosbag2_storage_mcap writes it.

    rosbag2 (``MCAPStorage::create_topic``) gives a channel two metadata entries,
    ``offered_qos_profiles`` (the YAML list of the publishers' offered QoS) and
    ``topic_type_hash`` (RIHS01); rosbags writes only the first. Built on rosbags 0.11.9's
    MCAP record writers (requirements.txt pins it).
    """

    def add_connection(self, connection: Connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles),
                           ('topic_type_hash', connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                     connection.ext.serialization_format,
                                     metadata.getvalue()))
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)


class _Writer(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapStorage}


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
        self._writer = _Writer(self.path, version=9, storage_plugin=_STORAGE[storage])
        self._writer.open()
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self.closed = False

    def knows_type(self, msgtype: str) -> bool:
        """Return whether the type's definition is known (only those can be recorded)."""
        return msgtype in self._typestore.fielddefs

    def type_hash(self, msgtype: str) -> str:
        """Return the RIHS01 hash of the definition the bag stores for ``msgtype``."""
        return self._typestore.hash_rihs01(msgtype)

    def add_topic(self, topic: str, msgtype: str, offered: Sequence[Qos] = (),
                  type_hash: Optional[str] = None) -> None:
        """Declare a topic before writing to it.

        ``offered``: the offered QoS of each of its publishers. ``type_hash``: the RIHS01
        hash its publishers report; a hash other than that of the definition this bag would
        store (another version of the type) raises ``ValueError``, as the messages could
        not be decoded with it.
        """
        known = self.type_hash(msgtype)
        if type_hash is not None and type_hash != known:
            raise ValueError(f'{topic}: {msgtype} is published with type hash {type_hash}, '
                             f'the known definition has {known}')
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=self._typestore, offered_qos_profiles=list(offered))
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
