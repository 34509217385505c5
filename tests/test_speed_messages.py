"""The message path's and the helpers' fast paths (issue 15) against the plain computations."""

from dataclasses import astuple
import math
import struct

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString
from shapely.prepared import prep

from mp_msgs_py import conversions as cv, names, validation
from mp_msgs_py.domain import Detection, UnicycleState
from mp_msgs_py.hypothesis import boundary_edges, inside, time_in_s
from mp_msgs_py.kinematics import saturate
from mp_msgs_py.ports import Outbox
from mp_msgs_py.scenario import load_scenario
from mp_msgs_py.workspace import free_space
from mp_planner.patrol import Patrol
from mp_planner.stations import Stations
from mp_tracker.events import counted, events
from mp_tracker.track import Track, TrackModel


def _bits(values) -> list[bytes]:
    return [struct.pack('<d', float(v)) for v in np.ravel(values)]


edge_values = st.sampled_from([0.0, -0.0, 1.0, -1.0, 0.5, -0.5, 2.0, -2.0, 1e-300, 5e-324,
                               -5e-324, 1e300, -1e300, math.inf, -math.inf])
values = st.one_of(st.floats(-10.0, 10.0), edge_values)
bounds = st.one_of(st.floats(0.0, 5.0), st.sampled_from([0.0, -0.0, 1.0, 0.5, 2.0]))


@settings(max_examples=300)
@given(st.integers(1, 25).flatmap(lambda n: st.tuples(
    *(st.lists(s, min_size=n, max_size=n) for s in (values, values, bounds, bounds)))))
def test_saturate_of_arrays_is_np_clip_bit_for_bit(case):
    # The sim's arrays take the method: the very values (and signs of zero) of np.clip.
    v, w, v_max, w_max = (np.array(c, dtype=float) for c in case)
    got = saturate(v, w, v_max, w_max)
    want = np.clip(v, -v_max, v_max), np.clip(w, -w_max, w_max)
    for g, e in zip(got, want):
        assert type(g) is np.ndarray and g.dtype == e.dtype
        assert _bits(g) == _bits(e)


@pytest.mark.parametrize('v,w,v_max,w_max', [(0.3, -2.0, 0.5, 1.0), (-0.0, 0.0, 0.0, 1.0),
                                             (5.0, 5.0, 1.0, 1.0)])
def test_saturate_of_scalars_is_unchanged(v, w, v_max, w_max):
    got = saturate(v, w, v_max, w_max)
    assert _bits(got) == _bits((np.clip(v, -v_max, v_max), np.clip(w, -w_max, w_max)))


square = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
slanted = ((0.0, 0.0), (7.3, 1.1), (9.0, 8.2), (1.4, 6.6))
near = st.floats(-1.0, 11.0) | st.sampled_from([0.0, 10.0, -1e-10, 10.0 + 1e-10, -2e-9])


@settings(max_examples=300)
@given(st.sampled_from([square, slanted]), near, near)
def test_inside_is_time_in_s_inside_test(boundary, x, y):
    assert inside(boundary_edges(boundary), x, y) == (
        time_in_s(boundary, x, y, 0.1, 0.2) is not None)


@pytest.mark.parametrize('x,y', [(0.0, 5.0), (10.0, 10.0), (5.0, -1e-10), (5.0, -1e-8),
                                 (math.nan, 1.0)])
def test_inside_keeps_the_edges(x, y):
    assert inside(boundary_edges(square), x, y) == (
        time_in_s(square, x, y, 1.0, 0.0) is not None)


@settings(max_examples=100)
@given(st.lists(st.tuples(st.integers(0, 2), st.floats(0.0, 20.0)), min_size=1,
                max_size=30), st.integers(1, 4))
def test_counted_events_are_kept_until_the_next_detection(dets, min_detections):
    model = TrackModel(sigma=0.1, v_max=1.0, event_gap=1.0, min_detections=min_detections)
    track = Track(0, model)
    for k, (sensor, t) in enumerate(dets):
        track.add(Detection(t, sensor, float(k), 0.0, (0.01, 0.0, 0.0, 0.01)))
        want = counted(events([d.sensor for d in track.detections],
                              [d.stamp for d in track.detections], 1.0), min_detections)
        assert track.counted_events() == want
        assert track.counted_events() is track.counted_events()
        assert track.event_count() == len(want)


