"""The ``fault_relay`` node: one topic republished with message faults, over DDS.

    ros2 run mp_sim sim --ros-args -r pursuer_0/detections:=pursuer_0/detections_raw
    ros2 run mp_bringup fault_relay --ros-args -p input:=pursuer_0/detections_raw
        -p output:=pursuer_0/detections -p drop:=0.3 -p jitter:=0.2 -p seed:=1

It subscribes to ``input`` and republishes on ``output`` (put it in front of the consumer
by remapping the consumer's topic, or the publisher's, with ``--ros-args -r``), each
message faulted by :class:`mp_bringup.faults.FaultModel` with the parameters of
:class:`~mp_bringup.faults.FaultConfig` (writable while it runs: ``drop:=1.0`` cuts the
link, ``drop:=0.0`` restores it). Latencies are wall seconds on the steady clock. The
message type and the QoS (reliability, durability) are the input's publisher's, found on
the graph, so one relay serves any topic; messages pass serialised, never decoded.
"""

import heapq
import importlib
import itertools
import sys
import time
from typing import Any, Optional

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile

from mp_bringup.faults import FaultConfig, FaultModel
from mp_msgs_py.nodes import ConfigurationError, keep_clock, run
from mp_msgs_py.parameters import declare_config

DEPTH = 100
"""History depth of the relay's subscription and publisher."""
PERIOD = 0.002
"""Wall seconds between looks at the deliveries due (the latency's resolution)."""


def message_class(type_name: str) -> type:
    """Return the message class of ``pkg/msg/Name``."""
    pkg, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{pkg}.{kind}'), name)


class FaultRelay(Node):
    """Republishes ``input`` on ``output`` through a seeded fault model."""

    def __init__(self, **kwargs: Any):
        super().__init__('fault_relay', **kwargs)
        keep_clock(self)
        for name, text in (('input', 'Topic to read (its publisher gives type and QoS)'),
                           ('output', 'Topic to republish on (what the consumer reads)')):
            self.declare_parameter(name, '', ParameterDescriptor(description=text,
                                                                 read_only=True))
        self.input = self.get_parameter('input').value
        self.output = self.get_parameter('output').value
        if not self.input or not self.output or self.input == self.output:
            raise ConfigurationError(f'input ({self.input!r}) and output ({self.output!r}) '
                                     'must be two different topics')
        self.model = FaultModel(declare_config(self, FaultConfig, self._on_config))
        self.received = self.sent = 0
        self._queue: list[tuple[float, int, bytes]] = []
        self._seq = itertools.count()
        self._pub: Optional[Any] = None
        self._wait = self.create_timer(0.05, self._discover)
        self.create_timer(PERIOD, self._flush)

    def _on_config(self, config: FaultConfig) -> None:
        self.model.config = config  # the streams go on: the same faults for the same seed

    def _discover(self) -> None:
        publishers = self.get_publishers_info_by_topic(self.resolve_topic_name(self.input))
        if not publishers:
            self.get_logger().info(f'waiting for a publisher of {self.input}',
                                   throttle_duration_sec=5.0)
            return
        info = publishers[0]
        kind = message_class(info.topic_type)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=DEPTH,
                         reliability=info.qos_profile.reliability,
                         durability=info.qos_profile.durability)
        self._pub = self.create_publisher(kind, self.output, qos)
        self.create_subscription(kind, self.input, self._on_message, qos, raw=True)
        self._wait.cancel()
        c = self.model.config
        self.get_logger().info(
            f'{self.input} -> {self.output} ({info.topic_type}): drop {c.drop:g}, delay '
            f'{c.delay:g} s, jitter {c.jitter:g} s, duplicate {c.duplicate:g}, seed {c.seed}')

    def _on_message(self, data: bytes) -> None:
        self.received += 1
        now = time.monotonic()
        # Keyed by the name the consumer reads: the in-process link faults the same messages.
        for latency in self.model.latencies(self.output):
            if latency == 0.0 and not self._queue:
                self._send(data)
            else:
                heapq.heappush(self._queue, (now + latency, next(self._seq), data))

    def _flush(self) -> None:
        now = time.monotonic()
        while self._queue and self._queue[0][0] <= now:
            self._send(heapq.heappop(self._queue)[2])

    def _send(self, data: bytes) -> None:
        self._pub.publish(data)
        self.sent += 1


def _report(node: FaultRelay) -> None:
    node.get_logger().info(f'relayed {node.received} messages as {node.sent}')


def main(args: Optional[list[str]] = None) -> int:
    """Run the relay until Ctrl-C."""
    return run(FaultRelay, 'fault_relay', args, on_exit=_report)


if __name__ == '__main__':
    sys.exit(main())
