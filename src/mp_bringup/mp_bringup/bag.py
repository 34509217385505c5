"""Writing and reading rosbag2 bags with ``rosbags`` (no rosbag2_py needed).

Bags are MCAP (Jazzy's default) or SQLite3, with each topic's message definition and RIHS01
type hash, so ``ros2 bag info``/``play``, Foxglove and other readers open them.

Crash safety (MCAP): a chunk of messages goes to the file (and the kernel) as soon as it is
:data:`CHUNK_SECONDS` old (or 1 MiB large), whether or not more messages come
(:meth:`BagWriter.flush`, which the recorder calls on a timer), so a writer killed outright
leaves a file whose complete chunks hold everything but its last second; only the summary,
the footer and ``metadata.yaml`` are missing. :func:`repair_bag` (``bag_reindex``, as
``ros2 bag reindex``) rebuilds them: it scans the chunks up to the first incomplete record,
and writes the messages found into a complete bag of the same name.
"""

from dataclasses import dataclass
from io import BytesIO
import os
from pathlib import Path
import shutil
import tempfile
import time
from typing import Callable, Iterator, Optional, Sequence

from rosbags.interfaces import (
    Connection,
    MessageDefinitionFormat,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.storage_mcap import (
    Channel,
    decompress,
    get_qos,
    McapWriter,
    write_channel,
    write_string,
)
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import get_types_from_idl, get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

_STORAGE = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
STORAGES = tuple(_STORAGE)
"""The storages a bag can be written in (``ros2 bag record -s``)."""
ROS_DISTRO = 'jazzy'
"""The ROS distribution a bag's metadata names (``ros2 bag info``'s "ROS Distro"): the one
whose message definitions it stores (``Stores.ROS2_JAZZY``), where rosbags' writer gives its
own name."""
INFINITE_NS = 2**63 - 1
"""rmw's infinite duration (deadline, lifespan, lease), in nanoseconds."""
CHUNK_SECONDS = 0.5
"""Wall seconds after which the chunk being written goes to the file (crash safety)."""
MCAP_MAGIC = b'\x89MCAP0\r\n'


def _named_distro(metadata: str) -> str:
    """Return rosbags' metadata text with :data:`ROS_DISTRO` as its distribution."""
    return metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}')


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
    ``topic_type_hash`` (RIHS01); rosbags writes only the first. Its metadata record names
    :data:`ROS_DISTRO`. Built on rosbags 0.11.9's MCAP record writers (requirements.txt
    pins it).
    """

    def __init__(self, path: Path, compression) -> None:
        super().__init__(path, compression)
        # The magic and header to the kernel at once: a recorder killed before its first
        # chunk leaves an MCAP file (with no message), not an empty file.
        self.bio.flush()
        self.chunk_opened: Optional[float] = None
        """When (monotonic) the pending chunk got its first message; None: it has none."""

    def write(self, connection: Connection, timestamp: int, data) -> None:
        super().write(connection, timestamp, data)  # closes the chunk at 1 MiB
        if self.chunk.msgs and self.chunk_opened is None:
            self.chunk_opened = time.monotonic()
        self.flush(CHUNK_SECONDS)

    def flush(self, max_age: float = 0.0) -> None:
        """Write out the pending chunk if it has messages at least ``max_age`` seconds old."""
        if self.chunk_opened is not None and time.monotonic() - self.chunk_opened >= max_age:
            self.close_chunk()

    def close_chunk(self) -> None:
        super().close_chunk()
        self.bio.flush()  # to the kernel: a process killed now loses none of it
        self.chunk_opened = None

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

    def close(self, version: int, metadata: str) -> None:
        super().close(version, _named_distro(metadata))


class _SqliteStorage(Sqlite3Writer):
    """rosbags' sqlite3 storage, its schema and metadata naming :data:`ROS_DISTRO`."""

    def close(self, version: int, metadata: str) -> None:
        self.cursor.execute('UPDATE schema SET ros_distro = ?', (ROS_DISTRO,))
        super().close(version, _named_distro(metadata))


class _Writer(Writer):
    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapStorage,
                       StoragePlugin.SQLITE3: _SqliteStorage}

    def close(self) -> None:
        metapath = self.metapath
        super().close()
        # Renamed over the old one: a crash mid-write leaves rosbags' whole file, not half.
        tmp = metapath.with_name(metapath.name + '.tmp')
        tmp.write_text(_named_distro(metapath.read_text('utf8')), 'utf8')
        os.replace(tmp, metapath)


