"""The tracker node, launch-free: fed by the simulator, read back from its topics."""

from conftest import spin_until
from nav_msgs.msg import Odometry
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from mp_msgs_py import conversions as cv, names, qos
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
