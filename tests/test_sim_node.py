"""The sim node, launch-free: a private Context, an explicit executor, deadlines."""

import math

from conftest import spin_until
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.nodes import ConfigurationError
from mp_msgs_py.scenario import load_scenario
from mp_sim.evaders import scenario_evaders
from mp_sim.sim_node import SimNode

pytestmark = pytest.mark.ros


class Probe:
    """A test-side node: records odometry, detections and clock; publishes cmd_vel."""

    def __init__(self, ctx, pursuer: int = 0):
        self.node = Node('probe', context=ctx)
        self.odom: list = []
        self.detections: list = []
        self.clock: list = []
        self.cmd = self.node.create_publisher(
            Twist, names.pursuer_topic(pursuer, names.CMD_VEL), qos.COMMAND)
        self.node.create_subscription(
            Odometry, names.pursuer_topic(pursuer, names.ODOM),
            lambda m: self.odom.append(cv.state_from_odometry(m)), qos.SENSOR_STREAM)
        self.node.create_subscription(
            PoseWithCovarianceStamped, names.pursuer_topic(pursuer, names.DETECTIONS),
            lambda m: self.detections.append(cv.detection_from_msg(m, pursuer)),
            qos.SENSOR_STREAM)
        self.node.create_subscription(
            Clock, names.CLOCK, lambda m: self.clock.append(cv.time_from_msg(m.clock)),
            qos.CLOCK)


def make(ctx, **params):
    overrides = [Parameter(k, value=v) for k, v in params.items()]
    sim = SimNode(context=ctx, parameter_overrides=overrides)
    probe = Probe(ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(sim)
    executor.add_node(probe.node)
    return sim, probe, executor


def test_lockstep_arc_matches_closed_form(ros_context):
    sim, probe, ex = make(ros_context, scenario='paper_open', real_time_factor=0.0,
                          lockstep=True, expected_controllers=1, marker_rate=0.0)
    v, w = 0.3, 0.4
    # A lockstep controller: answer every odometry with the same command.
    probe.node.create_subscription(
        Odometry, names.pursuer_topic(0, names.ODOM),
        lambda _: probe.cmd.publish(cv.twist_to_msg(v, w)), qos.SENSOR_STREAM)
    assert spin_until(ex, lambda: len(probe.odom) >= 81, timeout=30.0)
    t, s = probe.odom[80]
    assert t == pytest.approx(80 * 0.05, abs=1e-9)
    spec = load_scenario('paper_open').pursuers[0]
    # The circle of radius v / w through the start, turned by w t.
    r = v / w
    cx, cy = spec.x - r * math.sin(spec.theta), spec.y + r * math.cos(spec.theta)
    assert s.x == pytest.approx(cx + r * math.sin(spec.theta + w * t), abs=1e-9)
    assert s.y == pytest.approx(cy - r * math.cos(spec.theta + w * t), abs=1e-9)
    assert (s.v, s.w) == (v, w)
    assert sim.lockstep_timeouts == 0
    assert [o[0] for o in probe.odom[:81]] == pytest.approx([k * 0.05 for k in range(81)])
    sim.destroy_node()


def test_clock_and_detections(ros_context):
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper'), Parameter('real_time_factor', value=0.0),
        Parameter('marker_rate', value=0.0)])
    probe = Probe(ros_context, pursuer=4)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(probe.node)
    assert spin_until(ex, lambda: probe.clock and probe.clock[-1] >= 14.0, timeout=30.0)
    assert all(b > a for a, b in zip(probe.clock, probe.clock[1:]))
    # Target 0 of the paper scenario crosses pursuer_4's disc from t ~ 5.5 s.
    assert probe.detections, 'no detection reached the probe'
    target = scenario_evaders(load_scenario('paper'))[0]
    for d in probe.detections:
        assert round(d.stamp * 10) == pytest.approx(d.stamp * 10, abs=1e-6)  # 10 Hz samples
        x, y = target.at(d.stamp)
        assert math.hypot(d.x - x, d.y - y) < 6 * 0.05
        assert d.covariance == pytest.approx((0.0025, 0.0, 0.0, 0.0025))
    sim.destroy_node()


def test_non_finite_cmd_vel_is_rejected(ros_context):
    sim, probe, ex = make(ros_context, scenario='paper_open', real_time_factor=20.0,
                          marker_rate=0.0)
    assert spin_until(ex, lambda: probe.odom and probe.cmd.get_subscription_count() > 0, 10)
    for bad in [(math.nan, 0.0), (0.2, math.inf), (-math.inf, math.nan)]:
        probe.cmd.publish(cv.twist_to_msg(*bad))
    start = len(probe.odom)
    assert spin_until(ex, lambda: len(probe.odom) > start + 40, timeout=20.0)
    xs = {round(s.x, 12) for _, s in probe.odom}
    assert len(xs) == 1, 'a non-finite command moved the robot'
    assert sim._rejected == 3
    sim.destroy_node()


def test_stale_cmd_vel_counts_as_zero(ros_context):
    sim, probe, ex = make(ros_context, scenario='paper_open', real_time_factor=20.0,
                          marker_rate=0.0, cmd_timeout=0.5)
    assert spin_until(ex, lambda: probe.odom and probe.cmd.get_subscription_count() > 0, 10)
    probe.cmd.publish(cv.twist_to_msg(0.4, 0.0))
    assert spin_until(ex, lambda: probe.odom[-1][1].v > 0, timeout=10.0)
    t_cmd = next(t for t, s in probe.odom if s.v > 0) - 0.05
    assert spin_until(ex, lambda: probe.odom[-1][0] > t_cmd + 3.0, timeout=20.0)
    moving = [t for t, s in probe.odom if s.v > 0]
    # Applied from the step after it arrived until cmd_timeout later, then zero.
    assert max(moving) - min(moving) == pytest.approx(0.5, abs=0.05 + 1e-9)
    assert probe.odom[-1][1].v == 0.0
    sim.destroy_node()


