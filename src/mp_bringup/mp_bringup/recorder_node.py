"""The ``recorder`` node: writes every topic of the graph into a rosbag2 (MCAP) bag.

Topics are discovered as they appear; each is subscribed raw (CDR bytes, no decode) with a
QoS that matches its publishers (reliable and transient-local only if all of them are, so
latched messages are caught). Ctrl-C or SIGTERM closes the bag properly; killed outright
(SIGKILL), it leaves a bag that ``bag_reindex`` repairs with everything but its last second
(the chunk being written goes to the file every :data:`mp_bringup.bag.CHUNK_SECONDS`).

As ``ros2 bag record`` does, the bag keeps for each topic the offered QoS of every publisher
found when it was subscribed, and the RIHS01 type hash they report (a topic published with
another version of its type than the one the bag can describe is not recorded). DDS
discovery carries no writer's history and depth (rclpy reports ``UNKNOWN`` and 0); for the
topics of the Marco Polo contract they are taken from the contract's profile
(:func:`contract_profile`), when its reliability and durability are the discovered ones.
"""

from functools import partial
import importlib
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys
from typing import Optional

from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rclpy.serialization import deserialize_message
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rosbags.interfaces import Qos
from std_msgs.msg import Header

from mp_bringup.bag import BagWriter, CHUNK_SECONDS, offered_qos, STORAGES
from mp_msgs_py import names, qos
from mp_msgs_py.config import ConfigError
from mp_msgs_py.nodes import float_range, keep_clock, run, when_stuck
from mp_msgs_py.qos import contract_profile
from mp_msgs_py.startup import MatchReporter


