"""The tracker's fast paths (issue 15) against the plain computations they replace."""

import dataclasses
import gc
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.domain import Detection
from mp_msgs_py.hypothesis import time_in_s
from mp_msgs_py.scenario import load_scenario
from mp_sim.world import World
from mp_tracker.associator import GnnAssociator
from mp_tracker.deleter import Deleter
from mp_tracker.hypothesiser import Hypothesis, Hypothesiser
from mp_tracker.track import Track, TrackModel
from mp_tracker.tracker import CONFIRMED, PARTIAL, TENTATIVE, Tracker, TrackerConfig

SIGMA = 0.05
COV = (SIGMA ** 2, 0.0, 0.0, SIGMA ** 2)
MODEL = TrackModel(SIGMA, 0.3, 1.0, 5)
SQUARE = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
TILTED = ((1.0, 0.0), (9.0, 1.5), (10.0, 9.0), (0.5, 10.0))

# Times on a 0.05 s grid (ties and repeats likely), or anywhere.
STAMPS = st.one_of(st.integers(0, 60).map(lambda k: round(k * 0.05, 6)),
                   st.floats(0.0, 3.0, allow_nan=False))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.lists(STAMPS, min_size=1, max_size=6), STAMPS), min_size=1,
                max_size=8), st.booleans())
def test_nearest_is_the_first_of_the_nearest(batches, ordered):
    """Detections arrive in batches; after each, the query ``t``: the plain min's answer."""
    h = Hypothesiser(13.8, 0.3, SIGMA)
    track = Track(0, MODEL)
    for stamps, t in batches:
        for k, s in enumerate(sorted(stamps) if ordered else stamps):
            track.add(Detection(s, k % 3, float(k), 0.0, COV))
        want = min(track.detections, key=lambda d: abs(d.stamp - t))
        assert h.nearest(track, t) is want


def test_nearest_forgets_a_track_once_it_is_gone():
    h = Hypothesiser(13.8, 0.3, SIGMA)
    for i in range(50):
        track = Track(i, MODEL)
        track.add(Detection(0.1 * i, 0, 1.0, 1.0, COV))
        assert h.nearest(track, 0.0) is track.detections[0]
        del track
    gc.collect()
    assert len(h._stamps) <= 1


def _plain_left_s(deleter, track, now):
    for t in (now - deleter.exit_margin, now):
        est = track.estimate(t)
        if time_in_s(deleter.boundary, est.x, est.y, est.vx, est.vy) is not None:
            return False
    return True


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([SQUARE, TILTED]), st.floats(-1.0, 11.0), st.floats(-1.0, 11.0),
       st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(0.0, 40.0),
       st.sampled_from([0.0, 1.0, 2.5]))
def test_left_s_is_time_in_s_at_both_instants(boundary, x, y, vx, vy, now, margin):
    deleter = Deleter(boundary, 5, 1.0, 2.0, margin, 10.0, 1.0, 120.0)
    track = Track(0, MODEL)
    for k in range(6):
        t = 0.1 * k
        track.add(Detection(t, 0, x + vx * t, y + vy * t, COV))
    assert deleter.left_s(track, now) == _plain_left_s(deleter, track, now)
    # On an edge's line exactly (the inside test's tolerance decides).
    edge = Track(1, MODEL)
    (ax, ay), (bx, by) = boundary[0], boundary[1]
    for k in range(6):
        edge.add(Detection(0.1 * k, 0, ax + (bx - ax) * 0.1 * k, ay + (by - ay) * 0.1 * k, COV))
    assert deleter.left_s(edge, now) == _plain_left_s(deleter, edge, now)


def test_kept_statuses_are_the_computed_ones():
    """A run's tracks: every status the tracker gives is the one computed from scratch."""
    sc = load_scenario('paper')
    world = World(sc)
    tracker = Tracker(TrackerConfig.for_scenario(sc), sc.boundary)
    seen = set()
    while not world.finished:
        ev = world.step([0.4] * len(sc.pursuers), [0.25] * len(sc.pursuers))
        tracker.process(d.detection for d in ev.detections)
        if ev.sampled:
            tracker.prune(ev.t)
        for track in tracker.tracks.values():
            got = tracker.status(track)
            l = track.event_count()  # noqa: E741
            want = CONFIRMED if l >= tracker.config.k_confirm else \
                PARTIAL if l > 0 else TENTATIVE
            assert got == want
            seen.add(got)
    assert seen == {TENTATIVE, PARTIAL, CONFIRMED}
    assert set(tracker._status) <= set(tracker.tracks)
    assert np.isfinite(list(tracker.confirmed_at.values())).all()