class BagWriter:
    """A rosbag2 bag being written from serialized (CDR) messages."""

    def __init__(self, path: Path, storage: str = 'mcap'):
        if storage not in _STORAGE:
            raise ValueError(f'storage must be one of {sorted(_STORAGE)}, got {storage!r}')
        self.path = Path(path)
        if self.path.exists():
            raise FileExistsError(f'{self.path} exists: a bag is never overwritten')
        above = next((p for p in self.path.parents if p.exists()), None)
        if above is not None and not above.is_dir():
            raise NotADirectoryError(f'{above} is a file, not a folder: no bag can go in it')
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

    def flush(self, max_age: float = CHUNK_SECONDS) -> None:
        """Write out the chunk being filled once it is ``max_age`` wall seconds old (MCAP)."""
        storage = self._writer.storage
        if not self.closed and isinstance(storage, _McapStorage):
            storage.flush(max_age)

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
    """Return the topics of a bag with their counts, and its start and end time (s).

    Raises:
        ValueError: a topic's message definition that does not match its type hash (every
            topic's is checked, as when its messages are read).

    """
    with Reader(Path(path)) as reader:
        type_store(reader.connections, path)
        counts: dict[tuple[str, str], int] = {}
        for c in reader.connections:
            key = (c.topic, c.msgtype)
            counts[key] = counts.get(key, 0) + c.msgcount
        topics = [TopicSummary(t, m, n) for (t, m), n in sorted(counts.items())]
        return topics, reader.start_time * 1e-9, reader.end_time * 1e-9


def messages(path: Path, topics: Optional[list[str]] = None,
             select: Optional[Callable[[str], bool]] = None
             ) -> Iterator[tuple[str, int, object]]:
    """Yield ``(topic, stamp_ns, message)`` of a bag in time order, decoded by rosbags.

    Only the topics in ``topics`` and those ``select`` takes (each: all if None); the others
    are not decoded, nor their message definitions parsed.
    """
    with Reader(Path(path)) as reader:
        conns = [c for c in reader.connections if (topics is None or c.topic in topics)
                 and (select is None or select(c.topic))]
        if not conns:
            return  # (rosbags reads no connections given as all of them)
        deserialize = type_store(conns, path).deserialize_cdr
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, stamp, deserialize(raw, conn.msgtype)


def type_store(connections: Sequence[Connection], path: Path) -> Typestore:
    """Return a rosbags type store of the message definitions ``connections`` carry.

    As rosbags' ``AnyReader`` makes one (a type's definition taken from the bag, checked
    against the connection's RIHS01 hash), but from these connections alone and each
    definition parsed once: a run's bag has some 70 topics, twenty of them Odometry, and
    parsing all their definitions was most of the time it took to open. A type that no
    definition gives (a bag recorded without them) is Jazzy's.

    Raises:
        ValueError: a definition that does not match its connection's type hash.

    """
    types: dict = {}
    parsed: set = set()
    for c in connections:
        # (With the type's name: two types may have the same text, Twist and Accel do.)
        key = (c.msgtype, c.msgdef.format, c.msgdef.data)
        if c.msgdef.format == MessageDefinitionFormat.NONE or key in parsed:
            continue
        parsed.add(key)
        if c.msgdef.format == MessageDefinitionFormat.MSG:
            types.update(get_types_from_msg(c.msgdef.data, c.msgtype))
            continue
        sep = '=' * 80 + '\n'
        if c.msgdef.data.startswith(f'{sep}IDL: '):
            for part in c.msgdef.data.split(sep)[1:]:
                types.update(get_types_from_idl(part.split('\n', 1)[1]))
        else:
            types.update(get_types_from_idl(c.msgdef.data))
    if {c.msgtype for c in connections} - types.keys():  # (with the types they hold)
        types = {**get_typestore(Stores.ROS2_JAZZY).fielddefs, **types}
    store = get_typestore(Stores.EMPTY)
    store.register(types)
    for c in connections:
        if c.digest and c.msgtype in store.fielddefs and \
                (have := store.hash_rihs01(c.msgtype)) != c.digest:
            raise ValueError(f'{path}: topic {c.topic}: its {c.msgtype} definition hashes to '
                             f'{have}, not its recorded {c.digest}')
    return store


@dataclass(frozen=True)
class RepairReport:
    """What :func:`repair_bag` did."""

    path: Path
    repaired: bool
    """False: the bag was complete already (nothing was written)."""
    messages: int
    topics: int
    end_ns: int
    """Receive time of the last message recovered (0: none)."""
    dropped_bytes: int
    """Bytes at the end of the damaged file that held no complete record."""
    kept: Optional[Path] = None
    """Where the damaged file was kept."""

    def text(self) -> str:
        """Return the report as one line."""
        if not self.repaired:
            return f'{self.path}: complete, nothing to repair'
        return (f'{self.path}: repaired: {self.messages} messages on {self.topics} topics, up '
                f'to {self.end_ns * 1e-9:.3f} s; {self.dropped_bytes} bytes at the end held no '
                f'complete record (the damaged file is kept as {self.kept.name})')


def is_complete(bag: Path) -> bool:
    """Return whether a bag folder has its metadata.yaml and every MCAP file its footer."""
    files = list(Path(bag).glob('*.mcap'))
    return (Path(bag) / 'metadata.yaml').is_file() and all(map(_has_footer, files))


def _has_footer(path: Path) -> bool:
    with open(path, 'rb') as f:
        f.seek(0, 2)
        if f.tell() < 8 + 37:
            return False
        f.seek(-37, 2)
        tail = f.read()
    return tail[-8:] == MCAP_MAGIC and tail[:9] == b'\x02\x14' + b'\x00' * 7


class _TruncatedError(Exception):
    """The file ends inside a record."""


