"""The tracker node, launch-free: fed by the simulator, read back from its topics."""

import time

from conftest import spin_until
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header, Int32MultiArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.domain import Detection
from mp_msgs_py.lockstep import step_done
from mp_sim.sim_node import SimNode
from mp_tracker.tracker_node import TrackerNode

pytestmark = pytest.mark.ros


@pytest.mark.slow
def test_tracker_node_confirms_and_estimates(ros_context):
    sim = SimNode(context=ros_context, parameter_overrides=[
        # One executor serves all three nodes here: at 40x the tracker can be starved.
        Parameter('scenario', value='paper'), Parameter('real_time_factor', value=10.0),
        Parameter('marker_rate', value=0.0)])
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper'), Parameter('use_sim_time', value=True),
        Parameter('k_confirm', value=2)])
    probe = Node('probe', context=ros_context)
    got = {'partial': [], 'confirmed': []}
    for status, topic in (('partial', names.TRACKS_PARTIAL),
                          ('confirmed', names.TRACKS_CONFIRMED)):
        probe.create_subscription(Odometry, topic, lambda m, s=status: got[s].append(
            cv.track_from_msg(m)), qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim, tracker, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: sim.done, timeout=90.0)
    # With the sensors parked, each target of the default scenario crosses two discs: with
    # k = 2 both are confirmed, after being partial.
    truth = {e.target_id: e for e in sim.world.evaders}
    confirmed = {t.track_id: t for t in got['confirmed']}  # the last estimate of each
    assert len(confirmed) == 2
    assert {t.track_id for t in got['partial']} >= set(confirmed)
    for track in confirmed.values():
        target = min(truth.values(), key=lambda e: abs(e.vx - track.vx) + abs(e.vy - track.vy))
        assert (track.vx, track.vy) == pytest.approx((target.vx, target.vy), abs=0.01)
        x, y = target.at(track.stamp)
        assert (track.x, track.y) == pytest.approx((x, y), abs=0.1)
    for n in (sim, tracker, probe):
        n.destroy_node()


