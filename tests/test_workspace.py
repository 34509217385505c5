"""The shared geometry of S, each defined once: inside, perimeter points, C_free, angles."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from shapely.geometry import Point, Polygon

from mp_msgs_py.domain import TargetState, TrackEstimate, wrap_angle
from mp_msgs_py.scenario import load_scenario, shipped_scenarios
from mp_msgs_py.workspace import free_space, inside_convex, perimeter_points
from mp_planner.cspace import planning_free_space
from mp_sim.evaders import Evader

HEXAGON = np.array([(math.cos(a) * 5 + 5, math.sin(a) * 4 + 5)
                    for a in np.linspace(0, 2 * math.pi, 7)[:-1]])
BOUNDARIES = [np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float), HEXAGON,
              np.array([[0, 0], [7, 1], [3, 6]], float)]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2), st.floats(-2, 12), st.floats(-2, 12))
def test_inside_convex_is_shapelys_closed_polygon(which, x, y):
    poly = Polygon(BOUNDARIES[which])
    d = poly.exterior.distance(Point(x, y))
    if d < 1e-7:
        return  # on the edge, within rounding: either answer is right
    assert bool(inside_convex(BOUNDARIES[which], np.array([x, y]))) == poly.contains(
        Point(x, y))


def test_inside_convex_counts_the_edge_within_eps():
    square = BOUNDARIES[0]
    pts = np.array([[10.0, 5.0], [10.0 + 5e-10, 5.0], [10.0 + 1e-6, 5.0], [0.0, 0.0]])
    assert inside_convex(square, pts).tolist() == [True, True, False, True]


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2), st.floats(0, 1))
def test_perimeter_points_are_shapelys_interpolation(which, u):
    b = BOUNDARIES[which]
    ring = Polygon(b).exterior  # starts at the first vertex, counter-clockwise
    s = u * ring.length
    p, inward = perimeter_points(b, s)
    q = ring.interpolate(s)
    assert (float(p[0]), float(p[1])) == pytest.approx((q.x, q.y), abs=1e-9)
    # The inward normal points to S's side of the edge (where its centroid is).
    normal = np.array([math.cos(float(inward)), math.sin(float(inward))])
    assert normal @ (b.mean(axis=0) - p) > 0.0


@given(st.floats(-1e4, 1e4))
def test_wrap_angle(theta):
    w = wrap_angle(theta)
    assert -math.pi <= w < math.pi
    assert math.remainder(w - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    arr = wrap_angle(np.array([theta, theta + 1.0]))
    assert arr[0] == w


@pytest.mark.parametrize('name', shipped_scenarios())
def test_the_planners_free_space_is_inside_every_pursuers(name):
    """The planner's C_free (the largest platform, coarser arcs) is conservative.

    So no plan asks a pursuer to go where its own controller (own radius) refuses.
    """
    sc = load_scenario(name)
    rho = max(p.platform_radius for p in sc.pursuers)
    planner = planning_free_space(sc.boundary, sc.obstacles, rho)
    for p in sc.pursuers:
        own = free_space(sc.boundary, sc.obstacles, p.platform_radius)
        assert planner.difference(own).area < 1e-12, p.name


def test_one_constant_velocity_motion():
    line = {'x': 1.0, 'y': 2.0, 'vx': 0.3, 'vy': -0.1}
    points = [TargetState(0, 5.0, **line), TrackEstimate(0, 5.0, **line),
              Evader(0, 5.0, t_exit=50.0, **line)]
    for p in points:
        assert p.at(7.0) == pytest.approx((1.6, 1.8))
        assert p.speed == pytest.approx(math.hypot(0.3, 0.1))
        assert p.heading == pytest.approx(math.atan2(-0.1, 0.3))
