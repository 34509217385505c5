"""Interception against brute force, closed forms and the simulator's world core."""

import dataclasses
import math

import numpy as np
import pytest

from mp_msgs_py.domain import TargetState
from mp_msgs_py.kinematics import integrate_unicycle
from mp_msgs_py.scenario import load_scenario, ScriptedTarget
from mp_pursuit.controllers import intercept_command, Limits
from mp_pursuit.intercept import path_length, path_points, solve, Status
from mp_sim.evaders import draw_entries
from mp_sim.world import World

V, W = 0.5, 1.0
R = V / W


def brute_length(x, y, theta, px, py):
    """Return the shortest turn-then-straight length, written independently.

    The tangent point is the one from which the direction of travel on the circle points at
    the target.
    """
    best = np.full(np.shape(px), np.inf)
    for turn in (1, -1):
        cx, cy = x - turn * R * math.sin(theta), y + turn * R * math.cos(theta)
        dx, dy = px - cx, py - cy
        d = np.hypot(dx, dy)
        ok = d > R
        base = np.arctan2(dy, dx)
        half = np.arccos(np.clip(R / np.where(ok, d, 1.0), -1, 1))
        start = math.atan2(y - cy, x - cx)
        for sign in (1, -1):
            ang = base + sign * half
            tx, ty = cx + R * np.cos(ang), cy + R * np.sin(ang)
            mx, my = -turn * np.sin(ang), turn * np.cos(ang)  # travel direction at T
            ahead = (px - tx) * mx + (py - ty) * my
            swept = np.mod(turn * (ang - start), 2 * math.pi)
            swept = np.where(swept > 2 * math.pi - 1e-9, 0.0, swept)
            length = R * swept + np.hypot(px - tx, py - ty)
            best = np.where(ok & (ahead > 0) & (length < best), length, best)
    return best


def brute_time(x, y, theta, tx, ty, vx, vy, horizon, step=2e-3):
    times = np.arange(0.0, horizon + step, step)
    g = brute_length(x, y, theta, tx + vx * times, ty + vy * times) / V - times
    hits = np.flatnonzero(g <= 0)
    if not len(hits):
        return math.inf
    i = int(hits[0])
    if i == 0:
        return 0.0
    a, b = times[i - 1], times[i]
    for _ in range(60):
        m = 0.5 * (a + b)
        if brute_length(x, y, theta, np.array(tx + vx * m), np.array(ty + vy * m)) / V - m <= 0:
            b = m
        else:
            a = m
    return b


@pytest.mark.slow
def test_interception_time_matches_brute_force():
    rng = np.random.default_rng(42)
    checked = 0
    for _ in range(2000):
        x, y = rng.uniform(-4, 4, 2)
        theta = rng.uniform(-math.pi, math.pi)
        tx, ty = rng.uniform(-4, 4, 2)
        speed, heading = rng.uniform(0, 0.45), rng.uniform(-math.pi, math.pi)
        vx, vy = speed * math.cos(heading), speed * math.sin(heading)
        horizon = 30.0
        sol = solve(x, y, theta, V, W, tx, ty, vx, vy, horizon)
        expected = brute_time(x, y, theta, tx, ty, vx, vy, horizon)
        if math.isinf(expected):
            assert sol.status is not Status.OK
            continue
        assert sol.status is Status.OK
        assert sol.time == pytest.approx(expected, abs=1e-6)
        # The point is where the target is then, and the path is that long.
        assert (sol.x, sol.y) == pytest.approx((tx + vx * sol.time, ty + vy * sol.time))
        # Equal, or shorter where the turn angle jumped (the pursuer then arrives early).
        assert sol.length <= V * sol.time + 1e-6
        checked += 1
    assert checked > 1800


@pytest.mark.parametrize('turn', [1, -1])
def test_path_length_is_what_the_unicycle_drives(turn):
    rng = np.random.default_rng(turn + 5)
    for _ in range(200):
        x, y, theta = *rng.uniform(-2, 2, 2), rng.uniform(-math.pi, math.pi)
        px, py = rng.uniform(-5, 5, 2)
        length, psi = path_length(x, y, theta, R, turn, np.array(px), np.array(py))
        if not np.isfinite(length):
            continue
        # Drive it: the arc in closed form, then the straight part.
        ax, ay, ath = integrate_unicycle(x, y, theta, V, turn * W, float(psi) / W)
        straight = float(length) - R * float(psi)
        ex, ey, _ = integrate_unicycle(ax, ay, ath, V, 0.0, straight / V)
        assert (float(ex), float(ey)) == pytest.approx((px, py), abs=1e-9)