def test_a_read_without_extra_is_the_read_through_the_method():
    state = UnicycleState(1.5, -2.0, 3.0, 0.25, -0.75)
    deferred = cv.Deferred(cv.odometry_from_state, state, 4.05, 'pursuer_1/base_link')
    first = cv.read(deferred, cv.checked_odometry)
    assert cv.read(deferred, cv.checked_odometry) is first
    assert deferred.read(cv.checked_odometry) is first
    stamp, real = cv.checked_odometry(cv.odometry_from_state(state, 4.05,
                                                             'pursuer_1/base_link'))
    assert _bits([first[0], *astuple(first[1])]) == _bits([stamp, *astuple(real)])
    # A reading with extra arguments is kept apart from one without.
    det = Detection(4.05, 2, 1.0, 2.0, (0.01, 0.0, 0.0, 0.01))
    d = cv.Deferred(cv.detection_to_msg, det)
    assert cv.read(d, cv.detection_from_msg, 2).sensor == 2
    assert cv.read(d, cv.detection_from_msg, 3).sensor == 3
    assert deferred._msg is None and d._msg is None
    # A decoder may return None: kept as read, not read again.
    calls = []
    cv.read(deferred, lambda m: calls.append(m))
    assert len(calls) == 1


def test_latest_keeps_the_newest_and_refuses_older():
    latest = validation.Latest(horizon=10.0)
    latest.check('a', 'odometry', 1.0)
    latest.check('b', 'odometry', 3.0)
    latest.check('a', 'odometry', 2.0)
    assert latest._newest == 3.0
    with pytest.raises(validation.MessageError):
        latest.check('a', 'odometry', 1.5)
    latest.check('a', 'odometry', 2.0)
    with pytest.raises(validation.MessageError):
        latest.check('a', 'plan', 2.0, strict=True)
    for k in range(100):  # the old are forgotten past the horizon
        latest.check(k, 'track', 100.0 + k)
    assert 'a' not in latest._stamps and 'b' not in latest._stamps


@pytest.fixture(scope='module')
def maps():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, 0.15)
    return free, Patrol(free), Stations(sc.boundary, free)


@settings(max_examples=200, deadline=None)
@given(st.tuples(st.floats(-0.5, 10.5), st.floats(-0.5, 10.5), st.floats(-0.5, 10.5),
                 st.floats(-0.5, 10.5)))
def test_the_straight_leg_test_is_the_prepared_covers(maps, seg):
    # Patrol's and Stations' test (shapely.covers on the prepared geometry) against the
    # prepared-geometry LineString test they replace.
    free, patrol, stations = maps
    start, goal = np.array(seg[:2]), (seg[2], seg[3])
    plain = prep(free).covers(LineString([tuple(start), goal]))
    assert bool(shapely.covers(free, shapely.linestrings([tuple(start), goal]))) == plain
    if plain:  # the straight leg, not a detour
        assert patrol._route(start, goal) == [goal]
        if math.dist(seg[:2], goal) >= 1e-6:
            assert stations._route(0, start, goal, 1.0).waypoints == (goal,)


def test_the_bus_records_absolute_names_and_delivers_in_order():
    from mp_bringup.runner import Bus

    class Reader:
        def __init__(self, names):
            self.subscriptions = [type('T', (), {'name': n})() for n in names]
            self.got = []

        def take(self, topic, msg):
            self.got.append((topic, msg))
    a, b = Reader(['x/odom', '/clock']), Reader(['x/odom'])
    bus = Bus([a, b])
    box: Outbox = [('x/odom', 1), ('/clock', 2), ('y', 3), ('x/odom', 4)]
    bus.publish(0.5, box)
    assert bus.wire == [('/x/odom', 500_000_000, 1), ('/clock', 500_000_000, 2),
                        ('/y', 500_000_000, 3), ('/x/odom', 500_000_000, 4)]
    assert a.got == [('x/odom', 1), ('/clock', 2), ('x/odom', 4)]
    assert b.got == [('x/odom', 1), ('x/odom', 4)]