def _records(data: memoryview, start: int, end: int) -> Iterator[tuple[int, memoryview, int]]:
    """Yield ``(opcode, body, end offset)`` of the records in ``data[start:end]``."""
    at = start
    while at < end:
        if at + 9 > end:
            raise _TruncatedError(at)
        op = data[at]
        size = int.from_bytes(data[at + 1:at + 9], 'little')
        if at + 9 + size > end:
            raise _TruncatedError(at)
        yield op, data[at + 9:at + 9 + size], at + 9 + size
        at += 9 + size


def _string(body: memoryview, at: int) -> tuple[str, int]:
    n = int.from_bytes(body[at:at + 4], 'little')
    return bytes(body[at + 4:at + 4 + n]).decode(), at + 4 + n


def _metadata_map(raw: bytes) -> dict[str, str]:
    out, at = {}, 0
    body = memoryview(raw)
    while at < len(raw):
        key, at = _string(body, at)
        out[key], at = _string(body, at)
    return out


def repair_bag(bag: Path, force: bool = False) -> RepairReport:
    """Rebuild a bag whose writer was killed: MCAP summary, footer and metadata.yaml.

    The MCAP file is read record by record (the chunks, their schemas, channels and
    messages) up to the first record that is not complete; every message found is written,
    with its topic's type, offered QoS and type hash, into a new complete bag that takes the
    damaged one's place (the damaged file is kept beside it as ``<name>.mcap.damaged``).
    A complete bag is left alone unless ``force``.

    Raises:
        ValueError: when ``bag`` is not a folder holding one MCAP file.

    """
    bag = Path(bag)
    files = sorted(bag.glob('*.mcap'))
    if not bag.is_dir() or len(files) != 1:
        raise ValueError(f'{bag}: not a bag folder with one MCAP file (found '
                         f'{len(files)}; only MCAP bags can be reindexed)')
    source = files[0]
    if not force and is_complete(bag):
        return RepairReport(bag, False, 0, 0, 0, 0)
    data = memoryview(source.read_bytes())
    head = bytes(data[:8])
    # Shorter than the magic but a start of it: killed before the header reached the disk,
    # so a bag that holds nothing (repaired as an empty bag).
    if head != MCAP_MAGIC and not (len(head) < 8 and MCAP_MAGIC.startswith(head)):
        raise ValueError(f'{source}: not an MCAP file (no magic)')
    tmp_root = Path(tempfile.mkdtemp(prefix='.reindex-', dir=bag.parent))
    try:
        writer = BagWriter(tmp_root / bag.name)
        schemas: dict[int, str] = {}
        topics: dict[int, str] = {}
        count, end_ns, good = 0, 0, min(8, len(data))

        def take(op: int, body: memoryview) -> None:
            nonlocal count, end_ns
            if op == 0x03:  # schema: id, name, ...
                schemas[int.from_bytes(body[:2], 'little')] = _string(body, 2)[0]
            elif op == 0x04:  # channel: id, schema id, topic, encoding, metadata
                cid, sid = int.from_bytes(body[:2], 'little'), int.from_bytes(body[2:4], 'little')
                topic, at = _string(body, 4)
                _, at = _string(body, at)
                n = int.from_bytes(body[at:at + 4], 'little')
                raw = bytes(body[at + 4:at + 4 + n])
                meta = _metadata_map(raw)
                if topic not in writer.counts:
                    writer.add_topic(topic, schemas[sid], get_qos(raw),
                                     type_hash=meta.get('topic_type_hash') or None)
                topics[cid] = topic
            elif op == 0x05:  # message: channel, sequence, log time, publish time, data
                cid = int.from_bytes(body[:2], 'little')
                log_time = int.from_bytes(body[6:14], 'little')
                writer.write(topics[cid], log_time, bytes(body[22:]))
                count += 1
                end_ns = max(end_ns, log_time)

        try:
            for op, body, end in _records(data, 8, len(data)):
                if op == 0x0F:  # data end: the summary follows
                    good = end
                    break
                if op == 0x06:  # chunk: start, end, size, crc, compression, records
                    size = int.from_bytes(body[16:24], 'little')
                    crc = int.from_bytes(body[24:28], 'little')
                    compression, at = _string(body, 28)
                    n = int.from_bytes(body[at:at + 8], 'little')
                    try:
                        inner = memoryview(decompress(bytes(body[at + 8:at + 8 + n]),
                                                      compression, size, crc))
                    except Exception as exc:  # a damaged chunk: nothing after it is trusted
                        raise _TruncatedError(exc) from None
                    for iop, ibody, _ in _records(inner, 0, len(inner)):
                        take(iop, ibody)
                else:
                    take(op, body)
                good = end
        except _TruncatedError:
            pass
        writer.close()
        kept = source.with_name(source.name + '.damaged')
        source.replace(kept)
        (bag / 'metadata.yaml').unlink(missing_ok=True)
        for item in (tmp_root / bag.name).iterdir():
            item.replace(bag / item.name)
        return RepairReport(bag, True, count, len(writer.counts), end_ns, len(data) - good, kept)
    finally:
        shutil.rmtree(tmp_root, ignore_errors=True)
