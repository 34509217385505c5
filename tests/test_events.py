"""The detection-event rule (mp_tracker.events) against a brute-force count."""

import itertools

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.domain import Detection
from mp_tracker.events import count_events, counted_events, events
from mp_tracker.track import Track, TrackModel
from mp_tracker.tracker import TrackerConfig


def brute_force(sensors, stamps, gap, min_detections):
    """Events as connected components of 'same sensor and at most gap apart' (all pairs)."""
    n = len(stamps)
    parent = list(range(n))

    def root(i):
        while parent[i] != i:
            i = parent[i]
        return i
    for i, j in itertools.combinations(range(n), 2):
        if sensors[i] == sensors[j] and abs(stamps[i] - stamps[j]) <= gap:
            parent[root(i)] = root(j)
    groups = {}
    for i in range(n):
        groups.setdefault(root(i), []).append(i)
    found = sorted((sensors[g[0]], min(stamps[i] for i in g), max(stamps[i] for i in g),
                    len(g)) for g in groups.values())
    return found, sum(1 for e in found if e[3] >= min_detections)


detections = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 400)), max_size=60)


@given(detections, st.sampled_from([0.1, 0.5, 1.0, 2.5]), st.integers(1, 6))
@settings(max_examples=200, deadline=None)
def test_events_are_the_brute_force_components(dets, gap, min_detections):
    # Times on a 0.1 s grid (as a sensor samples), some repeated, in any order.
    sensors = [s for s, _ in dets]
    stamps = [k / 10.0 for _, k in dets]
    found, counted_n = brute_force(sensors, stamps, gap, min_detections)
    got = events(sensors, stamps, gap)
    assert sorted(tuple(e) for e in got) == found
    assert [e.start for e in got] == sorted(e.start for e in got)
    assert count_events(sensors, stamps, gap, min_detections) == counted_n
    assert all(e.detections >= min_detections
               for e in counted_events(sensors, stamps, gap, min_detections))


@pytest.mark.parametrize('gap, expected', [(0.99, 3), (1.0, 2), (2.0, 1)])
def test_a_gap_of_exactly_event_gap_does_not_split(gap, expected):
    # Runs at 0-0.4 s, 1.4-1.8 s (1.0 s later) and 3.8-4.2 s (2.0 s later): five each.
    stamps = [*np.arange(5) * 0.1, *(1.4 + np.arange(5) * 0.1), *(3.8 + np.arange(5) * 0.1)]
    stamps = [round(t, 6) for t in stamps]
    assert count_events([0] * 15, stamps, gap, 5) == expected


def test_the_order_of_the_detections_does_not_matter():
    rng = np.random.default_rng(3)
    sensors = rng.integers(0, 3, 200)
    stamps = np.round(rng.uniform(0, 60, 200), 1)
    order = rng.permutation(200)
    assert events(sensors, stamps, 1.0) == events(sensors[order], stamps[order], 1.0)


def test_the_track_counts_with_the_rule():
    rng = np.random.default_rng(5)
    model = TrackModel(0.05, 0.3, 1.0, 5)
    track = Track(0, model)
    dets = [Detection(round(float(t), 1), int(s), float(x), 0.0, (0.0025, 0, 0, 0.0025))
            for t, s, x in zip(rng.uniform(0, 30, 150), rng.integers(0, 3, 150),
                               rng.uniform(0, 1, 150))]
    for d in dets:
        track.add(d)
    kept = track.detections
    assert track.events() == events([d.sensor for d in kept], [d.stamp for d in kept], 1.0)
    assert track.event_count() == count_events([d.sensor for d in kept],
                                               [d.stamp for d in kept], 1.0, 5)
    assert 0 < track.event_count() < len(track.events())  # both kinds occur here


def test_the_report_counts_events_with_the_tracker_rule():
    from mp_bringup.run_data import detection_events
    config = TrackerConfig(k_confirm=3, v_max=0.3, sigma=0.05)
    # One pass at 10 Hz with misses (P_d < 1: gaps of 0.2-0.5 s), a short run of clutter
    # (fewer than min_detections), and a second pass by another sensor.
    rng = np.random.default_rng(1)
    first = [t for t in np.round(np.arange(0.0, 8.0, 0.1), 1) if rng.random() < 0.7]
    rows = [(t, 0, 0.0, 0.0) for t in first] + [(20.0 + 0.1 * i, 0, 0.0, 0.0) for i in range(
        config.min_detections - 1)] + [(30.0 + 0.1 * i, 2, 0.0, 0.0) for i in range(40)]
    dets = np.array(rows)
    assert detection_events(dets) == 2
    assert detection_events(dets) == count_events(dets[:, 1], dets[:, 0], config.event_gap,
                                                  config.min_detections)
    assert detection_events(np.empty((0, 4))) == 0
