"""The hypothesis band (mp_msgs_py.hypothesis): closed form, honesty, tracker = planner."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from mp_msgs_py import conversions as cv
from mp_msgs_py.domain import Detection, TrackEstimate
from mp_msgs_py.hypothesis import hypothesis_band, MIN_HALF_WIDTH, time_in_s
from mp_tracker.track import Track, TrackModel

SQUARE = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
HEXAGON = [(5 + 4 * math.cos(a), 5 + 4 * math.sin(a)) for a in np.arange(6) * math.pi / 3]


def exit_point(boundary, x, y, vx, vy):
    """Where the ray leaves the polygon, by shapely (independent of the module's algebra)."""
    far = LineString([(x, y), (x + 1e3 * vx, y + 1e3 * vy)]).intersection(Polygon(boundary))
    return far.coords[-1]


@pytest.mark.parametrize('boundary', [SQUARE, HEXAGON])
@pytest.mark.parametrize('x, y, vx, vy, var_p, var_v', [
    (2.0, 5.0, 0.2, 0.0, 1e-4, 1e-6),
    (5.0, 5.0, -0.1, 0.15, 4e-4, 1e-5),
    (6.0, 4.0, 0.05, -0.05, 1e-6, 1e-8),  # so tight that the floor applies
    (4.0, 6.5, -0.3, -0.02, 2.5e-3, 4e-4),
])
def test_band_on_a_straight_line_is_the_closed_form(boundary, x, y, vx, vy, var_p, var_v):
    est = TrackEstimate(4, 12.0, x, y, vx, vy, (var_p, 0, 0, var_p), (var_v, 0, 0, var_v))
    band = hypothesis_band(est, boundary)
    end = exit_point(boundary, x, y, vx, vy)
    leave = math.hypot(end[0] - x, end[1] - y) / math.hypot(vx, vy)
    assert band.track_id == 4
    assert band.points[0] == (x, y)
    assert band.points[1] == pytest.approx(end, abs=1e-9)
    # Two sigma of the position across the line at the far end, by the module's bound.
    assert band.half_width == pytest.approx(
        max(2.0 * (math.sqrt(var_p) + math.sqrt(var_v) * leave), MIN_HALF_WIDTH))


def test_band_uses_the_variance_across_the_line():
    # Anisotropic: along x (the motion) very uncertain, across it (y) tight.
    est = TrackEstimate(0, 0.0, 2.0, 5.0, 0.2, 0.0, (1.0, 0, 0, 1e-4), (1.0, 0, 0, 1e-6))
    assert hypothesis_band(est, SQUARE).half_width == pytest.approx(
        2.0 * (1e-2 + 1e-3 * 40.0))


@pytest.mark.parametrize('est', [
    TrackEstimate(0, 0.0, 10.5, 5.0, 0.2, 0.0),  # outside S
    TrackEstimate(0, 0.0, -0.5, 5.0, 0.2, 0.0),  # outside S, moving in
    TrackEstimate(0, 0.0, 10.0, 5.0, 0.2, 0.0),  # on the edge, leaving
    TrackEstimate(0, 0.0, 5.0, 5.0, 0.0, 0.0),  # never leaves
])
def test_no_band_when_the_line_has_left_or_never_leaves(est):
    assert hypothesis_band(est, SQUARE) is None


def test_time_in_s():
    assert time_in_s(SQUARE, 2.0, 5.0, 0.2, 0.0) == pytest.approx(40.0)
    assert time_in_s(SQUARE, 0.0, 5.0, 0.2, 0.0) == pytest.approx(50.0)  # on the edge
    assert time_in_s(SQUARE, -0.1, 5.0, 0.2, 0.0) is None
    assert time_in_s(SQUARE, 5.0, 5.0, 0.0, 0.0) == math.inf


def fitted_track(rng, p0, v, windows, sigma=0.05, rate=10.0):
    """Return a track of one target's detections in the time windows (one sensor each)."""
    track = Track(1, TrackModel(sigma, 0.3, 1.0, 5))
    for sensor, (a, b) in enumerate(windows):
        for t in np.arange(a, b, 1.0 / rate):
            x, y = np.asarray(p0) + np.asarray(v) * t + rng.normal(0, sigma, 2)
            track.add(Detection(float(t), sensor, float(x), float(y),
                                (sigma ** 2, 0.0, 0.0, sigma ** 2)))
    return track


@given(st.floats(1e-6, 1e-2), st.floats(1e-9, 1e-4), st.floats(-30.0, 60.0),
       st.floats(0.5, 60.0))
@settings(max_examples=200, deadline=None)
def test_the_bound_is_never_thinner_and_at_most_sqrt2_wider(var_p, var_v, tau, leave):
    # The fit: p(t_c) and v uncorrelated, so the exact variance h after t_c is
    # var_p + var_v h^2; the estimate published at t_c + tau holds var_p + var_v tau^2.
    exact = math.sqrt(var_p + var_v * (tau + leave) ** 2)
    published = math.sqrt(var_p + var_v * tau ** 2)
    bound = published + math.sqrt(var_v) * leave
    assert exact <= bound * (1 + 1e-12)
    if tau >= 0:  # an estimate published after its fit's mean time, as the tracker does
        assert bound <= math.sqrt(2.0) * exact * (1 + 1e-12)


def test_band_covers_the_target_as_its_sigmas_promise():
    # Monte Carlo: a target seen in two discs (two short events, 10 cm noise), the band
    # drawn 3.5 s after the second. Against the fit's exact predicted variance at the far
    # end (p_c and v uncorrelated at t_c) the half-width is 2 sigma to 2 sqrt(2) sigma, and
    # the true position there is inside the band as often as two sigma promise.
    rng = np.random.default_rng(7)
    inside, trials = 0, 600
    p0, v = np.array([1.0, 4.0]), np.array([0.15, 0.02])
    for _ in range(trials):
        track = fitted_track(rng, p0, v, [(0.0, 1.5), (20.0, 21.5)], sigma=0.1)
        t = 25.0
        est = track.estimate(t)
        band = hypothesis_band(est, SQUARE)
        (x, y), (fx, fy) = band.points
        leave = math.hypot(fx - x, fy - y) / math.hypot(est.vx, est.vy)
        _, _, tc, var_p, var_v = track.fit()
        exact = math.sqrt(var_p + var_v * (t + leave - tc) ** 2)
        assert MIN_HALF_WIDTH < 2.0 * exact <= band.half_width <= 2.0 * math.sqrt(2) * exact
        truth = p0 + v * (t + leave)
        # Distance of the true position from the estimated line (across it).
        d = np.array([fx - x, fy - y]) / math.hypot(fx - x, fy - y)
        inside += abs(d[0] * (truth[1] - y) - d[1] * (truth[0] - x)) <= band.half_width
    assert inside / trials > 0.954 - 3 * math.sqrt(0.954 * 0.046 / trials)


def test_tracker_and_planner_give_the_same_band():
    rng = np.random.default_rng(11)
    track = fitted_track(rng, (1.0, 2.0), (0.12, 0.1), [(0.0, 8.0), (25.0, 31.0)])
    now = 35.0
    tracker_side = hypothesis_band(track.estimate(now), SQUARE)  # the markers
    # The planner gets the estimate through the topic's codec (Odometry, body-frame twist).
    received = cv.track_from_msg(cv.track_to_msg(track.estimate(now)))
    planner_side = hypothesis_band(received, SQUARE)
    assert planner_side.track_id == tracker_side.track_id
    assert np.allclose(planner_side.points, tracker_side.points, atol=1e-9)
    assert planner_side.half_width == pytest.approx(tracker_side.half_width, rel=1e-9)


@pytest.mark.parametrize('late', [0.05, 0.5, 3.0])
def test_an_older_estimate_moved_on_is_never_thinner(late):
    rng = np.random.default_rng(2)
    track = fitted_track(rng, (1.0, 2.0), (0.12, 0.1), [(0.0, 8.0), (25.0, 31.0)])
    now = 35.0
    older = hypothesis_band(track.estimate(now), SQUARE, t=now + late)
    fresh = hypothesis_band(track.estimate(now + late), SQUARE)
    assert np.allclose(older.points, fresh.points, atol=1e-9)
    assert fresh.half_width <= older.half_width
    assert hypothesis_band(track.estimate(now), SQUARE, t=now) == \
        hypothesis_band(track.estimate(now), SQUARE)
