"""The simulator core against closed forms, statistics and recorded invariants (no rclpy)."""

import dataclasses
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from scipy import stats
from shapely.geometry import LineString, Point, Polygon

from mp_msgs_py.domain import wrap_angle
from mp_msgs_py.kinematics import integrate_unicycle, saturate
from mp_msgs_py.scenario import load_scenario, RandomTargets, ScriptedTarget, Sensing
from mp_msgs_py.workspace import exit_time, perimeter_points
from mp_sim.collision import CollisionChecker, overlaps, pursuer_hits
from mp_sim.evaders import draw_entries, Evader, scenario_evaders
from mp_sim.sensing import CLUTTER, sense
from mp_sim.world import World

SQUARE = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], dtype=float)
HEX = np.array([[math.cos(a) * 4 + 5, math.sin(a) * 3 + 5]
                for a in np.linspace(0, 2 * math.pi, 7)[:-1]])


# --- kinematics ----------------------------------------------------------------------------

@given(st.floats(-2, 2), st.floats(-3, 3).filter(lambda w: abs(w) > 1e-3),
       st.floats(-math.pi, math.pi), st.floats(0.001, 5))
def test_arc_matches_the_circle(v, w, th, dt):
    # Constant (v, w): the robot moves on the circle of centre c = p + (v/w) n, n the left
    # normal, and turns by w dt about it.
    x, y, th2 = integrate_unicycle(1.0, -2.0, th, v, w, dt)
    r = v / w
    cx, cy = 1.0 - r * math.sin(th), -2.0 + r * math.cos(th)
    ex = cx + r * math.sin(th + w * dt)
    ey = cy - r * math.cos(th + w * dt)
    assert x == pytest.approx(ex, abs=1e-9)
    assert y == pytest.approx(ey, abs=1e-9)
    assert abs(math.remainder(th2 - (th + w * dt), 2 * math.pi)) < 1e-9


@given(st.floats(-2, 2), st.floats(-math.pi, math.pi), st.floats(0.001, 5))
def test_zero_turn_rate_is_a_straight_line(v, th, dt):
    x, y, th2 = integrate_unicycle(0.0, 0.0, th, v, 0.0, dt)
    assert (x, y) == pytest.approx((v * dt * math.cos(th), v * dt * math.sin(th)), abs=1e-12)
    assert th2 == pytest.approx(wrap_angle(th), abs=1e-12)


@given(st.floats(-2, 2), st.floats(-3, 3), st.floats(-math.pi, math.pi), st.floats(0.01, 2))
def test_two_half_steps_equal_one_step(v, w, th, dt):
    one = integrate_unicycle(0.0, 0.0, th, v, w, dt)
    half = integrate_unicycle(0.0, 0.0, th, v, w, dt / 2)
    two = integrate_unicycle(half[0], half[1], half[2], v, w, dt / 2)
    assert np.allclose(one[:2], two[:2], atol=1e-9)
    assert abs(math.remainder(one[2] - two[2], 2 * math.pi)) < 1e-9


def test_tiny_turn_rate_is_continuous():
    a = integrate_unicycle(0.0, 0.0, 0.3, 1.0, 1e-12, 1.0)
    b = integrate_unicycle(0.0, 0.0, 0.3, 1.0, 0.0, 1.0)
    assert np.allclose(a, b, atol=1e-11)


def test_saturation():
    v, w = saturate(np.array([2.0, -2.0, 0.1]), np.array([-5.0, 5.0, 0.2]),
                    np.array([0.5, 0.5, 0.5]), np.array([1.0, 1.0, 1.0]))
    assert v.tolist() == [0.5, -0.5, 0.1] and w.tolist() == [-1.0, 1.0, 0.2]


# --- evaders -------------------------------------------------------------------------------

