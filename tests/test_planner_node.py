"""The planner node, launch-free: scripted poses and tracks in lockstep, decisions out.

The test is the sim and the tracker: it publishes the team's poses, tracks, event
counts and captures, then ``tracker/step_done``, and reads the planner's modes, targets and
plans once the planner has said it finished the step.
"""

import math

from conftest import spin_until
from geometry_msgs.msg import PoseArray
from nav_msgs.msg import Odometry, Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header, Int32, Int32MultiArray, String
from test_intercept import brute_time, V, W
from visualization_msgs.msg import MarkerArray

from mp_msgs_py import conversions as cv, names, qos
from mp_msgs_py.domain import Capture, TargetState, TrackEstimate, UnicycleState
from mp_msgs_py.lockstep import step_done
from mp_msgs_py.scenario import load_scenario
from mp_msgs_py.workspace import exit_time
from mp_planner.planner_node import PlannerNode

pytestmark = pytest.mark.ros

COV = (1e-4, 0.0, 0.0, 1e-4)
VCOV = (1e-5, 0.0, 0.0, 1e-5)


class Script:
    """Drives the planner one step at a time and keeps what it published."""

    def __init__(self, ctx, scenario: str):
        self.sc = load_scenario(scenario)
        self.n = len(self.sc.pursuers)
        self.planner = PlannerNode(context=ctx, parameter_overrides=[
            Parameter('scenario', value=scenario), Parameter('lockstep', value=True)])
        node = self.node = Node('script', context=ctx)
        self.team = node.create_publisher(PoseArray, names.PURSUER_POSES, qos.SENSOR_STREAM)
        self.captures = [node.create_publisher(Odometry, names.pursuer_topic(
            i, names.CAPTURES), qos.EVENTS) for i in range(self.n)]
        self.partial = node.create_publisher(Odometry, names.TRACKS_PARTIAL,
                                             qos.SENSOR_STREAM)
        self.confirmed = node.create_publisher(Odometry, names.TRACKS_CONFIRMED,
                                               qos.SENSOR_STREAM)
        self.events = node.create_publisher(Int32MultiArray, names.TRACK_EVENTS,
                                            qos.SENSOR_STREAM)
        self.notice = node.create_publisher(Header, names.TRACKER_STEP_DONE, qos.LOCKSTEP)
        self.mode = dict.fromkeys(range(self.n))
        self.target = dict.fromkeys(range(self.n))
        self.plan = dict.fromkeys(range(self.n))
        self.done = []
        for i in range(self.n):
            node.create_subscription(String, names.pursuer_topic(i, names.MODE),
                                     lambda m, i=i: self.mode.__setitem__(i, m.data),
                                     qos.LATCHED_STATE)
            node.create_subscription(Int32, names.pursuer_topic(i, names.TARGET),
                                     lambda m, i=i: self.target.__setitem__(i, m.data),
                                     qos.LATCHED_STATE)
            node.create_subscription(Path, names.pursuer_topic(i, names.PLAN),
                                     lambda m, i=i: self.plan.__setitem__(
                                         i, cv.path_from_msg(m)), qos.LATCHED_STATE)
        self.markers = None
        node.create_subscription(MarkerArray, names.PLAN_MARKERS,
                                 lambda m: setattr(self, 'markers', m), qos.SENSOR_STREAM)
        node.create_subscription(Header, names.PLANNER_STEP_DONE,
                                 lambda m: self.done.append(cv.time_from_msg(m.stamp)),
                                 qos.LOCKSTEP)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.planner)
        self.ex.add_node(node)
        assert spin_until(self.ex, lambda: self.notice.get_subscription_count() > 0 and
                          all(v is not None for v in self.mode.values()), timeout=10.0)

    def poses(self) -> list[UnicycleState]:
        return [UnicycleState(p.x, p.y, p.theta) for p in self.sc.pursuers]

    def step(self, t: float, partial=(), confirmed=(), events=None, captures=()) -> None:
        self.team.publish(cv.poses_to_msg(t, self.poses()))
        for tr in partial:
            self.partial.publish(cv.track_to_msg(tr))
        for tr in confirmed:
            self.confirmed.publish(cv.track_to_msg(tr))
        if events is not None:
            self.events.publish(cv.events_to_msg(events))
        for i, tid in captures:
            self.captures[i].publish(cv.capture_to_msg(Capture(t, tid, i, 0.0, 0.0),
                                                       TargetState(tid, t, 0.0, 0.0, 0.0, 0.0)))
        self.notice.publish(step_done(t))
        assert spin_until(self.ex, lambda: self.done and self.done[-1] == t, timeout=20.0)
        # The latched outputs were published before the notice; let them in.
        spin_until(self.ex, lambda: False, timeout=0.2)

    def close(self) -> None:
        self.planner.destroy_node()
        self.node.destroy_node()


