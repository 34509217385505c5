"""The GNN associator against brute force; one detection per track, sensor and instant."""

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.domain import Detection
from mp_tracker.associator import GnnAssociator
from mp_tracker.hypothesiser import Hypothesis, Hypothesiser
from mp_tracker.track import Track, TrackModel
from mp_tracker.tracker import Tracker, TrackerConfig

SIGMA = 0.05
MODEL = TrackModel(SIGMA, 0.3, 1.0, 5)
COV = (SIGMA ** 2, 0.0, 0.0, SIGMA ** 2)
SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


class TableHypothesiser:
    """Gives hypotheses from a table of costs (NaN: gated out)."""

    def __init__(self, cost):
        self.cost = cost

    def hypothesise(self, track, detections, t):
        return [Hypothesis(track, i, 0.0, float(c)) for i, c in
                enumerate(self.cost[:, track.track_id]) if not np.isnan(c)]


def best_by_brute_force(cost):
    """Return (count, cost) of the best matching: the most pairs, then the least cost."""
    n_det, n_trk = cost.shape
    best = (0, 0.0)

    def extend(i, used, count, total):
        nonlocal best
        if (count, -total) > (best[0], -best[1]):
            best = (count, total)
        if i == n_det:
            return
        extend(i + 1, used, count, total)
        for j in range(n_trk):
            if j not in used and not np.isnan(cost[i, j]):
                extend(i + 1, used | {j}, count + 1, total + cost[i, j])
    extend(0, frozenset(), 0, 0.0)
    return best


@given(st.integers(1, 5), st.integers(1, 5), st.integers(0, 10 ** 6))
@settings(max_examples=150, deadline=None)
def test_the_assignment_is_the_brute_force_optimum(n_det, n_trk, seed):
    rng = np.random.default_rng(seed)
    cost = rng.normal(0.0, 3.0, (n_det, n_trk))
    cost[rng.random((n_det, n_trk)) < 0.4] = np.nan
    tracks = [Track(j, MODEL) for j in range(n_trk)]
    dets = [Detection(1.0, 0, 0.0, 0.0, COV) for _ in range(n_det)]
    got = GnnAssociator(TableHypothesiser(cost)).associate(tracks, dets, 1.0)
    assert len(set(map(id, got.values()))) == len(got)  # one detection per track
    count, total = best_by_brute_force(cost)
    assert len(got) == count
    assert sum(cost[i, t.track_id] for i, t in got.items()) == pytest.approx(total)


def straight_track(n=30, sensor=0):
    track = Track(0, MODEL)
    for k in range(n):
        track.add(Detection(round(0.1 * k, 6), sensor, 2.0 + 0.02 * k, 5.0, COV))
    return track


def test_a_track_takes_one_detection_per_sensor_and_instant():
    track = straight_track()
    t = 3.0
    near = [Detection(t, 0, 2.6, 5.01, COV), Detection(t, 0, 2.61, 4.99, COV)]
    assoc = GnnAssociator(Hypothesiser(13.8, 0.3, SIGMA))
    assert len(assoc.associate([track], near, t)) == 1
    # Holding sensor 0's detection of instant 2.9 already, it takes none of that instant...
    late = [Detection(2.9, 0, 2.58, 5.0, COV)]
    assert assoc.associate([track], late, 2.9) == {}
    # ...but another sensor's detection of the same instant is welcome.
    other = [Detection(2.9, 1, 2.58, 5.0, COV)]
    assert assoc.associate([track], other, 2.9) == {0: track}


def test_one_sensor_per_call():
    assoc = GnnAssociator(Hypothesiser(13.8, 0.3, SIGMA))
    dets = [Detection(1.0, 0, 2.0, 5.0, COV), Detection(1.0, 1, 2.0, 5.0, COV)]
    with pytest.raises(ValueError):
        assoc.associate([straight_track()], dets, 1.0)


@pytest.mark.parametrize('n', [30, 300])
def test_out_of_order_second_detections_of_an_old_instant_start_their_own_track(n):
    # A target's track of n samples at 10 Hz; then, late, a second detection of sensor 0
    # at an early instant (not a repeat: another place), which the track must not take
    # however many detections came since.
    tracker = Tracker(TrackerConfig(k_confirm=2, v_max=0.3, sigma=0.05), SQUARE)
    dets = [Detection(round(0.1 * k, 6), 0, 2.0 + 0.02 * k, 5.0, COV) for k in range(n)]
    tracker.process(dets)
    assert len(tracker.tracks) == 1
    (track,) = tracker.tracks.values()
    tracker.process([Detection(0.5, 0, 2.1 + 0.01, 5.0, COV)])
    assert len(track.detections) == n
    assert len(tracker.tracks) == 2
    # A repeat of a detection it has is dropped altogether.
    tracker.process([dets[3]])
    assert len(tracker.tracks) == 2 and len(track.detections) == n
    # A late detection of a new instant (or of another sensor) joins it.
    tracker.process([Detection(0.55, 0, 2.11, 5.0, COV), Detection(0.5, 1, 2.1, 5.0, COV)])
    assert len(track.detections) == n + 2