@pytest.mark.parametrize('boundary', [SQUARE, HEX])
@given(data=st.data())
@settings(max_examples=50)
def test_exit_time_matches_shapely(boundary, data):
    poly = Polygon(boundary)
    x = data.draw(st.floats(1, 9))
    y = data.draw(st.floats(2.5, 7.5))
    if not poly.contains(Point(x, y)):
        return
    h = data.draw(st.floats(-math.pi, math.pi))
    v = data.draw(st.floats(0.05, 1))
    t = exit_time(boundary, x, y, v * math.cos(h), v * math.sin(h))
    far = LineString([(x, y), (x + 100 * math.cos(h), y + 100 * math.sin(h))])
    hit = far.intersection(poly.exterior)
    d = min(Point(x, y).distance(Point(p)) for p in getattr(hit, 'geoms', [hit]))
    assert v * t == pytest.approx(d, abs=1e-9)


def test_perimeter_points_walk_the_edges():
    p, inward = perimeter_points(SQUARE, np.array([0.0, 15.0, 35.0, 40.0, 55.0]))
    np.testing.assert_allclose(p, [[0, 0], [10, 5], [0, 5], [0, 0], [10, 5]], atol=1e-12)
    assert inward.tolist() == pytest.approx([math.pi / 2, math.pi, 0.0, math.pi / 2, math.pi])
    one, _ = perimeter_points(SQUARE, 15.0)
    assert one.tolist() == pytest.approx([10.0, 5.0])


@pytest.mark.slow
def test_entry_distribution_is_the_papers_model():
    """Entry uniform by length on the perimeter; heading uniform over inward directions."""
    rng = np.random.default_rng(3)
    boundary = np.array([[0, 0], [10, 0], [10, 6], [0, 6]], dtype=float)
    entries = draw_entries(boundary, rng, 20000, 0.05, 0.3)
    poly = Polygon(boundary)
    s = np.array([poly.exterior.project(Point(x, y)) for x, y, _, _ in entries])
    assert stats.kstest(s / poly.exterior.length, 'uniform').pvalue > 1e-3
    rel = []
    for x, y, h, _ in entries:
        s_i = poly.exterior.project(Point(x, y))
        inward = float(perimeter_points(boundary, s_i)[1])
        rel.append(math.remainder(h - inward, 2 * math.pi))
    rel = np.array(rel)
    assert np.all(np.abs(rel) <= math.pi / 2 + 1e-12)
    assert stats.kstest((rel + math.pi / 2) / math.pi, 'uniform').pvalue > 1e-3
    speeds = np.array([e[3] for e in entries])
    assert stats.kstest((speeds - 0.05) / 0.25, 'uniform').pvalue > 1e-3
    # Every track points into S.
    assert all(poly.contains(Point(x + 1e-3 * math.cos(h), y + 1e-3 * math.sin(h)))
               for x, y, h, _ in entries[:2000])


def test_random_arrivals_are_poisson_and_seeded():
    sc = load_scenario('paper')
    sc = dataclasses.replace(sc, duration=1e5, targets=dataclasses.replace(
        sc.targets, scripted=(), random=RandomTargets(0.02, 10**6, 11, 0.0, math.inf)))
    evaders = scenario_evaders(sc)
    # Count in [0, 1e5): Poisson with mean 2000, so within 4 sigma.
    assert abs(len(evaders) - 2000) < 4 * math.sqrt(2000)
    gaps = np.diff([e.t_enter for e in evaders])
    assert stats.kstest(gaps, 'expon', args=(0, 50.0)).pvalue > 1e-3
    assert scenario_evaders(sc) == evaders  # the seed reproduces them


# --- sensing -------------------------------------------------------------------------------

def _sample(sensing, targets_xy, n, seed=0):
    rng = np.random.default_rng(seed)
    ids = np.arange(len(targets_xy))
    out = []
    for k in range(n):
        out += sense(k * 0.1, sensing, np.array([[5.0, 5.0]]), np.array([2.0]), ids,
                     np.asarray(targets_xy, dtype=float), rng)
    return out


