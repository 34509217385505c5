"""Track-before-detect against the simulator's truth labels (no rclpy)."""

import dataclasses
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.scenario import load_scenario, ScriptedTarget, Sensing
from mp_sim.world import World
from mp_tracker.tracker import CONFIRMED, PARTIAL, Tracker, TrackerConfig

SIGMA = 0.05


def run(scenario, config=None, until=None):
    """Step the world with parked pursuers; feed the tracker; return it, the world, labels."""
    world = World(scenario)
    tracker = Tracker(config or TrackerConfig(k_confirm=scenario.k_confirm, v_max=0.3,
                                              sigma=SIGMA), scenario.boundary)
    labels, statuses = {}, []
    n = len(scenario.pursuers)
    while not world.finished and (until is None or world.t < until):
        ev = world.step([0.0] * n, [0.0] * n)
        if ev.sampled:
            for d in ev.detections:
                labels[id(d.detection)] = d.truth
            tracker.process([d.detection for d in ev.detections])
            tracker.prune(ev.t)
            statuses.append((ev.t, {t.track_id: tracker.status(t)
                                    for t in tracker.tracks.values()}))
    return tracker, world, labels, statuses


def scenario_with(targets, pursuers=None, clutter=0.0, p_detect=1.0, seed=1, duration=120.0,
                  k=3):
    sc = load_scenario('paper_open')
    return dataclasses.replace(
        sc, targets=dataclasses.replace(sc.targets, scripted=tuple(targets)),
        pursuers=sc.pursuers if pursuers is None else tuple(pursuers),
        sensing=Sensing(10.0, SIGMA, p_detect, clutter), seed=seed, duration=duration,
        k_confirm=k)


def purity(track, labels):
    truth = [labels[id(d)] for d in track.detections]
    best = max(set(truth), key=truth.count)
    return best, truth.count(best) / len(truth)


@pytest.mark.parametrize('sensors', [2, 3, 4, 5])
def test_single_target_one_track_line_converges(sensors):
    sc = load_scenario('paper_open')
    # Sensors placed on the target's line y = 5 (+/- 0.3 m), spread along it.
    xs = np.linspace(1.5, 8.5, sensors)
    pursuers = [dataclasses.replace(sc.pursuers[i % 5], x=float(x), y=5.0 + 0.3 * (-1) ** i,
                                    sensor_radius=1.0) for i, x in enumerate(xs)]
    target = ScriptedTarget(1.0, 0.0, 5.0, 0.0, 0.2)
    tracker, world, labels, _ = run(scenario_with([target], pursuers, k=sensors),
                                    until=45.0)
    real = [t for t in tracker.tracks.values() if len(t.detections) >= 3] + \
        [t for t in tracker.deleted if len(t.detections) >= 3]
    assert len(real) == 1, [len(t.detections) for t in real]
    track = real[0]
    assert purity(track, labels) == (0, 1.0)
    assert track.event_count() == sensors
    assert tracker.status(track) == CONFIRMED
    # The fit against the truth, within its own uncertainty (chi-square, 2 dof, 99.9 %).
    pc, v, tc, var_p, var_v = track.fit()
    true_p = np.array([0.2 * (tc - 1.0), 5.0])
    assert np.sum((pc - true_p) ** 2) / var_p < 13.8
    assert np.sum((v - [0.2, 0.0]) ** 2) / var_v < 13.8
    assert abs(v[0] - 0.2) < 0.01


def test_events_per_pass_and_confirmation_at_exactly_k():
    sc = load_scenario('paper_open')
    # 0.5 m off the line: no pursuer gets within the capture threshold of the target.
    pursuers = [dataclasses.replace(sc.pursuers[0], x=x, y=5.5, sensor_radius=1.0)
                for x in (2.0, 5.0, 8.0)]
    tracker, world, labels, statuses = run(scenario_with(
        [ScriptedTarget(0.0, 0.0, 5.0, 0.0, 0.25)], pursuers, k=3), until=45.0)
    track = next(t for t in [*tracker.tracks.values(), *tracker.deleted]
                 if len(t.detections) > 10)
    events = track.events()
    assert [e[0] for e in events] == [0, 1, 2]  # one event per disc, not per sample
    assert all(e[3] > 50 for e in events)
    # Confirmed at the k-th event's min_detections-th detection, not before.
    k_th = tracker.config.min_detections - 1
    third = sorted(d.stamp for d in track.detections if d.sensor == 2)[k_th]
    assert tracker.confirmed_at[track.track_id] == pytest.approx(third)
    seen = [s.get(track.track_id) for _, s in statuses]
    first_confirmed = seen.index(CONFIRMED)
    assert PARTIAL in seen[:first_confirmed]
    assert statuses[first_confirmed][0] == pytest.approx(third)