def test_the_tracker_ports_keep_the_earliest_instant_counted():
    # The rate limit's counts are pruned past the window as when the earliest was looked
    # for at every step: the kept earliest is the counts' earliest after every step.
    from mp_tracker.ports import TrackerPorts, WINDOW
    sc = load_scenario('paper')
    ports = TrackerPorts(sc)
    p = sc.pursuers[1]
    topic = names.pursuer_topic(1, names.DETECTIONS)
    rate, t = sc.sensing.rate, 0.0
    while t < 3 * WINDOW:
        t = round(t + sc.step, 9)
        for lag in (0.0, 0.3, 4.0):  # late ones too, within the window
            stamp = max(0.0, round(math.floor((t - lag) * rate) / rate, 9))
            ports.take(topic, cv.detection_to_msg(
                Detection(stamp, 1, p.x + 0.1, p.y, (0.01, 0.0, 0.0, 0.01))))
        ports.step(t)
        keys = [k for _, k in ports._per_instant]
        assert ports._first_instant == min(keys, default=math.inf)
        assert min(keys) >= math.floor((t - WINDOW) * rate)


def test_a_run_restores_the_collector_thresholds():
    import dataclasses
    import gc

    from mp_bringup.runner import GC_THRESHOLD, run_in_process
    sc = dataclasses.replace(load_scenario('paper'), duration=0.2)
    before = gc.get_threshold()
    seen = []
    run_in_process(sc, on_step=lambda t: seen.append(gc.get_threshold()))
    assert seen[0][0] >= GC_THRESHOLD and gc.get_threshold() == before

    def fail(t):
        raise RuntimeError('stop')
    with pytest.raises(RuntimeError):
        run_in_process(sc, on_step=fail)
    assert gc.get_threshold() == before


def test_concurrent_runs_restore_the_thresholds_when_the_last_ends():
    # Two runs in threads (a Dask worker's) that overlap, the first ending first: the
    # second keeps the raised threshold after the first ends, and the thresholds are the
    # caller's again once both have. (When each run restored what it had found, the first
    # restored 700 under the second, and the second then restored the raised one.)
    import dataclasses
    import gc
    import threading

    from mp_bringup.runner import GC_THRESHOLD, run_in_process
    sc = dataclasses.replace(load_scenario('paper'), duration=0.3)
    before = gc.get_threshold()
    first_started, second_started, first_done = (threading.Event() for _ in range(3))
    seen, errors = [], []

    def first_step(t):
        if not first_started.is_set():
            first_started.set()
            assert second_started.wait(60.0), 'the second run did not start'

    def second_step(t):
        if not second_started.is_set():
            second_started.set()
            assert first_done.wait(60.0), 'the first run did not end'
            seen.append(gc.get_threshold())

    def run(on_step, done=None):
        try:
            run_in_process(sc, on_step=on_step)
        except BaseException as exc:  # (reported below: a thread's error is not raised)
            errors.append(exc)
        finally:
            if done is not None:
                done.set()
    first = threading.Thread(target=run, args=(first_step, first_done))
    second = threading.Thread(target=run, args=(second_step,))
    first.start()
    assert first_started.wait(60.0)
    second.start()
    first.join(60.0)
    second.join(60.0)
    assert not first.is_alive() and not second.is_alive() and not errors
    assert seen and seen[0][0] >= GC_THRESHOLD
    assert gc.get_threshold() == before


@pytest.mark.parametrize('name', ['paper', 'paper_open'])
def test_a_run_makes_no_reference_cycles(name):
    # Why a run may leave the collector idle (runner.GC_THRESHOLD): with it off, a run
    # leaves nothing unreachable that only a collection would free.
    import dataclasses
    import gc

    from mp_bringup.runner import run_in_process
    sc = dataclasses.replace(load_scenario(name), duration=30.0)
    run_in_process(dataclasses.replace(sc, duration=1.0))  # imports and caches first
    gc.collect()
    enabled = gc.isenabled()
    gc.disable()
    try:
        run = run_in_process(sc)
        found = gc.collect()
    finally:
        if enabled:
            gc.enable()
    assert len(run.detections) and len(run.tracks)  # a run that sensed and tracked
    assert found == 0
