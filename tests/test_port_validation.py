"""Every stage validates what it receives: malformed messages are dropped and counted.

Messages are handed to the ports directly (no rclpy executor): non-finite values, malformed
ids, bad covariances, floods. Each must be refused (counted in ``refused``) and change
nothing: a run with garbage injected at every step is the same run, to the last bit, as
the clean one. One node test shows a node surviving malformed messages and logging them.
"""

import dataclasses
import math
import random

from conftest import spin_until
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rcl_interfaces.msg import Log
from std_msgs.msg import Int32, Int32MultiArray

from mp_bringup.runner import run_in_process
from mp_msgs_py import conversions as cv, names
from mp_msgs_py.domain import Detection, TrackEstimate, UnicycleState
from mp_msgs_py.scenario import load_scenario
from mp_planner.ports import PlannerPorts
from mp_pursuit.ports import PursuitPorts
from mp_sim.ports import SimPorts
from mp_tracker.ports import TrackerPorts
from mp_tracker.stage import TrackerStageConfig
from mp_tracker.tracker import CONFIRMED, PARTIAL

SC = load_scenario('paper')
NAN, INF = math.nan, math.inf


def poses(t, replaced=None, orientation_w=None):
    """Return the team's poses where the scenario starts them, some ``replaced`` ({i: state})."""
    states = [UnicycleState(p.x, p.y, p.theta) for p in SC.pursuers]
    for i, s in (replaced or {}).items():
        states[i] = s
    msg = cv.poses_to_msg(t, states)
    if orientation_w is not None:
        msg.poses[-1].orientation.w = orientation_w
    return msg


def detection(t, x, y, cov=(0.0025, 0.0, 0.0, 0.0025)):
    return cv.detection_to_msg(Detection(t, 0, x, y, cov))


def track(tid=0, t=1.0, x=5.0, y=5.0, vx=0.1, vy=0.0, pc=(0.01, 0, 0, 0.01),
          vc=(0.001, 0, 0, 0.001), frame=None):
    msg = cv.track_to_msg(TrackEstimate(tid, t, x, y, vx, vy, pc, vc))
    if frame is not None:
        msg.child_frame_id = frame
    return msg


def raw_detection(t, x, y, cov):
    """Return a detection message with values detection_to_msg would not write."""
    msg = detection(t, 0.0, 0.0)
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    c = list(msg.pose.covariance)
    c[0], c[1], c[6], c[7] = cov
    msg.pose.covariance = c
    return msg


BAD_DETECTIONS = [
    raw_detection(0.1, NAN, 1.6, (0.0025, 0, 0, 0.0025)),
    raw_detection(0.1, 8.5, INF, (0.0025, 0, 0, 0.0025)),
    raw_detection(0.1, 8.5, 1.6, (NAN, 0, 0, 0.0025)),
    raw_detection(0.1, 8.5, 1.6, (0.0025, 0, 0, INF)),
    raw_detection(0.1, 8.5, 1.6, (-0.0025, 0, 0, 0.0025)),
    raw_detection(0.1, 8.5, 1.6, (0.0025, 0, 0, 0.0)),  # degenerate: one axis only
    raw_detection(0.1, 8.5, 1.6, (0.0025, 0.01, 0.01, 0.0025)),  # not positive definite
    raw_detection(0.1, 8.5, 1.6, (0.0025, 0.001, -0.001, 0.0025)),  # not symmetric
    raw_detection(0.1, 1e5, 1.6, (0.0025, 0, 0, 0.0025)),  # where no sensor can see
    raw_detection(100.0, 8.5, 1.6, (0.0025, 0, 0, 0.0025)),  # stamped far in the future
]


def test_tracker_refuses_unusable_detections_and_counts_them():
    ports = TrackerPorts(SC)
    topic = names.pursuer_topic(0, names.DETECTIONS)
    for msg in BAD_DETECTIONS:
        ports.take(topic, msg)
    assert ports.refused.count == len(BAD_DETECTIONS)
    assert ports.refused.by_topic[topic] == len(BAD_DETECTIONS)
    assert ports._inputs.detections == []
    # A covariance of zero is "none given" (the sim's with noise_sigma 0): taken.
    ports.take(topic, raw_detection(0.1, 8.5, 1.6, (0.0, 0.0, 0.0, 0.0)))
    ports.take(topic, detection(0.1, 8.5, 1.6))
    assert ports.refused.count == len(BAD_DETECTIONS) and len(ports._inputs.detections) == 2
    ports.step(0.1)  # no crash, and nothing to report of the refused ones
    assert all(math.isfinite(e.x) for e in ports.last.partial + ports.last.confirmed)


