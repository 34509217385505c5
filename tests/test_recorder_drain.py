"""A recorder stopped (SIGINT) right after the last message it was sent keeps every message.

Its drain takes what has already arrived before it closes the bag: until the count of
messages stops growing for ``DRAIN_QUIET``, or, once no other node publishes what it records
(a run's other nodes all stopped, as the launcher stops them first), for ``DRAIN_SETTLED``.
"""

import signal
import subprocess
import sys

from conftest import BIN, spin_until, subprocess_env
import pytest
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import Header

from mp_bringup.bag import messages

pytestmark = pytest.mark.ros

SENT = 600
"""A burst the recorder has not taken yet when it is stopped (its queue holds 1000)."""


@pytest.mark.parametrize('publisher_left', [True, False])
def test_a_recorder_stopped_after_a_burst_keeps_it_either_way(ros_context, ros_domain, tmp_path,
                                                           publisher_left):
    """A burst its reader acknowledged is all in the bag, whichever way its drain ended.

    With the publisher still there the drain waits its quiet; with the publisher's node gone,
    the short, settled one (the recorder's debug line says which). That the drain takes a
    backlog is the scripted test's below: here the recorder has mostly taken the burst
    already (its acknowledgements come on DDS's heartbeats), and the test passes without
    any drain too; it fails when the settled way is not taken, or a stop loses messages.
    """
    bag = tmp_path / 'bag'
    recorder = subprocess.Popen([str(BIN / 'recorder'), '--ros-args', '-p', f'output:={bag}',
                                 '--log-level', 'recorder:=debug'],
                                env=subprocess_env(ros_domain, tmp_path),
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    node = Node('drain_probe', context=ros_context)
    pub = node.create_publisher(Header, '/drain/seq',
                                QoSProfile(depth=SENT, reliability=ReliabilityPolicy.RELIABLE))
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() >= 1, timeout=30.0)
        for i in range(SENT):
            pub.publish(Header(frame_id=str(i)))
        # In the recorder's queue (acknowledged by its reader; not waited for, a message DDS
        # must resend would come on its heartbeat, seconds on, after any drain).
        assert pub.wait_for_all_acked(Duration(seconds=20))
        if publisher_left:
            node.destroy_node()  # (its rosout and parameter events publishers too)
            node = None
        recorder.send_signal(signal.SIGINT)
        out, _ = recorder.communicate(timeout=30)
    finally:
        recorder.kill()
        recorder.wait(timeout=10)
        if node is not None:
            node.destroy_node()
    assert recorder.returncode == 0, out
    got = [int(m.frame_id) for topic, _, m in messages(bag) if topic == '/drain/seq']
    assert got == list(range(SENT)), f'{len(got)} of {SENT} kept'
    assert f'drained ({"settled" if publisher_left else "quiet"})' in out, out


class _Queue:
    """An executor whose queue holds ``backlog`` messages, on a clock of its own."""

    def __init__(self, backlog: int):
        self.backlog, self.taken, self.now = backlog, 0, 0.0
        self.last_taken_at = None

    def spin_once(self, timeout_sec: float) -> None:
        if self.backlog:  # a message a millisecond, as long as there are any
            self.backlog -= 1
            self.taken += 1
            self.now += 0.001
            self.last_taken_at = self.now
        else:  # an empty wait lasts its timeout
            self.now += timeout_sec


@pytest.mark.parametrize('settled', [False, True])
@pytest.mark.parametrize('backlog', [0, 1, 250])
def test_a_drain_takes_the_whole_backlog_then_waits_its_quiet(monkeypatch, backlog, settled):
    from mp_msgs_py import nodes
    queue = _Queue(backlog)
    monkeypatch.setattr(nodes.time, 'monotonic', lambda: queue.now)
    asked = []

    def no_publisher_left() -> bool:
        asked.append(queue.now)
        return settled
    nodes._drain(queue, lambda: queue.taken, no_publisher_left)
    assert queue.taken == backlog and queue.backlog == 0
    quiet = queue.now - (queue.last_taken_at or 0.0)
    # Never asked while messages still came in; the shorter quiet only once none is left.
    assert all(at - (queue.last_taken_at or 0.0) >= nodes.DRAIN_SETTLED for at in asked)
    if settled:
        assert nodes.DRAIN_SETTLED <= quiet < nodes.DRAIN_SETTLED + 0.05 + 1e-9
    else:
        assert nodes.DRAIN_QUIET <= quiet < nodes.DRAIN_QUIET + 0.05 + 1e-9


STUCK_NODE = """
import sys, time
from rclpy.node import Node
from mp_msgs_py.nodes import run


class Stuck(Node):
    def __init__(self):
        super().__init__('stuck')
        self.create_timer(0.05, self._on_tick)
        self.ticks = 0

    def _on_tick(self):
        self.ticks += 1
        if self.ticks == 2:
            print('stuck', flush=True)
            end = time.monotonic() + float(sys.argv[1])  # a callback that does not return
            while time.monotonic() < end:
                pass


sys.exit(run(Stuck, 'stuck', sys.argv[2:]))
"""


@pytest.mark.parametrize('second', [signal.SIGINT, signal.SIGTERM])
def test_a_node_stuck_in_a_callback_stops_on_a_second_signal(second, ros_domain, tmp_path):
    # The first SIGINT waits for the callback to end (none is cut short); a second SIGINT,
    # or the launcher's SIGTERM after it, ends the node at once.
    proc = subprocess.Popen([sys.executable, '-c', STUCK_NODE, '120'],
                            env=subprocess_env(ros_domain, tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout.readline().strip() == 'stuck'  # (ends: '' if it dies first)
        proc.send_signal(signal.SIGINT)
        with pytest.raises(subprocess.TimeoutExpired):
            proc.wait(timeout=1.0)  # still in its callback
        proc.send_signal(second)
        proc.wait(timeout=30.0)  # not the 120 s its callback would take
    finally:
        proc.kill()
        proc.wait(timeout=10)