def test_stationary_target():
    sol = solve(0, 0, 0, V, W, 3, 3, 0, 0, 100)
    length = brute_length(0, 0, 0, np.array(3.0), np.array(3.0))
    assert sol.status is Status.OK
    assert sol.time == pytest.approx(float(length) / V, abs=1e-9)


@pytest.mark.parametrize('speed', [5e-324, 1e-300, 1e-178, 1e-160, 1e-13, 1e-12])
@pytest.mark.parametrize('heading', [0.0, 1.0, -2.5])
def test_a_nearly_still_target_is_a_still_one(speed, heading):
    # speed ** 2 underflowed to 0 below about 1e-162 m/s: ZeroDivisionError (a track's
    # velocity is any finite number its message carries).
    still = solve(0.0, 0.0, 0.3, V, W, 3.0, 1.0, 0.0, 0.0, 100.0)
    sol = solve(0.0, 0.0, 0.3, V, W, 3.0, 1.0, speed * math.cos(heading),
                speed * math.sin(heading), 100.0)
    assert sol.status == still.status
    assert sol.time == pytest.approx(still.time, abs=1e-9)


def test_target_heading_straight_at_the_pursuer():
    sol = solve(0, 0, 0, V, W, 5, 0, -0.3, 0, 100)
    assert sol.time == pytest.approx(5 / (V + 0.3), abs=1e-9)
    assert sol.psi == 0.0


def test_no_solution_cases():
    assert solve(0, 0, 0, V, W, 5, 0, 0.3, 0, 5.0).status is Status.LEAVES_FIRST
    assert solve(0, 0, 0, V, W, 3, 0, 0.6, 0, 100).status is Status.TOO_FAST
    # A point inside the left turning circle (centre (0, 0.5)) is reached turning right,
    # nearly a full circle (the two circles only touch at the pursuer).
    inside = solve(0, 0, 0, V, W, 0.1, 0.5, 0, 0, 100)
    assert inside.status is Status.OK and inside.turn == -1 and inside.psi > math.pi
    assert solve(0, 0, 0, V, W, 0.05, 0, 0.1, 0, 10, capture_radius=0.1).status \
        is Status.ALREADY_THERE


def test_path_points_end_at_the_interception_point():
    sol = solve(1, 1, 2.0, V, W, 4, -2, 0.1, 0.2, 100)
    pts = path_points(1, 1, 2.0, V, W, sol)
    assert pts[0] == pytest.approx((1, 1)) and pts[-1] == pytest.approx((sol.x, sol.y))
    drawn = sum(math.dist(p, q) for p, q in zip(pts, pts[1:]))
    assert drawn == pytest.approx(sol.length, rel=2e-3)  # chords of the arc: a bit shorter


@pytest.mark.slow
def test_closed_loop_capture_at_the_predicted_time():
    """Steps the simulator's world with the interception controller: capture, on time."""
    sc = load_scenario('paper_open')
    rng = np.random.default_rng(1)
    done = 0
    for _ in range(30):
        x, y, h, v = draw_entries(np.array(sc.boundary), rng, 1, 0.05, 0.3)[0]
        one = dataclasses.replace(
            sc, pursuers=(dataclasses.replace(sc.pursuers[4], theta=rng.uniform(-3, 3)),),
            k_coverage=1, duration=80.0,
            targets=dataclasses.replace(sc.targets, scripted=(ScriptedTarget(0, x, y, h, v),)))
        world = World(one)
        e = world.evaders[0]
        predicted = solve(world.x[0], world.y[0], world.theta[0], V, W, e.x, e.y, e.vx,
                          e.vy, e.t_exit)
        if predicted.status is not Status.OK:
            continue
        limits = Limits(V, W, one.step)
        entry, capture = None, None
        # Predicted: when the pursuer, driving the planned path at v_max, comes within the
        # capture threshold of the target.
        pts = np.array(path_points(world.x[0], world.y[0], world.theta[0], V, W, predicted,
                                   spacing=0.005))
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T))])
        ts = np.arange(0.0, predicted.time, 0.001)
        px = np.interp(np.minimum(ts * V, s[-1]), s, pts[:, 0])
        py = np.interp(np.minimum(ts * V, s[-1]), s, pts[:, 1])
        near = np.hypot(px - (e.x + e.vx * ts), py - (e.y + e.vy * ts)) < one.capture_threshold
        expected_entry = ts[np.argmax(near)] if near.any() else predicted.time
        while capture is None and not world.finished and 0 not in world.exited:
            tx, ty = e.at(world.t)
            v_cmd, w_cmd, _ = intercept_command(
                world.x[0], world.y[0], world.theta[0],
                TargetState(e.target_id, world.t, tx, ty, e.vx, e.vy),
                limits, e.t_exit - world.t, handover=0.1)
            events = world.step([v_cmd], [w_cmd])
            nx, ny = e.at(world.t)
            if entry is None and math.hypot(world.x[0] - nx, world.y[0] - ny) < \
                    one.capture_threshold:
                entry = world.t
            if events.captures:
                capture = events.t
        assert capture is not None, 'an interceptable target was not captured'
        assert entry == pytest.approx(expected_entry, rel=0.03, abs=one.step)
        assert capture <= predicted.time + one.capture_timeframe + one.step
        done += 1
    assert done >= 25


