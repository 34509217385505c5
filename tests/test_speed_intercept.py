"""The interception solver's and exit time's fast paths (issue 15) against the plain code."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.workspace import exit_time
from mp_pursuit import intercept
from mp_pursuit.intercept import _both_lengths, _union, path_length, solve, Status

COORD = st.floats(-5.0, 15.0)
ANGLE = st.floats(-math.pi, math.pi)


@settings(max_examples=300, deadline=None)
@given(COORD, COORD, ANGLE, st.floats(0.05, 2.0),
       st.lists(st.tuples(COORD, COORD), min_size=1, max_size=40), st.booleans())
def test_both_lengths_are_the_two_path_lengths(x, y, theta, r, points, on_circles):
    px, py = np.array(points).T
    if on_circles:
        # Points on, inside and at the centre of the turning circles (the cases L is inf).
        cx, cy = intercept.turn_centre(x, y, theta, r, 1)
        k = np.arange(len(px))
        px = cx + r * (k % 3) / 2.0 * np.cos(k)
        py = cy + r * (k % 3) / 2.0 * np.sin(k)
    both = _both_lengths(x, y, theta, r, px, py)
    assert np.array_equal(both[0], path_length(x, y, theta, r, 1, px, py)[0])
    assert np.array_equal(both[1], path_length(x, y, theta, r, -1, px, py)[0])


@given(st.lists(st.floats(0.0, 50.0), max_size=30), st.lists(st.floats(0.0, 50.0),
                                                          max_size=30))
def test_union_is_numpys(a, b):
    a, b = np.array(a, dtype=float), np.array(b, dtype=float)
    assert np.array_equal(_union(a, b), np.union1d(a, b))


def _plain_first_root(x, y, theta, r, v, tx, ty, tvx, tvy, horizon, tol, scan_step):
    """Return the scan as it was: a path_length per turn, np.union1d, g(a) and g(b)."""
    def g(t, turn):
        length, _ = path_length(x, y, theta, r, turn, tx + tvx * t, ty + tvy * t)
        return length / v - t

    times = np.append(np.arange(0.0, horizon, scan_step), horizon)
    speed = math.hypot(tvx, tvy)
    if speed > 0.0:
        t_close = max(0.0, ((x - tx) * tvx + (y - ty) * tvy) / speed ** 2)
        miss = math.hypot(tx + tvx * t_close - x, ty + tvy * t_close - y)
        if miss < 2.0 * r:
            half = math.sqrt(4.0 * r * r - miss * miss) / speed
            lo, hi = max(0.0, t_close - half), min(horizon, t_close + half)
            if hi > lo:
                times = np.union1d(times, np.arange(lo, hi, r / (200.0 * speed)))
        hx, hy = math.cos(theta), math.sin(theta)
        rate = hx * tvy - hy * tvx
        if abs(rate) > 1e-15:
            t_cross = -(hx * (ty - y) - hy * (tx - x)) / rate
            if 0.0 < t_cross <= horizon:
                times = np.union1d(times, [t_cross, min(horizon, t_cross + 1e-9)])
    left, right = g(times, 1), g(times, -1)
    hits = np.flatnonzero(np.minimum(left, right) <= 0.0)
    if not len(hits):
        return math.inf, 0
    i = int(hits[0])
    if i == 0:
        return 0.0, 1 if left[0] <= right[0] else -1
    a, b = float(times[i - 1]), float(times[i])
    roots = []
    for turn, values in ((1, left), (-1, right)):
        if values[i] <= 0.0:
            cx, cy = intercept.turn_centre(x, y, theta, r, turn)
            roots.append((intercept._refine(lambda t, s=turn: float(g(t, s)), cx, cy, r, v,
                                            turn, tx, ty, tvx, tvy, a, b, tol,
                                            float(g(a, turn)), float(g(b, turn))), turn))
    return min(roots)


@settings(max_examples=300, deadline=None)
@given(COORD, COORD, ANGLE, st.floats(0.2, 1.0), st.floats(0.3, 2.0), COORD, COORD,
       st.floats(-0.6, 0.6), st.floats(-0.6, 0.6), st.floats(1.0, 80.0))
def test_solve_is_the_plain_scan(x, y, theta, v_max, w_max, tx, ty, tvx, tvy, horizon):
    # (A speed whose square underflows divides by zero in either: not a target's.)
    tvx, tvy = (0.0 if abs(c) < 1e-6 else c for c in (tvx, tvy))
    fast = solve(x, y, theta, v_max, w_max, tx, ty, tvx, tvy, horizon, 0.1)
    real = intercept._first_root
    try:
        intercept._first_root = _plain_first_root
        plain = solve(x, y, theta, v_max, w_max, tx, ty, tvx, tvy, horizon, 0.1)
    finally:
        intercept._first_root = real
    assert repr(fast) == repr(plain)
    assert type(fast.time) is type(plain.time)
    assert fast.status in Status


def _plain_exit_time(boundary, x, y, vx, vy):
    a = np.asarray(boundary, dtype=float)
    b = np.roll(a, -1, axis=0)
    edge = b - a
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)
    rate = normal @ np.array([vx, vy])
    slack = np.einsum('ij,ij->i', normal, a) - normal @ np.array([x, y])
    with np.errstate(divide='ignore', over='ignore'):
        times = np.where(rate > 1e-15, np.maximum(slack, 0.0) / np.where(rate > 0, rate, 1.0),
                         np.inf)
    return float(times.min())


BOUNDARIES = [((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)),
              [(1.0, 0.0), (9.0, 1.5), (10.0, 9.0), (0.5, 10.0)],
              np.array([[math.cos(a) * 4 + 5, math.sin(a) * 3 + 5]
                        for a in np.linspace(0, 2 * math.pi, 7)[:-1]])]


@settings(max_examples=500, deadline=None)
@given(st.sampled_from(range(len(BOUNDARIES))), st.floats(0.0, 10.0), st.floats(0.0, 10.0),
       st.one_of(st.floats(-1.0, 1.0), st.sampled_from([0.0, 1e-16, -1e-300])),
       st.one_of(st.floats(-1.0, 1.0), st.sampled_from([0.0, 1e-16, -1e-300])))
def test_exit_time_is_the_plain_formula(k, x, y, vx, vy):
    got, want = exit_time(BOUNDARIES[k], x, y, vx, vy), _plain_exit_time(BOUNDARIES[k], x, y,
                                                                         vx, vy)
    assert got == want or (math.isnan(got) and math.isnan(want))


PROBLEM = st.tuples(COORD, COORD, ANGLE, st.floats(0.2, 1.0), st.floats(0.3, 2.0), COORD, COORD,
                    st.one_of(st.floats(-0.6, 0.6), st.just(0.0)),
                    st.one_of(st.floats(-0.6, 0.6), st.just(0.0)),
                    st.one_of(st.floats(0.5, 80.0), st.just(math.inf)),
                    st.sampled_from([0.0, 0.1, 0.5]))


@settings(max_examples=200, deadline=None)
@given(st.lists(PROBLEM, max_size=12))
def test_solve_many_is_each_solve(problems):
    """One scan for all: the same solutions as one solve each, to the bit."""
    problems = [intercept.Problem(*p) for p in problems]
    many = intercept.solve_many(problems)
    assert len(many) == len(problems)
    for p, sol in zip(problems, many):
        assert repr(sol) == repr(solve(*p))


def test_solve_many_meets_every_ending():
    """Already there, too fast, leaving first and caught, in one batch."""
    problems = [intercept.Problem(0.0, 0.0, 0.0, 0.5, 1.0, 0.05, 0.0, 0.1, 0.0, 10.0, 0.1),
                intercept.Problem(0.0, 0.0, 0.0, 0.5, 1.0, 5.0, 0.0, 0.6, 0.0, math.inf),
                intercept.Problem(0.0, 0.0, 0.0, 0.5, 1.0, 5.0, 0.0, 0.3, 0.0, 2.0),
                intercept.Problem(0.0, 0.0, 0.0, 0.5, 1.0, 5.0, 1.0, -0.2, 0.0, 50.0),
                intercept.Problem(0.0, 0.0, 0.0, 0.5, 1.0, 5.0, 0.0, 0.6, 0.0, 30.0)]
    many = intercept.solve_many(problems)
    assert [s.status for s in many] == [Status.ALREADY_THERE, Status.TOO_FAST,
                                        Status.LEAVES_FIRST, Status.OK, Status.TOO_FAST]
    assert [repr(s) for s in many] == [repr(solve(*p)) for p in problems]


def test_a_target_all_but_as_fast_with_no_horizon_is_solved_in_bounded_memory():
    """Its guaranteed horizon is some 1e12 s: the scan takes a coarser step, not 1e17 points."""
    for tx, ty in ((9.0, 0.0), (0.0, 1.0)):
        sol = solve(0.0, 0.0, 0.0, 0.6, 1.0, tx, ty, 0.0, 0.5999999999999999, math.inf)
        assert sol.status is Status.OK
        length, _ = path_length(0.0, 0.0, 0.0, 0.6, sol.turn, sol.x, sol.y)
        assert float(length) / 0.6 == pytest.approx(sol.time, rel=1e-6)  # L(delta(t)) = v t
        many = intercept.solve_many([intercept.Problem(0.0, 0.0, 0.0, 0.6, 1.0, tx, ty, 0.0,
                                                       0.5999999999999999, math.inf)])
        assert repr(many[0]) == repr(sol)