def _plain_hypothesise(h, track, detections, t):
    mean, var = track.predict(t)
    nearest = min(track.detections, key=lambda d: abs(d.stamp - t))
    reach = h.reach(nearest.stamp, t)
    out = []
    for i, d in enumerate(detections):
        d2, s = h.distance(mean, var, d)
        if h.in_fit_gate(d2) and math.hypot(d.x - nearest.x, d.y - nearest.y) <= reach:
            out.append(Hypothesis(track, i, d2, d2 + 2.0 * math.log(s)))
    return out


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(1, 12), st.integers(0, 8),
       st.floats(0.0, 3.0))
def test_hypotheses_are_the_plain_gates(seed, n_track, n_det, later):
    """Tracks near and far from the detections, gated as before: the same hypotheses."""
    rng = np.random.default_rng(seed)
    h = Hypothesiser(13.8, 0.3, SIGMA)
    tracks = []
    for k in range(4):
        track = Track(k, MODEL)
        x, y, vx, vy = *rng.uniform(0.0, 4.0, 2), *rng.uniform(-0.3, 0.3, 2)
        for i in range(n_track):
            t = 0.1 * i
            track.add(Detection(t, 0, x + vx * t + rng.normal(0, SIGMA),
                                y + vy * t + rng.normal(0, SIGMA), COV))
        tracks.append(track)
    t = 0.1 * n_track + later
    dets = [Detection(t, 1, *rng.uniform(0.0, 4.0, 2), COV) for _ in range(n_det)]
    dets += [Detection(t, 1, *tr.predict(t)[0] + rng.normal(0, SIGMA, 2), COV)
             for tr in tracks[:2]]
    for track in tracks:
        assert h.hypothesise(track, dets, t) == _plain_hypothesise(h, track, dets, t)
    assoc = GnnAssociator(h).associate(tracks, dets, t)
    assert all(0 <= i < len(dets) for i in assoc)


def _plain_fit(track):
    """Return the MAP line from every detection at once (the fit before its columns)."""
    t = np.array([d.stamp for d in track.detections])
    xy = np.array([(d.x, d.y) for d in track.detections])
    var = np.array([max(d.covariance[0], 1e-12) if d.covariance[0] > 0 else
                    track.model.sigma ** 2 for d in track.detections])
    w = 1.0 / var
    tc = float(w @ t / w.sum())
    pc = (w @ xy) / w.sum()
    dt = t - tc
    info_v = float(w @ (dt * dt)) + 1.0 / track.model.sigma_v ** 2
    v = (w * dt) @ (xy - pc) / info_v
    return pc, v, tc, 1.0 / w.sum(), 1.0 / info_v


@pytest.mark.parametrize('seed', range(4))
def test_a_refit_from_kept_columns_is_the_fit_of_every_detection(seed):
    # Detections out of order, duplicates, with and without their own covariance, a fit
    # asked between adds and not: every fit equals the one computed from all detections.
    rng = np.random.default_rng(seed)
    model = TrackModel(sigma=0.05, v_max=0.5, event_gap=1.0, min_detections=3)
    first = [Detection(0.1, 0, 1.0, 2.0, (0.0025, 0.0, 0.0, 0.0025))]
    track = Track(7, model, detections=list(first))
    for _ in range(60):
        cov = (0.0, 0.0, 0.0, 0.0) if rng.random() < 0.3 else (float(rng.uniform(1e-4, 0.01)),
                                                                 0.0, 0.0, 0.01)
        det = Detection(float(rng.uniform(0.0, 20.0)), int(rng.integers(0, 5)),
                        float(rng.normal(3.0, 1.0)), float(rng.normal(4.0, 1.0)), cov)
        track.add(det)
        if rng.random() < 0.3:
            track.add(det)  # a duplicate: ignored
        if rng.random() < 0.5:
            got, want = track.fit(), _plain_fit(track)
            assert all(np.array_equal(a, b) for a, b in zip(got, want))
    got, want = track.fit(), _plain_fit(track)
    assert all(np.array_equal(a, b) for a, b in zip(got, want))
    # Its list replaced by a shorter one, or a copy made on another list: fits of those.
    track.detections = track.detections[:10]
    track._fit = None
    assert all(np.array_equal(a, b) for a, b in zip(track.fit(), _plain_fit(track)))
    other = dataclasses.replace(track, detections=list(reversed(track.detections)),
                                _fit=None)
    assert all(np.array_equal(a, b) for a, b in zip(other.fit(), _plain_fit(other)))
