"""The pursuit node, launch-free: captures in the simulator, and the watchdog."""

import math
import time

from conftest import spin_until
from geometry_msgs.msg import PointStamped, Twist
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header, Int32
import yaml

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.lockstep import step_done
from mp_msgs_py.scenario import scenario_path
from mp_pursuit.pursuit_node import PursuitNode
from mp_sim.sim_node import SimNode

pytestmark = pytest.mark.ros


def one_on_one(tmp_path, pursuer_pose, entry, heading, speed):
    tree = yaml.safe_load(scenario_path('paper_open').read_text())
    tree['pursuers'] = [dict(tree['pursuers'][0], pose=list(pursuer_pose))]
    tree['targets']['scripted'] = [{'t_enter': 0.0, 'entry': list(entry), 'heading': heading,
                                    'speed': speed}]
    tree['coverage']['k'] = 1
    tree['simulation']['duration'] = 60.0
    path = tmp_path / 'one_on_one.yaml'
    path.write_text(yaml.safe_dump(tree))
    return str(path)


@pytest.mark.slow
@pytest.mark.parametrize('pose,entry,heading,speed,sim_time', [
    ((5.0, 5.0, 0.0), (0.0, 7.0), -0.2, 0.2, True),
    ((2.0, 2.0, 3.0), (10.0, 3.0), 2.8, 0.25, True),
    ((8.0, 8.0, -1.5), (4.0, 0.0), 1.4, 0.15, True),
    # Off /clock (as the launcher runs it in lockstep): its answers go by the odometry's
    # stamps, not its own clock's wall time.
    ((5.0, 5.0, 0.0), (0.0, 7.0), -0.2, 0.2, False),
])
def test_pursuit_captures_in_lockstep(ros_context, tmp_path, pose, entry, heading, speed,
                                      sim_time):
    sc = one_on_one(tmp_path, pose, entry, heading, speed)
    sim = SimNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value=sc), Parameter('real_time_factor', value=0.0),
        Parameter('lockstep', value=True), Parameter('expected_controllers', value=1),
        Parameter('marker_rate', value=0.0)])
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value=sc), Parameter('answer_odometry', value=True),
        Parameter('use_sim_time', value=sim_time)])
    probe = Node('probe', context=ros_context)
    planned = []  # the stamps of the interceptions it planned
    probe.create_subscription(PointStamped, names.pursuer_topic(0, names.INTERCEPT_POINT),
                              lambda m: planned.append(cv.time_from_msg(m.header.stamp)),
                              qos.LATCHED_STATE)
    target = probe.create_publisher(Int32, names.pursuer_topic(0, names.TARGET),
                                    qos.LATCHED_STATE)
    tracks = probe.create_publisher(Odometry, names.TRACKS_CONFIRMED, qos.SENSOR_STREAM)

    def relay(msg):  # the ground truth stands in for the tracker here
        t = cv.target_from_msg(msg)
        tracks.publish(cv.track_to_msg(TrackEstimate(t.target_id, t.stamp, t.x, t.y, t.vx,
                                                     t.vy)))
    probe.create_subscription(Odometry, names.GROUND_TRUTH_TARGETS, relay, qos.SENSOR_STREAM)
    captures = []
    probe.create_subscription(Odometry, names.pursuer_topic(0, names.CAPTURES),
                              lambda m: captures.append(cv.capture_from_msg(m, 0)), qos.EVENTS)
    msg = Int32()
    msg.data = 0
    target.publish(msg)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim, pursuit, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: captures or sim.done, timeout=120.0)
    assert captures, f'no capture by t = {sim.world.t:.1f} s'
    assert captures[0].target_id == 0
    assert not sim.world.exited
    assert sim.lockstep_timeouts == 0
    assert planned and max(planned) <= captures[0].stamp, 'an interception not at a step'
    for n in (sim, pursuit, probe):
        n.destroy_node()


def plan_probe(ros_context, pursuit):
    """Return a probe for pursuer_0 and an executor spinning it with ``pursuit``.

    The probe publishes odometry and plans and keeps the commands as ``(wall time, v, w)``.
    """
    probe = Node('probe', context=ros_context)
    odom = probe.create_publisher(Odometry, names.pursuer_topic(0, names.ODOM),
                                  qos.SENSOR_STREAM)
    plan = probe.create_publisher(Path, names.pursuer_topic(0, names.PLAN), qos.LATCHED_STATE)
    cmds = []
    probe.create_subscription(Twist, names.pursuer_topic(0, names.CMD_VEL),
                              lambda m: cmds.append((time.monotonic(), m.linear.x,
                                                     m.angular.z)), qos.COMMAND)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(pursuit)
    ex.add_node(probe)
    return probe, odom, plan, cmds, ex


def test_watchdog_stops_the_robot_when_odometry_stops(ros_context):
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('odom_timeout', value=0.5)])
    probe, odom, plan, cmds, ex = plan_probe(ros_context, pursuit)

    def now():
        return probe.get_clock().now().nanoseconds * 1e-9
    plan.publish(cv.path_to_msg(now(), [(2.5, 4.0), (2.5, 6.0)]))
    start = time.monotonic()
    state = UnicycleState(2.5, 2.5, math.pi / 2)
    while time.monotonic() - start < 1.5:
        odom.publish(cv.odometry_from_state(state, now(), 'pursuer_0/base_link'))
        ex.spin_once(timeout_sec=0.05)
    assert cmds and cmds[-1][1] > 0.0, 'the pursuer did not follow its plan'
    stopped_feeding = time.monotonic()
    assert spin_until(ex, lambda: cmds[-1][0] > stopped_feeding and cmds[-1][1] == 0.0
                      and cmds[-1][2] == 0.0, timeout=5.0)
    assert cmds[-1][0] - stopped_feeding < 2.5
    pursuit.destroy_node()
    probe.destroy_node()