def test_detection_probability_and_noise_statistics():
    sensing = Sensing(rate=10.0, noise_sigma=0.1, p_detect=0.7, clutter_rate=0.0)
    n = 4000
    dets = _sample(sensing, [[5.5, 5.0], [9.0, 9.0]], n)
    assert all(d.truth == 0 for d in dets)  # the target outside the disc is never seen
    # Binomial(n, 0.7): within 4 sigma.
    assert abs(len(dets) - 0.7 * n) < 4 * math.sqrt(n * 0.7 * 0.3)
    err = np.array([(d.detection.x - 5.5, d.detection.y - 5.0) for d in dets])
    assert np.abs(err.mean(axis=0)).max() < 4 * 0.1 / math.sqrt(len(err))
    # Sample variance: chi-square with len-1 dof per axis.
    for axis in range(2):
        s2 = err[:, axis].var(ddof=1)
        lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], len(err) - 1) / (len(err) - 1) * 0.01
        assert lo < s2 < hi
    assert dets[0].detection.covariance == pytest.approx((0.01, 0.0, 0.0, 0.01))


def test_clutter_rate_and_uniform_in_disc():
    sensing = Sensing(rate=10.0, noise_sigma=0.05, p_detect=1.0, clutter_rate=5.0)
    n = 4000
    dets = _sample(sensing, np.empty((0, 2)), n)
    assert all(d.truth == CLUTTER for d in dets)
    mean = 5.0 / 10.0 * n
    assert abs(len(dets) - mean) < 4 * math.sqrt(mean)
    r = np.array([math.hypot(d.detection.x - 5, d.detection.y - 5) for d in dets])
    assert r.max() <= 2.0
    # Uniform over the disc: (r / R)^2 is uniform.
    assert stats.kstest((r / 2.0) ** 2, 'uniform').pvalue > 1e-3


# --- world ---------------------------------------------------------------------------------

def _scenario(**changes):
    sc = load_scenario('paper_open')
    return dataclasses.replace(sc, **changes)


def test_capture_needs_the_whole_timeframe():
    sc = _scenario(targets=dataclasses.replace(load_scenario('paper_open').targets, scripted=(
        ScriptedTarget(0.0, 0.0, 6.0, 0.0, 0.1),)))
    # The target passes y = 6 at 0.1 m/s; a pursuer parked at (3, 6) is within 0.25 m from
    # x = 2.75, that is from t = 27.5 s, so the capture falls at t = 27.5 + 0.5 s.
    world = World(dataclasses.replace(sc, pursuers=(dataclasses.replace(
        sc.pursuers[0], x=3.0, y=6.0),) + sc.pursuers[1:]))
    captures = []
    while not captures and world.t < 60:
        captures = world.step([0.0] * 5, [0.0] * 5).captures
    cap, _ = captures[0]
    assert cap.target_id == 0 and cap.pursuer == 0
    first_close = math.ceil((27.5 + 1e-9) / sc.step) * sc.step  # first step with d < eps
    assert cap.stamp == pytest.approx(first_close + sc.capture_timeframe, abs=1e-9)
    assert 0 not in world.active and 0 in world.captured


def test_a_pass_shorter_than_the_timeframe_is_no_capture():
    sc = load_scenario('paper_open')
    # Passes 0.24 m from pursuers 0 and 2: a chord of 2 sqrt(0.25^2 - 0.24^2) = 0.14 m of
    # their capture discs, crossed at 0.3 m/s in 0.47 s, less than the 0.5 s timeframe.
    target = ScriptedTarget(0.0, 0.0, 2.5 + 0.24, 0.0, 0.3)
    world = World(dataclasses.replace(sc, targets=dataclasses.replace(
        sc.targets, scripted=(target,))))
    while world.t < 40:
        assert not world.step([0.0] * 5, [0.0] * 5).captures


def test_collision_stops_the_pursuer_and_is_reported_once():
    sc = load_scenario('paper')
    world = World(sc)
    # Put pursuer_0 at (2.5, 2.5), point it at obstacle 0 (x 4.2 to 5.8, y 1.2 to 2.0), drive.
    world.x[0], world.y[0] = 2.5, 2.5
    world.theta[0] = -math.atan2(2.5 - 1.6, 4.2 - 2.5)
    collisions = []
    for _ in range(400):
        collisions += world.step([0.5, 0, 0, 0, 0], [0.0] * 5).collisions
    assert len(collisions) == 1
    col = collisions[0]
    assert col.pursuer == 0 and col.other == 'obstacle_0'
    body = Point(world.x[0], world.y[0]).buffer(sc.pursuers[0].platform_radius)
    assert not body.intersects(Polygon(sc.obstacles[0]))
    gap = Point(world.x[0], world.y[0]).distance(Polygon(sc.obstacles[0]))
    assert gap < sc.pursuers[0].platform_radius + 0.5 * sc.step + 1e-9
    assert world.v[0] == 0.0


