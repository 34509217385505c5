"""The hypothesiser's gates and cost, on tracks whose prediction has a closed form."""

import math

import pytest

from mp_msgs_py.domain import Detection
from mp_tracker.hypothesiser import Hypothesiser, REACH_NOISE
from mp_tracker.track import Track, TrackModel

SIGMA = 0.05
MODEL = TrackModel(SIGMA, 0.3, 1.0, 5)
COV = (SIGMA ** 2, 0.0, 0.0, SIGMA ** 2)


def det(t, x, y, sensor=0):
    return Detection(t, sensor, x, y, COV)


def one_detection_track(t0=0.0, x=5.0, y=5.0):
    track = Track(0, MODEL)
    track.add(det(t0, x, y))
    return track


def innovation_variance(dt):
    """One detection: p(t) ~ N(z0, sigma^2 + sigma_v^2 dt^2) per axis, plus the new noise."""
    return SIGMA ** 2 + MODEL.sigma_v ** 2 * dt ** 2 + SIGMA ** 2


@pytest.mark.parametrize('dt', [0.1, 1.0, 3.0])
@pytest.mark.parametrize('side, passes', [(0.999, True), (1.001, False)])
def test_fit_gate_at_the_chi_square_quantile(dt, side, passes):
    # A reach so large that only the fit gate decides.
    h = Hypothesiser(gate=13.8, v_max=1e3, sigma=SIGMA)
    r = side * math.sqrt(13.8 * innovation_variance(dt))
    got = h.hypothesise(one_detection_track(), [det(dt, 5.0 + r, 5.0)], dt)
    assert bool(got) is passes


@pytest.mark.parametrize('dt', [0.1, 1.0, 3.0])
@pytest.mark.parametrize('side, passes', [(0.999, True), (1.001, False)])
def test_reach_gate_at_the_speed_limit(dt, side, passes):
    # A fit gate so wide that only the reach gate decides.
    h = Hypothesiser(gate=1e9, v_max=0.3, sigma=SIGMA)
    r = side * (0.3 * dt + REACH_NOISE * SIGMA)
    got = h.hypothesise(one_detection_track(), [det(dt, 5.0, 5.0 - r)], dt)
    assert bool(got) is passes


def test_cost_is_d2_plus_log_det_s():
    h = Hypothesiser(gate=13.8, v_max=0.3, sigma=SIGMA)
    dets = [det(1.0, 5.1, 5.0), det(1.0, 4.9, 5.2), det(1.0, 9.0, 9.0)]
    got = h.hypothesise(one_detection_track(), dets, 1.0)
    s = innovation_variance(1.0)
    assert [g.detection for g in got] == [0, 1]  # the far one is gated out
    for g, (dx, dy) in zip(got, [(0.1, 0.0), (-0.1, 0.2)]):
        assert g.d2 == pytest.approx((dx * dx + dy * dy) / s)
        assert g.cost == pytest.approx(g.d2 + math.log(s * s))


def test_reach_is_measured_from_the_detection_nearest_in_time():
    # Detections at t = 0 (x = 1) and t = 10 (x = 4, at the speed limit). Input late or
    # early by 0.1 s, 0.3 m beyond either end, is within reach of the detection nearest in
    # time (0.03 m + the noise allowance) but not of the other (3.3 m > 3.25 m).
    track = Track(0, MODEL)
    track.add(det(0.0, 1.0, 5.0))
    track.add(det(10.0, 4.0, 5.0))
    h = Hypothesiser(gate=1e9, v_max=0.3, sigma=SIGMA)
    assert h.hypothesise(track, [det(9.9, 4.3, 5.0)], 9.9)
    assert h.hypothesise(track, [det(0.1, 0.7, 5.0)], 0.1)
    assert not h.hypothesise(track, [det(0.1, 0.6, 5.0)], 0.1)