def test_running_free_a_new_plan_is_acted_on_at_once(ros_context):
    """A plan arriving between two ticks of the control timer is answered on arrival.

    The timer ticks every 10 s here, so a command within a second of the plan (and after
    it) can only come from the plan's arrival.
    """
    created = time.monotonic()
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('control_rate', value=0.1)])
    probe, odom, plan, cmds, ex = plan_probe(ros_context, pursuit)
    assert spin_until(ex, lambda: odom.get_subscription_count() and plan.get_subscription_count()
                      and probe.count_publishers(names.pursuer_topic(0, names.CMD_VEL)),
                      timeout=8.0)

    def now():
        return probe.get_clock().now().nanoseconds * 1e-9
    odom.publish(cv.odometry_from_state(UnicycleState(2.5, 2.5, math.pi / 2), now(),
                                        'pursuer_0/base_link'))
    assert spin_until(ex, lambda: pursuit.ports.odom_stamp is not None, timeout=2.0)
    sent = time.monotonic()
    assert sent - created < 9.0, 'too slow to start: the timer may have ticked'
    assert not cmds
    plan.publish(cv.path_to_msg(now(), [(2.5, 4.0), (2.5, 6.0)]))
    assert spin_until(ex, lambda: cmds, timeout=1.0), 'no command on the new plan'
    # Sent after the plan, and a move (with no plan the robot holds still: zero).
    assert cmds[0][0] > sent and (cmds[0][1], cmds[0][2]) != (0.0, 0.0)
    pursuit.destroy_node()
    probe.destroy_node()


def test_in_lockstep_a_notice_that_overtakes_its_odometry_waits_for_it(ros_context):
    """The planner's notice of a step may come before the sim's odometry of that step.

    Between hosts, DDS resends what a cut link lost writer by writer, so the notice (the
    planner's writer) can overtake the odometry (the sim's). The notice's manifest says
    that one odometry message belongs to the step: the pursuit answers once it is there,
    with a command for that odometry. Without the manifest it never answered (the step had
    run on the old odometry, found it stale and said nothing): the run stalled until the
    sim's lockstep timeout.
    """
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('answer_odometry', value=True),
        Parameter('wait_for_planner', value=True)])
    probe, odom, plan, cmds, ex = plan_probe(ros_context, pursuit)
    notice = probe.create_publisher(Header, names.PLANNER_STEP_DONE, qos.LOCKSTEP)
    assert spin_until(ex, lambda: odom.get_subscription_count() and
                      notice.get_subscription_count() and plan.get_subscription_count(),
                      timeout=8.0)
    state = UnicycleState(2.5, 2.5, math.pi / 2)
    plan.publish(cv.path_to_msg(0.0, [(2.5, 4.0), (2.5, 6.0)]))
    for k, t in enumerate((0.0, 0.05)):
        odom.publish(cv.odometry_from_state(state, t, 'pursuer_0/base_link'))
        notice.publish(step_done(t, {names.pursuer_topic(0, names.ODOM): 1}))
        assert spin_until(ex, lambda k=k: len(cmds) > k, timeout=5.0), f'step {t}'
    t = 0.1
    notice.publish(step_done(t, {names.pursuer_topic(0, names.ODOM): 1}))
    spin_until(ex, lambda: False, timeout=1.0)
    assert len(cmds) == 2, 'answered a step before its odometry came'
    sent = time.monotonic()
    odom.publish(cv.odometry_from_state(state, t, 'pursuer_0/base_link'))
    assert spin_until(ex, lambda: len(cmds) == 3, timeout=5.0), 'the step was never answered'
    assert cmds[-1][0] > sent and cmds[-1][1] > 0.0  # on this odometry, following the plan
    assert pursuit.gate.steps_run == 3 and pursuit.gate.incomplete == 0
    assert pursuit.gate.waited == 1
    pursuit.destroy_node()
    probe.destroy_node()


def test_answering_odometry_a_refused_first_odometry_gets_no_answer_and_the_next_one_does(
        ros_context):
    # Off /clock, as in lockstep: every answer goes by the odometry's stamp.
    pursuit = PursuitNode(context=ros_context, namespace='pursuer_0', parameter_overrides=[
        Parameter('scenario', value='paper_open'), Parameter('answer_odometry', value=True)])
    probe, odom, plan, cmds, ex = plan_probe(ros_context, pursuit)
    bad = cv.odometry_from_state(UnicycleState(2.5, 2.5, 0.0), 1.0, 'pursuer_0/base_link')
    bad.pose.pose.position.x = math.nan
    assert spin_until(ex, lambda: odom.get_subscription_count() > 0, timeout=10.0)
    odom.publish(bad)
    assert spin_until(ex, lambda: pursuit.ports.refused.count == 1, timeout=10.0)
    assert cmds == []  # nothing to answer from
    odom.publish(cv.odometry_from_state(UnicycleState(2.5, 2.5, 0.0), 1.05,
                                        'pursuer_0/base_link'))
    assert spin_until(ex, lambda: len(cmds) == 1, timeout=10.0)
    pursuit.destroy_node()
    probe.destroy_node()
