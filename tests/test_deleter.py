"""The deleter: phantoms die within their allowance, real tracks survive their gaps."""

import dataclasses
import math

import numpy as np
import pytest

from mp_msgs_py.domain import Detection
from mp_msgs_py.scenario import load_scenario, RandomTargets, ScriptedTarget, Sensing
from mp_sim.sensing import CLUTTER
from mp_sim.world import World
from mp_tracker.deleter import Deleter
from mp_tracker.track import Track, TrackModel
from mp_tracker.tracker import Tracker, TrackerConfig

SIGMA = 0.05
COV = (SIGMA ** 2, 0.0, 0.0, SIGMA ** 2)
SQUARE = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
CONFIG = TrackerConfig(k_confirm=3, v_max=0.3, sigma=SIGMA)
MODEL = TrackModel(SIGMA, 0.3, CONFIG.event_gap, CONFIG.min_detections)
DELETER = Deleter(SQUARE, CONFIG.min_detections, CONFIG.event_gap, CONFIG.tentative_timeout,
                  CONFIG.exit_margin, CONFIG.support_base, CONFIG.support_per_detection,
                  CONFIG.support_max)
UPDATE = 0.1  # s between the tracker's updates (its default rate)


def track_of(stamps, x=5.0, y=5.0, sensor=0):
    """Return a track of detections at one place (a phantom's line stays inside S)."""
    track = Track(0, MODEL)
    rng = np.random.default_rng(len(stamps))
    for t in stamps:
        dx, dy = rng.normal(0.0, SIGMA, 2)
        track.add(Detection(round(float(t), 6), sensor, x + dx, y + dy, COV))
    return track


def deleted_at(deleter, track, start, until=400.0):
    """Return the first update time at which the deleter deletes the track."""
    for now in np.arange(start, until, UPDATE):
        if deleter.check_for_deletion(track, float(now)):
            return float(now)
    return math.inf


@pytest.mark.parametrize('n', [5, 8, 21, 60])
def test_a_clutter_track_dies_at_its_allowance(n):
    # One counted event of n samples at 10 Hz, then lone detections (absorbed clutter)
    # 3 s apart: they support nothing, the track dies at the stated time.
    event = 10.0 + 0.1 * np.arange(n)
    support = event[-1]
    allowance = min(CONFIG.support_base + CONFIG.support_per_detection * n,
                    CONFIG.support_max)
    lone = np.arange(support + 3.0, support + allowance - 1.5, 3.0)
    track = track_of([*event, *lone])
    assert track.event_count() == 1 and DELETER.allowance(track) == allowance
    assert deleted_at(DELETER, track, support) == pytest.approx(support + allowance,
                                                                abs=UPDATE + 1e-9)


def test_a_fresh_detection_delays_the_deletion_by_at_most_event_gap():
    event = 10.0 + 0.1 * np.arange(5)
    allowance = CONFIG.support_base + CONFIG.support_per_detection * 5
    late = event[-1] + allowance - 0.3  # a new pass may be starting
    track = track_of([*event, late])
    assert deleted_at(DELETER, track, event[-1]) == pytest.approx(late + CONFIG.event_gap,
                                                                  abs=UPDATE + 1e-9)


def test_the_allowance_grows_with_the_evidence_up_to_its_cap():
    many = track_of(10.0 + 0.1 * np.arange(400))
    assert DELETER.allowance(many) == CONFIG.support_max
    few = track_of(10.0 + 0.1 * np.arange(5))
    assert DELETER.allowance(few) == CONFIG.support_base + 5 * CONFIG.support_per_detection
    # Lone detections are no evidence.
    padded = track_of([*(10.0 + 0.1 * np.arange(5)), 20.0, 25.0, 30.0])
    assert DELETER.allowance(padded) == DELETER.allowance(few)


@pytest.mark.parametrize('stamps', [[10.0, 10.1], [10.0, 11.5, 13.0, 14.5, 16.0, 17.5]])
def test_a_track_without_an_event_dies_when_idle(stamps):
    # Fewer than min_detections, or as many but never min_detections in a run.
    track = track_of(stamps)
    assert track.event_count() == 0
    assert deleted_at(DELETER, track, stamps[-1]) == pytest.approx(
        stamps[-1] + CONFIG.tentative_timeout, abs=UPDATE + 1e-9)


def run_tracker(sc, config):
    """Step a world with parked sensors; return the tracker, labels and deletion times."""
    world = World(sc)
    tracker = Tracker(config, sc.boundary)
    owner, died = {}, {}
    n = len(sc.pursuers)
    while not world.finished:
        ev = world.step([0.0] * n, [0.0] * n)
        if ev.sampled:
            for d in ev.detections:
                owner[id(d.detection)] = d.truth
            tracker.process([d.detection for d in ev.detections])
            for gone in tracker.prune(ev.t):
                died[gone.track_id] = ev.t
    return tracker, owner, died, world