def test_two_crossing_targets_stay_two_tracks():
    sc = load_scenario('paper_open')
    pursuers = [dataclasses.replace(sc.pursuers[0], x=5.0, y=5.0, sensor_radius=1.5),
                dataclasses.replace(sc.pursuers[1], x=2.0, y=2.0, sensor_radius=1.0),
                dataclasses.replace(sc.pursuers[2], x=8.0, y=2.0, sensor_radius=1.0)]
    # Both cross the centre disc at about the same time, on crossing lines.
    a = ScriptedTarget(0.0, 0.0, 0.0, math.pi / 4, 0.2)
    b = ScriptedTarget(0.0, 10.0, 0.0, 3 * math.pi / 4, 0.2)
    tracker, world, labels, _ = run(scenario_with([a, b], pursuers, k=2), until=60.0)
    real = [t for t in [*tracker.tracks.values(), *tracker.deleted] if len(t.detections) >= 3]
    owners = sorted(purity(t, labels) for t in real)
    assert [o[0] for o in owners] == [0, 1]
    assert all(p > 0.97 for _, p in owners)
    ids = {purity(t, labels)[0]: t.track_id for t in real}
    assert ids[0] != ids[1]


@pytest.mark.slow
def test_clutter_forms_no_confirmed_track():
    false_confirmed, false_partial, hours = 0, 0, 0.0
    for seed in range(10):
        sc = scenario_with([], clutter=2.0, seed=seed, duration=120.0, k=2)
        tracker, world, labels, _ = run(sc)
        everything = [*tracker.tracks.values(), *tracker.deleted]
        false_confirmed += len(tracker.confirmed_at)
        false_partial += sum(1 for t in everything if t.event_count() > 0)
        hours += sc.duration / 3600.0
    # 2 false alarms per second per sensor, five sensors, 20 minutes: no confirmed track.
    assert false_confirmed == 0
    assert false_partial / hours < 30  # measured, for the record: see the benchmark


def test_a_target_that_leaves_is_deleted():
    sc = load_scenario('paper_open')
    pursuers = [dataclasses.replace(sc.pursuers[0], x=8.5, y=5.0, sensor_radius=1.0)]
    target = ScriptedTarget(0.0, 6.0, 0.0, math.pi / 2 - 0.5, 0.25)
    tracker, world, labels, _ = run(scenario_with([target], pursuers, k=1), until=60.0)
    exit_t = world.evaders[0].t_exit
    assert not tracker.tracks, 'the track outlived its target'
    gone = [t for t in tracker.deleted if len(t.detections) > 10]
    assert len(gone) == 1 and gone[0].last_time < exit_t


def test_out_of_order_and_duplicate_detections():
    sc = scenario_with([ScriptedTarget(0.0, 0.0, 5.6, 0.0, 0.25)], k=2)
    world = World(sc)
    dets = []
    while world.t < 40.0:
        dets += [d.detection for d in world.step([0] * 5, [0] * 5).detections]
    ordered = Tracker(TrackerConfig(k_confirm=2, v_max=0.3, sigma=0.05), sc.boundary)
    ordered.process(dets)
    rng = np.random.default_rng(0)
    shuffled = Tracker(TrackerConfig(k_confirm=2, v_max=0.3, sigma=0.05), sc.boundary)
    batch = list(dets) + list(dets[::7])  # duplicates
    rng.shuffle(batch)
    for i in range(0, len(batch), 40):  # late detections arrive in later calls
        shuffled.process(batch[i:i + 40])
    big = [max(tr.tracks.values(), key=lambda t: len(t.detections)) for tr in
           (ordered, shuffled)]
    assert len(big[0].detections) == len(big[1].detections) == len(dets)
    # A straight line crosses each disc once: one event per sensor that saw it.
    assert big[0].event_count() == big[1].event_count() == len({d.sensor for d in dets})
    assert np.allclose(big[0].fit()[1], big[1].fit()[1])


@given(st.floats(0.0, 2 * math.pi), st.floats(0.0, 40.0), st.floats(0.08, 0.3),
       st.integers(0, 1000))
@settings(max_examples=15, deadline=None)
def test_random_tracks_never_split_into_two_confirmed(s, t_enter, speed, seed):
    from mp_msgs_py.workspace import perimeter_points
    sc = load_scenario('paper_open')
    boundary = np.asarray(sc.boundary)
    p, inward = perimeter_points(boundary, s * 40.0 / (2 * math.pi))
    x, y, inward = float(p[0]), float(p[1]), float(inward)
    heading = inward + (seed % 100 - 50) / 50.0 * 1.2
    tracker, world, labels, _ = run(scenario_with(
        [ScriptedTarget(t_enter, x, y, heading, speed)], seed=seed, k=2), until=100.0)
    everything = [*tracker.tracks.values(), *tracker.deleted]
    confirmed = [t for t in everything if t.track_id in tracker.confirmed_at]
    assert len(confirmed) <= 1
    for t in everything:
        if len(t.detections) >= 3:
            assert purity(t, labels)[1] == 1.0
