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
        Parameter('scenario', value='paper'), Parameter('real_time_factor', value=40.0),
        Parameter('marker_rate', value=0.0)])
    tracker = TrackerNode(context=ros_context, parameter_overrides=[
        Parameter('scenario', value='paper'), Parameter('use_sim_time', value=True)])
    probe = Node('probe', context=ros_context)
    got = {'partial': [], 'confirmed': []}
    for status, topic in (('partial', names.TRACKS_PARTIAL),
                          ('confirmed', names.TRACKS_CONFIRMED)):
        probe.create_subscription(Odometry, topic, lambda m, s=status: got[s].append(
            cv.track_from_msg(m)), qos.SENSOR_STREAM)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim, tracker, probe):
        ex.add_node(n)
    assert spin_until(ex, lambda: sim.done, timeout=60.0)
    # Target 1 crosses three discs (k = 3), target 0 two: one confirmed, one partial.
    truth = {e.target_id: e for e in sim.world.evaders}
    confirmed_ids = {t.track_id for t in got['confirmed']}
    assert len(confirmed_ids) == 1
    last = list(got['confirmed'])[-1]
    assert (last.vx, last.vy) == pytest.approx((truth[1].vx, truth[1].vy), abs=0.01)
    x, y = truth[1].position(last.stamp)
    assert (last.x, last.y) == pytest.approx((x, y), abs=0.1)
    partial_ids = {t.track_id for t in got['partial']} - confirmed_ids
    assert partial_ids, 'target 0 (two passes) should be a partial track'
    early = [t for t in got['partial'] if t.track_id in partial_ids][-1]
    assert (early.vx, early.vy) == pytest.approx((truth[0].vx, truth[0].vy), abs=0.01)
    for n in (sim, tracker, probe):
        n.destroy_node()