def test_a_flood_of_detections_is_capped_per_sensor_and_instant():
    """50 000 detections in 5 s on one sensor: at most max_detections per sampling instant."""
    rng = random.Random(3)
    cap = TrackerStageConfig().max_detections
    ports = TrackerPorts(SC)
    sensor = SC.pursuers[0]
    topic = names.pursuer_topic(0, names.DETECTIONS)
    period, step = 1.0 / SC.sensing.rate, SC.step
    taken_by_instant: dict[int, int] = {}
    flood = []
    for _ in range(50_000):
        k = rng.randrange(1, 51)  # the sampling instants 0.1 .. 5.0 s
        r, a = sensor.sensor_radius * math.sqrt(rng.random()), rng.uniform(0, 2 * math.pi)
        flood.append((k, sensor.x + r * math.cos(a), sensor.y + r * math.sin(a)))
    flood.sort()
    t = 0.0
    i = 0
    while t < 20.0 - 1e-9:
        t = round(t + step, 9)
        while i < len(flood) and flood[i][0] * period <= t + 1e-9:
            k, x, y = flood[i]
            ports.take(topic, detection(round(k * period, 9), x, y))
            taken_by_instant[k] = taken_by_instant.get(k, 0) + 1
            i += 1
        ports.step(t)
    assert i == 50_000
    taken = sum(min(n, cap) for n in taken_by_instant.values())
    assert ports.refused.count == 50_000 - taken
    assert taken <= cap * 50
    assert 'rate limit (max_detections)' in ports.refused.last
    tracker = ports.stage.tracker
    assert sum(len(tr.detections) for tr in tracker.tracks.values()) <= taken
    phantoms = len(tracker.by_status(PARTIAL)) + len(tracker.by_status(CONFIRMED))
    print(f'flood: {taken} of 50000 detections taken, {phantoms} partial or confirmed tracks '
          f'at t = 20 s')


def test_planner_refuses_malformed_tracks_events_and_poses():
    ports = PlannerPorts(SC)
    bad = [
        (names.TRACKS_CONFIRMED, track(frame='bogus')),
        (names.TRACKS_CONFIRMED, track(frame='track_x')),
        (names.TRACKS_CONFIRMED, track(frame='target_0')),
        (names.TRACKS_CONFIRMED, track(x=NAN)),
        (names.TRACKS_CONFIRMED, track(vx=INF)),
        (names.TRACKS_CONFIRMED, track(pc=(NAN, 0, 0, 0.01))),
        (names.TRACKS_CONFIRMED, track(pc=(-1.0, 0, 0, 0.01))),
        (names.TRACKS_CONFIRMED, track(vx=1e9)),
        (names.TRACKS_PARTIAL, track(y=-INF)),
        (names.TRACK_EVENTS, Int32MultiArray(data=[0, 1, 2])),
        (names.TRACK_EVENTS, Int32MultiArray(data=[0, -1])),
        (names.PURSUER_POSES, poses(1.0, {0: UnicycleState(NAN, 1.0, 0.0)})),
        (names.PURSUER_POSES, poses(1.0, orientation_w=NAN)),
        (names.PURSUER_POSES, cv.poses_to_msg(1.0, [UnicycleState(1.0, 1.0, 0.0)])),
        (names.pursuer_topic(1, names.CAPTURES), track(frame='target_')),
    ]
    for topic, msg in bad:
        ports.take(topic, msg)
    assert ports.refused.count == len(bad)
    assert ports._inputs.tracks == [] and ports._inputs.poses == {}
    ports.take(names.PURSUER_POSES, poses(1.0))
    box = ports.step(1.0)  # replans (the first decision) without crashing
    assert box and ports.last is not None and ports.refused.count == len(bad)


def test_pursuit_refuses_malformed_inputs():
    ports = PursuitPorts(SC, 0)
    plan = cv.path_to_msg(1.0, [(1.0, 1.0), (2.0, 2.0)])
    plan.poses[1].pose.position.x = NAN
    bad = [
        (names.TRACKS_CONFIRMED, track(frame='bogus')),
        (names.TRACKS_CONFIRMED, track(x=NAN)),
        (ports.odom_topic, cv.odometry_from_state(UnicycleState(8.0, INF, 0.0), 1.0, 'x')),
        (names.PURSUER_POSES, poses(1.0, {1: UnicycleState(4.0, 3.0, NAN)})),
        (names.PURSUER_POSES, cv.poses_to_msg(1.0, [])),
        (names.pursuer_topic(0, names.PLAN), plan),
        (names.pursuer_topic(0, names.TARGET), Int32(data=-7)),
    ]
    for topic, msg in bad:
        ports.take(topic, msg)
    assert ports.refused.count == len(bad)
    assert ports.step(1.0) == []  # still no odometry: no command, no crash