def message_class(type_name: str) -> type:
    """Return the Python class of ``pkg/msg/Name``."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


def offered_profile(info: TopicEndpointInfo, contract: Optional[QoSProfile]) -> Qos:
    """Return a discovered publisher's offered QoS as the bag records it.

    Everything as discovery reports it; only the history and depth, which DDS discovery does
    not carry, from ``contract`` when it agrees with the publisher on reliability and
    durability.
    """
    q = info.qos_profile
    history, depth = q.history, q.depth
    if (history == HistoryPolicy.UNKNOWN and contract is not None
            and (contract.reliability, contract.durability) == (q.reliability, q.durability)):
        history, depth = contract.history, contract.depth
    return offered_qos(
        q.reliability.name, q.durability.name, history.name, depth,
        deadline_ns=q.deadline.nanoseconds, lifespan_ns=q.lifespan.nanoseconds,
        liveliness=q.liveliness.name, lease_ns=q.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=q.avoid_ros_namespace_conventions)


class RecorderNode(Node):
    """Subscribes to every topic it discovers and writes what arrives to a bag."""

    def __init__(self, **kwargs):
        super().__init__('recorder', **kwargs)
        # Its bag's receive times come from its clock: one clock for the whole recording.
        keep_clock(self)
        self.declare_parameter('output', 'bag', ParameterDescriptor(
            description='Folder of the bag to write (must not exist)', read_only=True))
        self.declare_parameter('storage', 'mcap', ParameterDescriptor(
            description='Bag storage: mcap (Jazzy default) or sqlite3', read_only=True))
        self.declare_parameter('exclude', '', ParameterDescriptor(
            description='Regular expression of topics not to record (empty: record all); '
            'a sim that waits for its recorder (wait_for_subscribers) holds its first step for '
            'a topic of the run not recorded (excluded, or of a type the bag cannot store) '
            'until its start_timeout',
            read_only=True))
        self.declare_parameter('discovery_period', 0.2, ParameterDescriptor(
            description='Wall seconds between looks for new topics',
            floating_point_range=float_range(0.01, 10.0),
            read_only=True))
        exclude = self.get_parameter('exclude').value
        try:
            self._exclude = re.compile(exclude) if exclude else None
        except re.error as exc:
            raise ConfigError('exclude', f'{exclude!r} is not a regular expression: {exc}') \
                from None
        storage = self.get_parameter('storage').value
        if storage not in STORAGES:
            raise ConfigError('storage', f'must be one of {", ".join(STORAGES)}, got '
                              f'{storage!r}')
        output = Path(self.get_parameter('output').value)
        try:
            self.bag = BagWriter(output, storage)
        except OSError as exc:  # it exists, it is under a file, the folder is not writable
            raise ConfigError('output', str(exc) if exc.filename is None else
                              f'{output}: {exc.strerror}') from None
        self._subs: dict[str, object] = {}
        self._skipped: set[str] = set()
        # How far the bag has got, for a sim that must not run ahead of it.
        self._progress_pub = self.create_publisher(Header, names.RECORDER_PROGRESS,
                                                   qos.LOCKSTEP)
        # Whom its subscriptions have matched, for a lockstep sim's start (until it starts:
        # the first notice of its own run's sim; the recorder records every run's).
        self._reporter = MatchReporter(self)
        self._own_step_done = names.run_namespace(self.get_namespace()) + names.SIM_STEP_DONE
        self._timer = self.create_timer(self.get_parameter('discovery_period').value,
                                        self._on_discover,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Crash safety: what has come in goes to the file within CHUNK_SECONDS and a half.
        self._flush_timer = self.create_timer(CHUNK_SECONDS / 2, self.bag.flush,
                                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(f'recording to {self.bag.path}')
        when_stuck(lambda: self.repair_when_gone(os.getpid()))
        self._on_discover()

    def repair_when_gone(self, pid: int) -> Optional[subprocess.Popen]:
        """Start the repair of the open bag, to run once process ``pid`` (this one) is gone.

        For a recorder stuck after its launcher died, about to be ended: its bag would stay
        without footer and metadata.yaml. Returns the repair's process (None: bag closed).
        """
        if self.bag.closed:
            return None
        return subprocess.Popen(
            [sys.executable, '-m', 'mp_bringup.bag_reindex', '--after-pid', str(pid),
             str(self.bag.path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL, start_new_session=True)

    def _on_discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._skipped:
                continue
            if self._exclude is not None and self._exclude.search(topic):
                self._skipped.add(topic)
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # the QoS to match is not known until a publisher exists
            if len(types) != 1 or not self.bag.knows_type(types[0]):
                self._skipped.add(topic)
                self.get_logger().warn(f'not recording {topic}: type {types} unknown or mixed')
                continue
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                           for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                          for i in infos)
            profile = QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=1000,
                reliability=ReliabilityPolicy.RELIABLE if reliable else
                ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else
                DurabilityPolicy.VOLATILE)
            hashes = {str(i.topic_type_hash) for i in infos} - {'INVALID'}
            contract = contract_profile(topic)
            try:
                if len(hashes) > 1:
                    raise ValueError(f'{topic}: published with type hashes {sorted(hashes)}')
                self.bag.add_topic(topic, types[0], [offered_profile(i, contract) for i in infos],
                                   type_hash=next(iter(hashes), None))
            except ValueError as exc:
                self._skipped.add(topic)
                self.get_logger().warn(f'not recording {topic}: {exc}')
                continue
            self._subs[topic] = self.create_subscription(
                message_class(types[0]), topic, partial(self._on_message, topic), profile,
                raw=True)
            self.get_logger().debug(f'recording {topic} [{types[0]}]')

    def _on_message(self, topic: str, data: bytes) -> None:
        self.bag.write(topic, self.get_clock().now().nanoseconds, data)
        if topic == self._own_step_done:
            # The sim's last message of a step: the bag has the step (and the sim started).
            self._reporter.stop()
            self._progress_pub.publish(Header(stamp=deserialize_message(data, Header).stamp))

    def unpublished(self) -> bool:
        """Return whether no other node publishes any topic this records (all stopped)."""
        me = (self.get_name(), self.get_namespace())
        return not any((i.node_name, i.node_namespace) != me
                       for topic in self._subs
                       for i in self.get_publishers_info_by_topic(topic))

    def discard(self) -> None:
        """Close the bag, which has recorded nothing yet, and remove its folder."""
        self.bag.close()
        shutil.rmtree(self.bag.path, ignore_errors=True)

    def close(self) -> None:
        """Close the bag and log what it holds."""
        if not self.bag.closed:
            self.bag.close()
            total = sum(self.bag.counts.values())
            # The context may be shut down already (signal): log without /rosout.
            rclpy.logging.get_logger('mp_bringup.bag').info(
                f'closed {self.bag.path}: {total} messages on {len(self.bag.counts)} topics')


def main(args: Optional[list[str]] = None) -> int:
    """Record until Ctrl-C / SIGTERM, take what has already arrived, then close the bag."""
    return run(RecorderNode, 'recorder', args, on_exit=RecorderNode.close,
               drain=lambda n: sum(n.bag.counts.values()), settled=RecorderNode.unpublished,
               discard=RecorderNode.discard)


if __name__ == '__main__':
    sys.exit(main())