@pytest.mark.parametrize('seed', [0, 1])
def test_on_random_clutter_every_phantom_dies_within_the_stated_time(seed):
    # Dense clutter (5 false alarms per second per sensor) so that phantoms form events.
    clutter = 5.0
    sc = load_scenario('paper')
    sc = dataclasses.replace(sc, seed=seed, duration=60.0, targets=dataclasses.replace(
        sc.targets, scripted=()), sensing=Sensing(10.0, SIGMA, 1.0, clutter))
    config = TrackerConfig.for_scenario(sc)
    tracker, owner, died, world = run_tracker(sc, config)
    phantoms = [t for t in [*tracker.tracks.values(), *tracker.deleted] if t.counted_events()]
    assert phantoms, 'no clutter track formed an event: the test would prove nothing'
    for t in phantoms:
        assert all(owner[id(d)] == CLUTTER for d in t.detections)
        gone = died.get(t.track_id, world.t)
        # Dead at its allowance after its support, or event_gap after its last detection.
        stated = max(tracker.deleter.support(t) + tracker.deleter.allowance(t),
                     t.last_time + config.event_gap)
        assert gone <= stated + UPDATE + 1e-9
        assert tracker.deleter.allowance(t) <= config.support_base + \
            config.support_per_detection * 25  # clutter lines up a few times, not dozens


@pytest.mark.parametrize('offset, speed', [(0.4, 0.05), (0.4, 0.3), (0.8, 0.1), (0.8, 0.3)])
def test_a_real_track_survives_the_gap_between_two_discs(offset, speed):
    # Discs of radius 1 at x = 2 and x = 8 (centres 6 m apart), the target along
    # y = 5 + offset (clear of the parked platforms, which would capture it): on a 1.8 m or
    # a 1.2 m chord, slow or fast.
    sc = load_scenario('paper_open')
    pursuers = [dataclasses.replace(sc.pursuers[i], x=x, y=5.0, sensor_radius=1.0)
                for i, x in enumerate((2.0, 8.0))]
    sc = dataclasses.replace(sc, pursuers=tuple(pursuers), k_confirm=2,
                             duration=min(10.0 / speed, 200.0), sensing=Sensing(
                                 10.0, SIGMA, 0.95, 0.0), targets=dataclasses.replace(
                                 sc.targets, scripted=(ScriptedTarget(
                                     0.0, 0.0, 5.0 + offset, 0.0, speed),)))
    tracker, owner, died, world = run_tracker(sc, TrackerConfig.for_scenario(sc))
    real = [t for t in [*tracker.tracks.values(), *tracker.deleted] if t.counted_events()]
    assert len(real) == 1
    assert [e.sensor for e in real[0].counted_events()] == [0, 1]  # one track, both passes


@pytest.mark.parametrize('seed', [0, 1])
def test_random_targets_keep_their_tracks_through_every_gap(seed):
    # The paper's map and parked sensors, random targets: no track of a target is deleted
    # for want of support while that target has another pass to come.
    sc = load_scenario('paper')
    # Arrivals for 250 s: with the sensors in the lower right quarter few random lines cross
    # two discs (150 s gave seed 1 only three targets with a gap; 250 s gives 12 and 9).
    sc = dataclasses.replace(sc, seed=seed, duration=300.0, sensing=Sensing(
        10.0, SIGMA, 0.95, 0.0), targets=dataclasses.replace(sc.targets, scripted=(),
                                                             random=RandomTargets(
                                                                 0.2, 100, 100 + seed,
                                                                 0.0, 250.0)))
    config = TrackerConfig.for_scenario(sc)
    tracker, owner, died, world = run_tracker(sc, config)
    passes = {}
    for t in [*tracker.tracks.values(), *tracker.deleted]:
        for e in t.counted_events():
            labels = [owner[id(d)] for d in t.detections
                      if d.sensor == e.sensor and e.start <= d.stamp <= e.end]
            passes.setdefault(max(set(labels), key=labels.count), []).append(e.start)
    for t in tracker.deleted:
        if not t.counted_events():
            continue
        labels = [owner[id(d)] for d in t.detections]
        target = max(set(labels), key=labels.count)
        later = [s for s in passes.get(target, []) if s > died[t.track_id]]
        if later:
            assert tracker.deleter.left_s(t, died[t.track_id]), \
                f'track_{t.track_id} of target {target} deleted without support at ' \
                f'{died[t.track_id]:.1f} s, its target passed again at {min(later):.1f} s'
    assert sum(len(p) > 1 for p in passes.values()) >= 4  # targets that had gaps to bridge