def track(tid: int, t: float, x0=2.0, y0=8.0, vx=0.2, vy=0.0) -> TrackEstimate:
    """Return a target on y = 8 going east, at x0 at t = 0 (far from every sensor)."""
    return TrackEstimate(tid, t, x0 + vx * t, y0 + vy * t, vx, vy, COV, VCOV)


def shortest_interception(sc, tr: TrackEstimate, exclude=()) -> int:
    """Return the pursuer with the earliest interception, by the independent brute force."""
    horizon = exit_time(sc.boundary, tr.x, tr.y, tr.vx, tr.vy)
    times = {}
    for i, p in enumerate(sc.pursuers):
        assert (p.v_max, p.w_max) == (V, W), 'the brute force is written for these bounds'
        if i not in exclude:
            times[i] = brute_time(p.x, p.y, p.theta, tr.x, tr.y, tr.vx, tr.vy, horizon)
    best = min(times, key=times.get)
    assert math.isfinite(times[best])
    return best


def test_detect_observe_pursue_capture(ros_context):
    s = Script(ros_context, 'paper')
    try:
        s.step(0.0, events={})
        assert set(s.mode.values()) == {'detect'}
        assert set(s.target.values()) == {names.NO_TARGET}
        assert all(s.plan[i] is not None for i in range(s.n)), 'every pursuer gets a plan'

        # One event: not yet hypothesised, nobody observes.
        s.step(0.5, partial=[track(4, 0.5)], events={4: 1})
        assert set(s.mode.values()) == {'detect'}

        # The second event: exactly one sensor is sent to observe the rest of the line.
        s.step(1.0, partial=[track(4, 1.0)], events={4: 2})
        observers = [i for i, m in s.mode.items() if m == 'observe']
        assert len(observers) == 1, s.mode
        i = observers[0]
        _, waypoints = s.plan[i]
        assert waypoints, 'the observer has somewhere to go'
        end = waypoints[-1]
        now = track(4, 1.0)
        assert abs(end[1] - now.y) <= s.sc.pursuers[i].sensor_radius + 0.2, (
            'the observer ends where its disc covers the line')
        assert end[0] >= now.x - s.sc.pursuers[i].sensor_radius, 'ahead of the target'
        # The markers show the plans, the cells (observation cells apart) and the graph.
        by_ns = {m.ns: m for m in s.markers.markers}
        assert {'plans', 'cells', 'observation_cells', 'graph'} <= set(by_ns)
        assert by_ns['observation_cells'].points and by_ns['graph'].points
        ys = [p.y for p in by_ns['observation_cells'].points]
        assert min(ys) >= now.y - 2.0 and max(ys) <= now.y + 2.0, 'around the line y = 8'

        # Confirmed: the pursuer with the shortest predicted interception pursues it.
        s.step(1.5, confirmed=[track(4, 1.5)], events={4: 3})
        best = shortest_interception(s.sc, track(4, 1.5))
        assert s.mode[best] == 'pursue' and s.target[best] == 4
        assert [j for j, m in s.mode.items() if m == 'pursue'] == [best]
        assert 'observe' not in s.mode.values(), 'the track is no longer a hypothesis'

        # Captured: back to detection.
        s.step(2.0, confirmed=[track(4, 2.0)], events={4: 3}, captures=[(best, 0)])
        assert s.mode[best] == 'detect' and s.target[best] == names.NO_TARGET
        # The captured track is not pursued again while it is still being published.
        s.step(3.0, confirmed=[track(4, 3.0)], events={4: 3})
        assert 'pursue' not in s.mode.values()
    finally:
        s.close()


def test_a_lost_track_sends_its_pursuer_back_to_detection(ros_context):
    s = Script(ros_context, 'paper')
    try:
        s.step(0.0, confirmed=[track(9, 0.0)], events={9: 3})
        pursuing = [i for i, m in s.mode.items() if m == 'pursue']
        assert len(pursuing) == 1 and s.target[pursuing[0]] == 9
        # No more estimates: once older than track_timeout (1.5 s), the track is lost.
        s.step(1.0, events={9: 3})
        assert s.mode[pursuing[0]] == 'pursue', 'kept while the estimate is recent'
        s.step(2.0, events={})
        assert s.mode[pursuing[0]] == 'detect'
        assert s.target[pursuing[0]] == names.NO_TARGET
    finally:
        s.close()


def test_two_confirmed_tracks_get_two_pursuers(ros_context):
    s = Script(ros_context, 'paper')
    try:
        a, b = track(1, 0.0), track(2, 0.0, x0=8.0, y0=9.0, vx=-0.2)
        s.step(0.0, confirmed=[a, b], events={1: 3, 2: 3})
        first = shortest_interception(s.sc, a)
        second = shortest_interception(s.sc, b, exclude={first})
        assert s.target[first] == 1 and s.target[second] == 2
        assert sorted(m for m in s.mode.values() if m == 'pursue') == ['pursue'] * 2
    finally:
        s.close()
