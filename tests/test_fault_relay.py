"""The fault relay over DDS: the model's faults on a real topic, and a pursuit behind it.

The relay (:mod:`mp_bringup.fault_relay_node`) must fault exactly the messages the model says
(localhost DDS with reliable QoS loses nothing of its own), and a pursuit node reading its
odometry through it keeps driving at moderate loss, stops within its watchdog when the
link is cut (``drop`` set to 1 while it runs) and drives again when it is restored.
"""

from collections import Counter
import math
import subprocess
import sys
import time

from conftest import spin_until, subprocess_env
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from mp_bringup.fault_relay_node import FaultRelay
from mp_bringup.faults import FaultConfig, FaultModel
from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.domain import UnicycleState
from mp_pursuit.pursuit_node import PursuitNode

pytestmark = pytest.mark.ros


def relay(ctx, source: str, target: str, **faults) -> FaultRelay:
    return FaultRelay(context=ctx, parameter_overrides=[
        Parameter('input', value=source), Parameter('output', value=target),
        *(Parameter(k, value=v) for k, v in faults.items())])


def test_the_relay_faults_exactly_what_the_model_says(ros_context):
    faults = {'drop': 0.3, 'duplicate': 0.2, 'jitter': 0.05, 'seed': 3}
    node = relay(ros_context, 'pursuer_0/detections_raw', 'pursuer_0/detections', **faults)
    probe = Node('probe', context=ros_context)
    pub = probe.create_publisher(PoseWithCovarianceStamped, 'pursuer_0/detections_raw',
                                 qos.SENSOR_STREAM)
    got = []
    probe.create_subscription(PoseWithCovarianceStamped, 'pursuer_0/detections',
                              lambda m: got.append(m.header.stamp.sec), qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    ex.add_node(probe)
    assert spin_until(ex, lambda: pub.get_subscription_count() > 0
                      and probe.count_publishers('pursuer_0/detections') > 0, timeout=10.0)
    n = 300
    for k in range(n):
        msg = PoseWithCovarianceStamped()
        msg.header.stamp.sec = k
        pub.publish(msg)
        # One at a time into the relay (no history overflows), 2 ms or more apart: a
        # jitter of 50 ms reorders them.
        assert spin_until(ex, lambda k=k: node.received > k, timeout=5.0)
        time.sleep(0.002)
    model = FaultModel(FaultConfig(**faults))
    expected = Counter(k for k in range(n) for _ in model.latencies('pursuer_0/detections'))
    assert spin_until(ex, lambda: len(got) >= sum(expected.values()), timeout=10.0), \
        (len(got), sum(expected.values()), node.received, node.sent)
    ex.spin_once(timeout_sec=0.2)
    assert Counter(got) == expected
    assert got != sorted(got)  # reordered
    assert node.received == n and node.sent == len(got)
    node.destroy_node()
    probe.destroy_node()


def test_a_pursuit_behind_the_relay_stops_when_the_link_is_cut(ros_context):
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('odom_timeout', value=0.5)])
    # The consumer reads pursuer_0/odom as ever; the robot's odometry goes to the relay.
    link = relay(ros_context, 'pursuer_0/odom_raw', 'pursuer_0/odom', drop=0.3,
                 jitter=0.02, seed=1)
    probe = Node('probe', context=ros_context)
    odom = probe.create_publisher(Odometry, 'pursuer_0/odom_raw', qos.SENSOR_STREAM)
    plan = probe.create_publisher(Path, names.pursuer_topic(0, names.PLAN),
                                  qos.LATCHED_STATE)
    cmds = []
    probe.create_subscription(Twist, names.pursuer_topic(0, names.CMD_VEL),
                              lambda m: cmds.append((time.monotonic(), m.linear.x,
                                                     m.angular.z)), qos.COMMAND)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (pursuit, link, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: odom.get_subscription_count() > 0, timeout=10.0)

    def now():
        return probe.get_clock().now().nanoseconds * 1e-9
    plan.publish(cv.path_to_msg(now(), [(2.5, 4.0), (2.5, 6.0)]))
    state = UnicycleState(2.5, 2.5, math.pi / 2)

    def feed(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            odom.publish(cv.odometry_from_state(state, now(), 'pursuer_0/base_link'))
            for _ in range(5):
                ex.spin_once(timeout_sec=0.01)

    feed(2.0)
    assert cmds and cmds[-1][1] > 0.0, 'the pursuer did not follow its plan at 30 % loss'
    assert 0 < link.sent < link.received
    link.set_parameters([Parameter('drop', value=1.0)])  # the link is cut
    cut = time.monotonic()
    feed(2.5)
    stopped = [c for c in cmds if c[0] > cut and c[1] == 0.0 and c[2] == 0.0]
    assert stopped and stopped[0][0] - cut < 1.5  # the node's watchdog: 1 s, 0.1 s timer
    assert all(c[1] == 0.0 for c in cmds if c[0] > stopped[0][0])
    link.set_parameters([Parameter('drop', value=0.0)])  # restored
    restored = time.monotonic()
    feed(1.0)
    assert any(c[1] > 0.0 for c in cmds if c[0] > restored)
    for n in (pursuit, link, probe):
        n.destroy_node()


@pytest.mark.slow
def test_bad_topics_are_one_line_and_exit_2(tmp_path, ros_domain):
    proc = subprocess.run([sys.executable, '-m', 'mp_bringup.fault_relay_node', '--ros-args',
                           '-p', 'input:=a', '-p', 'output:=a'], capture_output=True,
                          text=True, timeout=60, env=subprocess_env(ros_domain, tmp_path))
    assert proc.returncode == 2
    assert proc.stderr.strip().count('\n') == 0 and 'two different topics' in proc.stderr
    assert 'Traceback' not in proc.stderr