def test_pursuers_collide_with_each_other():
    sc = load_scenario('paper_open')
    world = World(sc)
    world.theta[0] = math.pi / 4  # pursuer_0 at (2.5, 2.5) drives at pursuer_4 at (5, 5)
    collisions = []
    for _ in range(300):
        collisions += world.step([0.5, 0, 0, 0, 0], [0.0] * 5).collisions
    assert [c.other for c in collisions] == ['pursuer_4']
    gap = math.hypot(world.x[0] - 5.0, world.y[0] - 5.0)
    assert gap >= 2 * sc.pursuers[0].platform_radius


def test_boundary_collision():
    sc = load_scenario('paper_open')
    world = World(sc)
    world.theta[2] = -math.pi / 2  # pursuer_2 at (7.5, 2.5) drives south into the boundary
    collisions = []
    for _ in range(300):
        collisions += world.step([0, 0, 0.5, 0, 0], [0.0] * 5).collisions
    assert [c.other for c in collisions] == ['boundary']
    assert world.y[2] >= sc.pursuers[2].platform_radius


def test_targets_leave_and_are_reported_at_the_exit_instant():
    world = World(load_scenario('paper'))
    exits = []
    while not world.finished:
        exits += world.step([0.0] * 5, [0.0] * 5).exits
    expected = {e.target_id: e.t_exit for e in world.evaders}
    assert {e.target_id: e.stamp for e in exits} == pytest.approx(expected)
    for e in exits:
        assert Polygon(SQUARE).exterior.distance(Point(e.x, e.y)) < 1e-9


def test_same_seed_same_run_other_seed_other_noise():
    def run(seed):
        world = World(dataclasses.replace(load_scenario('paper'), seed=seed))
        out = []
        for _ in range(1200):
            out += [(d.detection.stamp, d.detection.sensor, d.detection.x, d.detection.y)
                    for d in world.step([0.1] * 5, [0.2] * 5).detections]
        return out, world.pursuer_states()
    (a, end_a), (b, end_b), (c, _) = run(1), run(1), run(2)
    assert a == b and end_a == end_b
    assert len(a) > 100
    assert a[0] != c[0]
    assert [d[:2] for d in a] == [d[:2] for d in c]  # P_d = 1: the same samples hit


def test_evader_position_is_linear():
    e = Evader(0, 2.0, 0.0, 1.0, 0.5, 0.25, 10.0)
    assert e.at(4.0) == (1.0, 1.5)


def test_the_batched_collision_checks_are_the_disc_by_disc_ones():
    # The world checks every pursuer at once; each answer must be the one-disc check's,
    # near and across every edge (points on a grid through the obstacles and the boundary).
    sc = load_scenario('paper')
    checker = CollisionChecker(sc.boundary, sc.obstacles)
    rng = np.random.default_rng(3)
    xs, ys = np.meshgrid(np.linspace(-0.3, 10.3, 60), np.linspace(-0.3, 10.3, 60))
    x, y = xs.ravel(), ys.ravel()
    radii = rng.uniform(0.05, 0.6, len(x))
    got = checker.static_hits(x, y, radii)
    want = [checker.static_hit(a, b, r) for a, b, r in zip(x, y, radii)]
    assert got == want
    assert {'boundary', None} < set(want) and len({w for w in want if w}) == 5
    for _ in range(50):
        xy = rng.uniform(0.0, 3.0, (6, 2))
        r = rng.uniform(0.1, 0.6, 6)
        pairs = overlaps(xy, r)
        for i in range(6):
            hits = np.flatnonzero(pairs[i])
            assert (int(hits[0]) if len(hits) else None) == pursuer_hits(xy, r, i)