@pytest.mark.parametrize('settle', [0.002, 0.0])
def test_free_running_tracker_updates_as_soon_as_detections_arrive(ros_context, settle):
    # The clock stands still at t = 1 s (its tick there already served), so only an update
    # on arrival can take the detection stamped 1 s; with arrival_settle 0 it waits for the
    # timer's next tick, at t = 1.1 s.
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper'), Parameter('use_sim_time', value=True),
        Parameter('arrival_settle', value=settle)])
    probe = Node('probe', context=ros_context)
    clock = probe.create_publisher(Clock, names.CLOCK, qos.CLOCK)
    detections = probe.create_publisher(PoseWithCovarianceStamped,
                                        names.pursuer_topic(0, names.DETECTIONS),
                                        qos.SENSOR_STREAM)
    updates: list[dict] = []
    probe.create_subscription(Int32MultiArray, names.TRACK_EVENTS,
                              lambda m: updates.append(cv.events_from_msg(m)),
                              qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (tracker, probe):
        ex.add_node(n)

    def tick(t: float) -> None:
        clock.publish(Clock(clock=cv.time_to_msg(t)))

    assert spin_until(ex, lambda: detections.get_subscription_count() == 1 and
                      clock.get_subscription_count() >= 1, timeout=10.0)
    tick(1.0)
    assert spin_until(ex, lambda: tracker.get_clock().now().nanoseconds == 10 ** 9, 10.0)
    spin_until(ex, lambda: False, timeout=0.3)  # the timer's tick at 1 s, if any
    before = len(updates)
    # In sensor 0's disc (at 7.154, 4.253).
    detections.publish(cv.detection_to_msg(Detection(1.0, 0, 7.654, 4.253,
                                                     (1e-4, 0.0, 0.0, 1e-4))))
    took = spin_until(ex, lambda: len(updates) > before, timeout=1.0)
    assert took == (settle > 0.0)
    if not took:
        tick(1.1)
        assert spin_until(ex, lambda: len(updates) > before, timeout=5.0)
    tracker.destroy_node()
    probe.destroy_node()


def _notice_rig(ros_context):
    """Return a free-running tracker (arrival_settle 1 s, its longest) and a probe feeding it."""
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper'), Parameter('use_sim_time', value=True),
        Parameter('arrival_settle', value=1.0)])
    probe = Node('probe', context=ros_context)
    clock = probe.create_publisher(Clock, names.CLOCK, qos.CLOCK)
    detections = [probe.create_publisher(PoseWithCovarianceStamped,
                                         names.pursuer_topic(i, names.DETECTIONS),
                                         qos.SENSOR_STREAM) for i in (0, 1)]
    notices = probe.create_publisher(Header, names.SIM_STEP_DONE, qos.LOCKSTEP)
    updates: list[float] = []
    probe.create_subscription(Int32MultiArray, names.TRACK_EVENTS,
                              lambda m: updates.append(time.monotonic()), qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (tracker, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: all(p.get_subscription_count() == 1 for p in
                                      (*detections, notices)) and
                      clock.get_subscription_count() >= 1, timeout=10.0)
    clock.publish(Clock(clock=cv.time_to_msg(1.0)))
    assert spin_until(ex, lambda: tracker.get_clock().now().nanoseconds == 10 ** 9, 10.0)
    spin_until(ex, lambda: False, timeout=0.3)  # the timer's tick at 1 s, if any

    def detect(sensor: int, t: float) -> None:
        # In sensor 0's disc (at 7.154, 4.253) or in sensor 1's (at 6.692, 0.790).
        x, y = ((7.654, 4.253), (6.692, 1.290))[sensor]
        detections[sensor].publish(cv.detection_to_msg(Detection(t, sensor, x, y,
                                                                 (1e-4, 0.0, 0.0, 1e-4))))

    def notice(t: float, counts: dict[int, int]) -> None:
        notices.publish(step_done(t, {**{names.pursuer_topic(i, names.DETECTIONS): n
                                         for i, n in counts.items()},
                                      names.PURSUER_POSES: 1}))
    return tracker, probe, ex, updates, detect, notice


def test_free_running_tracker_updates_once_the_sims_notice_lists_all_detections(ros_context):
    # An update within the settle (1 s) comes from the notice. The notice of t = 1 s lists
    # two detections; with one of them taken the tracker waits, and it updates on both as
    # soon as the second comes.
    tracker, probe, ex, updates, detect, notice = _notice_rig(ros_context)
    before = len(updates)
    start = time.monotonic()
    detect(0, 1.0)
    notice(1.0, {0: 1, 1: 1})
    assert not spin_until(ex, lambda: len(updates) > before, timeout=0.2)
    detect(1, 1.0)
    assert spin_until(ex, lambda: len(updates) > before, timeout=0.6)
    assert updates[before] - start < 1.0  # before the settle timer (1 s after the first)
    assert tracker.ports.newest_pending is None  # both taken in that update
    tracker.destroy_node()
    probe.destroy_node()


def test_free_running_tracker_waits_for_no_detection_of_a_step_it_updated_on(ros_context):
    # The settle runs out before the notice of t = 1 s comes: that late notice lists what
    # was in the update already, so the next instant's update waits for nothing more than
    # its own notice lists.
    tracker, probe, ex, updates, detect, notice = _notice_rig(ros_context)
    before = len(updates)
    detect(0, 1.0)
    assert spin_until(ex, lambda: len(updates) > before, timeout=5.0)  # the settle's
    notice(1.0, {0: 1})
    spin_until(ex, lambda: False, timeout=0.1)
    start = time.monotonic()
    detect(0, 1.1)
    notice(1.1, {0: 1})
    assert spin_until(ex, lambda: len(updates) > before + 1, timeout=0.6)
    assert updates[before + 1] - start < 1.0  # the notice's, not the settle's
    tracker.destroy_node()
    probe.destroy_node()


def test_free_running_tracker_keeps_the_lists_of_steps_still_to_come(ros_context):
    # Notices running ahead of their detections (a relay's delay, another host): the update
    # of t = 1 s keeps what the notice of t = 1.1 s lists, so the next one waits for both
    # of its detections, not only the first.
    tracker, probe, ex, updates, detect, notice = _notice_rig(ros_context)
    before = len(updates)
    notice(1.0, {0: 1})
    notice(1.1, {0: 1, 1: 1})
    spin_until(ex, lambda: False, timeout=0.1)
    start = time.monotonic()
    detect(0, 1.0)
    assert spin_until(ex, lambda: len(updates) > before, timeout=0.6)  # step 1.0 is whole
    assert updates[before] - start < 1.0
    detect(0, 1.1)
    assert not spin_until(ex, lambda: len(updates) > before + 1, timeout=0.2)
    detect(1, 1.1)
    assert spin_until(ex, lambda: len(updates) > before + 1, timeout=0.5)
    assert updates[before + 1] - start < 1.0
    assert tracker.ports.newest_pending is None
    tracker.destroy_node()
    probe.destroy_node()