@pytest.mark.parametrize('deferred', [False, True])
def test_a_poses_message_for_another_team_size_is_refused_by_every_reader(deferred):
    # The runner's messages (Deferred: decoded once for all readers) as the nodes' are: a
    # short array is refused, by the planner and by every pursuit, with the same reason;
    # a non-finite pose in it is named first; the right team's poses are then taken.
    encode = cv.Deferred if deferred else cv.build
    states = [UnicycleState(p.x, p.y, p.theta) for p in SC.pursuers]
    short = encode(cv.poses_to_msg, 1.0, states[:-1])
    short_bad = encode(cv.poses_to_msg, 1.0, [UnicycleState(NAN, 1.0, 0.0), *states[2:]])
    good = encode(cv.poses_to_msg, 1.0, states)
    readers = [PlannerPorts(SC), *(PursuitPorts(SC, i) for i in range(len(SC.pursuers)))]
    n = len(SC.pursuers)
    for ports in readers:
        ports.take(names.PURSUER_POSES, short)
        assert ports.refused.count == 1
        assert ports.refused.last == (f'{names.PURSUER_POSES}: poses: {n - 1} entries for a '
                                      f'team of {n} pursuers')
        ports.take(names.PURSUER_POSES, short_bad)
        assert ports.refused.count == 2 and 'pose 0' in ports.refused.last
        ports.take(names.PURSUER_POSES, good)
        assert ports.refused.count == 2
    # As a PoseArray carries them: a heading through its quaternion, no twist.
    wire = [UnicycleState(s.x, s.y, cv.quaternion_to_yaw(cv.yaw_to_quaternion(s.theta)))
            for s in states]
    assert readers[0]._inputs.poses == dict(enumerate(wire))
    for i, ports in enumerate(readers[1:]):
        assert ports._inputs.others == {j: s for j, s in enumerate(wire) if j != i}


def test_sim_refuses_non_finite_commands():
    ports = SimPorts(SC)
    twist = Twist()
    twist.linear.x = NAN
    ports.take(names.pursuer_topic(0, names.CMD_VEL), twist)
    assert ports.rejected == 1 and ports._inputs.commands == {}


def _garbage(step: int) -> list:
    """Malformed messages of every kind, a different mix at each step."""
    rng = random.Random(step)
    pool = [(names.TRACKS_CONFIRMED, track(frame='bogus')),
            (names.TRACKS_CONFIRMED, track(tid=0, x=NAN)),
            (names.TRACKS_PARTIAL, track(tid=1, pc=(-1.0, 0, 0, 1.0))),
            (names.TRACK_EVENTS, Int32MultiArray(data=[0, 3, 1])),
            *((names.pursuer_topic(0, names.DETECTIONS), m) for m in BAD_DETECTIONS)]
    return rng.sample(pool, 4)


def test_garbage_at_every_step_leaves_the_run_unchanged():
    # To 30 s: a partial track, pursuer_3 sent to observe it (at 18.1 s), then to pursue.
    sc = dataclasses.replace(SC, duration=30.0)
    clean = run_in_process(sc)
    injected = {'n': 0}

    def inject(name, ports, t, wall, out):
        for topic, msg in _garbage(round(t / sc.step)):
            if any(topic == s.name for s in ports.subscriptions):
                ports.take(topic, msg)
                injected['n'] += 1

    dirty = run_in_process(sc, on_stage=inject)
    assert injected['n'] > 3000
    for i in clean.pursuers:
        assert np.array_equal(clean.pursuers[i], dirty.pursuers[i])
    moved = clean.pursuers[3][:, 1:3]
    assert np.hypot(*(moved[-1] - moved[0])) > 0.1  # the planner acted on the tracks
    assert len(clean.tracks) > 100 and np.array_equal(clean.tracks, dirty.tracks)


@pytest.mark.ros
def test_the_planner_node_survives_malformed_tracks_and_logs_them(ros_context):
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    from mp_msgs_py import qos
    from mp_planner.planner_node import PlannerNode
    planner = PlannerNode(context=ros_context)
    probe = Node('probe', context=ros_context)
    pub = probe.create_publisher(Odometry, names.TRACKS_CONFIRMED, qos.SENSOR_STREAM)
    logs = []
    probe.create_subscription(Log, '/rosout', lambda m: logs.append(m), 100)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (planner, probe):
        ex.add_node(n)
    sub = planner._io.subscriptions[names.TRACKS_CONFIRMED]
    assert spin_until(ex, lambda: sub.get_publisher_count() > 0, 10.0)
    for msg in (track(frame='bogus'), track(x=NAN), track(frame='track_')):
        pub.publish(msg)
    assert spin_until(ex, lambda: planner.ports.refused.count == 3, 10.0)
    assert spin_until(ex, lambda: any('refused' in m.msg and m.name == planner.get_name()
                                      for m in logs), 10.0)
    warning = next(m for m in logs if 'refused' in m.msg)
    assert warning.level == Log.WARN and 'refused so far' in warning.msg
    assert 'tracks/confirmed' in warning.msg
    # Still working: a well-formed track is taken after the bad ones.
    pub.publish(track(tid=4))
    assert spin_until(ex, lambda: planner.ports._inputs.tracks, 10.0)
    assert planner.ports._inputs.tracks[0][0].track_id == 4
    for n in (planner, probe):
        n.destroy_node()


def test_path_message_type_is_the_contracts():
    # The pursuit's plan topic carries nav_msgs/Path (what _garbage and the tests above send).
    assert any(t.msg_type is Path for t in PursuitPorts(SC, 0).subscriptions)
    assert any(t.msg_type is PoseWithCovarianceStamped for t in TrackerPorts(SC).subscriptions)