def test_detour_routes_around_obstacles_and_stays_free():
    import itertools

    from shapely.geometry import LineString, Point

    from mp_msgs_py.workspace import free_space
    from mp_pursuit.detour import DetourPlanner
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    planner = DetourPlanner(free)
    rng = np.random.default_rng(4)
    pts = [p for p in rng.uniform(0.3, 9.7, (40, 2)) if free.contains(Point(*p))]
    for a, b in itertools.islice(itertools.combinations(pts, 2), 60):
        route = planner.route(a, b)
        assert route is not None and route[-1] == tuple(b)
        path = [tuple(a), *route]
        for p, q in zip(path, path[1:]):
            assert free.buffer(1e-9).covers(LineString([p, q]))
        # At least the straight distance, and straight when that segment is free.
        length = sum(math.dist(p, q) for p, q in zip(path, path[1:]))
        assert length >= math.dist(a, b) - 1e-9
        if free.covers(LineString([a, b])):
            assert route == [tuple(b)]


def test_detour_keeps_clear_of_other_robots():
    import itertools

    from shapely.geometry import LineString, Point

    from mp_msgs_py.workspace import free_space
    from mp_pursuit.detour import DetourPlanner
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    planner = DetourPlanner(free)
    rng = np.random.default_rng(5)
    pts = [p for p in rng.uniform(0.3, 9.7, (40, 2)) if free.contains(Point(*p))]
    routed = 0
    for a, b in itertools.islice(itertools.combinations(pts, 2), 60):
        # A robot in the middle of the straight way, clearance 0.5 m (if not at an end).
        mid = (0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]))
        if min(math.dist(mid, a), math.dist(mid, b)) < 0.6:
            continue
        route = planner.route(a, b, [(mid[0], mid[1], 0.5)])
        if route is None:
            continue
        routed += 1
        assert route[-1] == tuple(b)
        path = [tuple(a), *route]
        disc = Point(mid).buffer(0.5 - 1e-6, quad_segs=64)
        for p, q in zip(path, path[1:]):
            segment = LineString([p, q])
            assert free.buffer(1e-9).covers(segment)
            assert not segment.intersects(disc), (a, b, path)
    assert routed >= 20
    # A robot already too close: the route may back out, never get closer.
    start, goal = (2.5, 2.5), (8.0, 8.0)
    robot = (2.8, 2.8, 0.6)
    route = planner.route(start, goal, [robot])
    assert route is not None
    first = LineString([start, route[0]])
    assert first.distance(Point(robot[:2])) >= math.dist(start, robot[:2]) - 1e-6


def test_one_point_is_the_vectorised_path_length_to_the_bit():
    # The solver's refinement asks for one point at a time (a scalar fast path): the same
    # numbers as the vectorised form, near and on the turning circles and inside them.
    rng = np.random.default_rng(11)
    for _ in range(300):
        x, y, theta = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-4, 4)
        r = rng.uniform(0.1, 2.0)
        for turn in (1, -1):
            cx, cy = x - turn * r * math.sin(theta), y + turn * r * math.cos(theta)
            a = rng.uniform(-math.pi, math.pi, 8)
            rho = np.concatenate([rng.uniform(0.0, 3.0 * r, 4), [r, r * (1 + 1e-15),
                                                                 r * (1 - 1e-15), 0.0]])
            px, py = cx + rho * np.cos(a), cy + rho * np.sin(a)
            px = np.append(px, x)  # the pursuer itself (straight ahead: psi 0)
            py = np.append(py, y)
            length, psi = path_length(x, y, theta, r, turn, px, py)
            for k in range(len(px)):
                one = path_length(x, y, theta, r, turn, float(px[k]), float(py[k]))
                assert float(one[0]).hex() == float(length[k]).hex()
                assert (math.isnan(one[1]) and math.isnan(psi[k])) or \
                    float(one[1]).hex() == float(psi[k]).hex()