def test_sim_refuses_use_sim_time(ros_context):
    sim, _, _ = make(ros_context, scenario='paper_open')
    result = sim.set_parameters([Parameter('use_sim_time', value=True)])[0]
    assert not result.successful and 'clock source' in result.reason
    sim.destroy_node()


def test_sim_started_on_sim_time_is_a_clear_error(ros_context):
    with pytest.raises(ConfigurationError, match='use_sim_time: sim is the clock source'):
        SimNode(context=ros_context, parameter_overrides=[
            Parameter('scenario', value='paper_open'), Parameter('use_sim_time', value=True)])


def test_sim_lockstep_is_fixed_for_the_run(ros_context):
    """As every stage's: a sim leaving lockstep mid-run would step on without the stages."""
    sim, _, _ = make(ros_context, scenario='paper_open', lockstep=True)
    result = sim.set_parameters([Parameter('lockstep', value=False)])[0]
    assert not result.successful and 'read-only' in result.reason
    assert sim.cfg.lockstep is True
    sim.destroy_node()


def test_bad_scenario_parameter_is_a_clear_error(ros_context, tmp_path):
    from mp_msgs_py.scenario import ScenarioError
    with pytest.raises(ScenarioError, match='no such file'):
        SimNode(context=ros_context,
                parameter_overrides=[Parameter('scenario', value=str(tmp_path / 'x.yaml'))])


def test_a_recording_sim_starts_once_a_reader_besides_it_takes_the_commands(ros_context):
    # wait_for_subscribers: a bag that misses nothing. A reader on every topic of the sim,
    # but on no cmd_vel yet: the first commands would go unrecorded, so no step.
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('real_time_factor', value=0.0),
        Parameter('wait_for_subscribers', value=True), Parameter('marker_rate', value=0.0)])
    reader = Node('reader', context=ros_context)
    for topic in sim._all_pubs:
        reader.create_subscription(topic.msg_type, topic.topic_name, lambda _: None,
                                   topic.qos_profile)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim)
    ex.add_node(reader)
    # No controller yet: nothing to record on the commands, so the sim steps.
    assert spin_until(ex, lambda: sim.world.steps > 0, timeout=15.0)
    sim.destroy_node()
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('real_time_factor', value=0.0),
        Parameter('wait_for_subscribers', value=True), Parameter('marker_rate', value=0.0)])
    ex.add_node(sim)
    controller = reader.create_publisher(Twist, names.pursuer_topic(0, names.CMD_VEL),
                                         qos.COMMAND)
    assert spin_until(ex, lambda: sim._cmd_subs[0].get_publisher_count() > 0, timeout=10.0)
    # A controller on pursuer_0's commands, which only the sim reads: no step.
    assert not spin_until(ex, lambda: sim.world.steps > 0, timeout=2.0)
    # Now they are read, as the recorder reads them.
    reader.create_subscription(Twist, sim._cmd_subs[0].topic_name, lambda _: None,
                               qos.COMMAND)
    assert spin_until(ex, lambda: sim.world.steps > 0, timeout=15.0)
    controller.destroy()
    sim.destroy_node()
    reader.destroy_node()


def test_a_recording_sim_starts_once_the_recorder_reads_every_topic_of_the_run(ros_context):
    # What a stage publishes from the first step on (here tracker/step_done) would miss the
    # bag while the recorder (the publisher of recorder/progress) has not subscribed to it.
    from std_msgs.msg import Header, String
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('real_time_factor', value=0.0),
        Parameter('wait_for_subscribers', value=True), Parameter('marker_rate', value=0.0)])
    recorder = Node('recorder', context=ros_context)
    recorder.create_publisher(Header, names.RECORDER_PROGRESS, qos.LOCKSTEP)
    for topic in [*sim._all_pubs, sim.master.publisher, sim._reporter._publisher]:
        recorder.create_subscription(topic.msg_type, topic.topic_name, lambda _: None,
                                     topic.qos_profile)
    stage = Node('tracker', context=ros_context)
    stage.create_publisher(Header, names.TRACKER_STEP_DONE, qos.LOCKSTEP)
    # Read by another node, and a topic outside the contract nobody reads: neither counts.
    stage.create_subscription(Header, names.TRACKER_STEP_DONE, lambda _: None, qos.LOCKSTEP)
    stage.create_publisher(String, 'chatter', 10)
    ex = SingleThreadedExecutor(context=ros_context)
    for node in (sim, recorder, stage):
        ex.add_node(node)
    assert spin_until(ex, lambda: sim.count_publishers(names.TRACKER_STEP_DONE) > 0 and
                      sim.count_publishers(names.RECORDER_PROGRESS) > 0, timeout=10.0)
    assert not spin_until(ex, lambda: sim.world.steps > 0, timeout=2.0)
    assert sim._unrecorded(sim._now() + 1.0) == ['/tracker/step_done']  # a look now
    recorder.create_subscription(Header, names.TRACKER_STEP_DONE, lambda _: None,
                                 qos.LOCKSTEP)
    assert spin_until(ex, lambda: sim.world.steps > 0, timeout=15.0)
    sim.destroy_node()
    recorder.destroy_node()
    stage.destroy_node()
