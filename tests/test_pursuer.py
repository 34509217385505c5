"""One pursuer's controller (pursuer.py) on scripted inputs, without rclpy.

The robot is moved by the exact unicycle integration of the simulator's kinematics and
judged by the simulator's own collision checker (the disc against the true obstacles and
the boundary, not the controller's grown C-obstacles); interception times come from the
brute-force minimum over time of test_intercept, not from the solver the controller uses.
"""

import inspect
import math
from pathlib import Path
import subprocess
import sys

from hypothesis import assume, example, given, HealthCheck, settings, strategies as st
import numpy as np
import pytest
from shapely.geometry import Point, Polygon
from test_intercept import brute_time, V, W

from mp_msgs_py import names
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.kinematics import integrate_unicycle
from mp_msgs_py.scenario import load_scenario
from mp_msgs_py.workspace import free_space
from mp_pursuit.controllers import follow_waypoints
from mp_pursuit.pursuer import INSIDE_MARGIN, NEAR_HYSTERESIS, Pursuer, PursuitConfig
from mp_sim.collision import CollisionChecker, pursuer_hits

SCENARIOS = {name: load_scenario(name) for name in ('paper', 'paper_open')}
STEP = 0.05  # the scenarios' simulation step: one command per step, as in lockstep
SPEC = SCENARIOS['paper'].pursuers[0]
RHO = SPEC.platform_radius
CHECKER = {name: CollisionChecker(sc.boundary, sc.obstacles) for name, sc in SCENARIOS.items()}
LAWS = ['intercept', 'pure_pursuit']


def make_pursuer(scenario: str = 'paper', index: int = 0, **config) -> Pursuer:
    """Build every controller of this file (the one place that knows the constructor)."""
    sc = SCENARIOS[scenario]
    return Pursuer(sc.pursuers[index], sc.boundary, sc.obstacles, PursuitConfig(**config),
                   STEP)


def at_step(k: int) -> float:
    return round(k * STEP, 9)


def moved(s: UnicycleState, v: float, w: float, dt: float = STEP) -> UnicycleState:
    """Return the state after (v, w) for dt: the exact arc."""
    x, y, th = integrate_unicycle(s.x, s.y, s.theta, v, w, dt)
    return UnicycleState(float(x), float(y), float(th), v, w)


def hit_on_the_way(scenario: str, s: UnicycleState, v: float, w: float) -> str | None:
    """Return what the platform touches along the next step's arc (eight points), or None."""
    for f in np.linspace(0.125, 1.0, 8):
        end = moved(s, v, w, STEP * f)
        hit = CHECKER[scenario].static_hit(end.x, end.y, RHO)
        if hit:
            return f'{hit} at ({end.x:.4f}, {end.y:.4f})'
    return None


def bearing_error(s: UnicycleState, goal) -> float:
    err = math.atan2(goal[1] - s.y, goal[0] - s.x) - s.theta
    return (err + math.pi) % (2 * math.pi) - math.pi


def test_the_pursuer_and_this_test_need_no_rclpy():
    """Imported alone (a fresh interpreter), this file and the core leave rclpy out."""
    code = ('import sys; sys.path.insert(0, sys.argv[1]); import test_pursuer, '
            'mp_pursuit.pursuer; print(sorted(m for m in sys.modules if m == "rclpy" '
            'or m.startswith("rclpy.")))')
    proc = subprocess.run([sys.executable, '-c', code, str(Path(__file__).parent)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == '[]'


# --- Following the plan ---------------------------------------------------------------------

@pytest.mark.parametrize('bearing', [0.0, 0.5, -0.7, 1.5, -2.0, 3.0])
def test_it_turns_towards_its_waypoint_and_reaches_it(bearing):
    p = make_pursuer('paper_open')
    s = UnicycleState(5.0, 5.0, 0.3)
    goal = (5.0 + 2.5 * math.cos(0.3 + bearing), 5.0 + 2.5 * math.sin(0.3 + bearing))
    p.set_plan(0.0, [goal])
    errors, limit = [], abs(bearing) / SPEC.w_max + 2.5 / SPEC.v_max + 1.0
    k = 0
    while math.dist((s.x, s.y), goal) > 0.1:
        assert at_step(k) < limit, f'not there after {limit:.1f} s: {s}'
        cmd = p.command(at_step(k), at_step(k), s)
        if math.dist((s.x, s.y), goal) > 0.5:
            errors.append(abs(bearing_error(s, goal)))
        if abs(bearing_error(s, goal)) > math.pi / 4:
            assert cmd.v == 0.0  # far off: it turns on the spot
        s, k = moved(s, cmd.v, cmd.w), k + 1
    # The heading error never grows while the goal is not close (there, driving sideways of
    # it turns the bearing faster than the heading follows): it converges.
    assert all(b <= a + 1e-12 for a, b in zip(errors, errors[1:]))
    assert errors[-1] < 0.01
    # Reached: the waypoint is dropped and the robot stops there.
    cmd = p.command(at_step(k), at_step(k), s)
    assert p.plan == [] and (cmd.v, cmd.w) == (0.0, 0.0)


def test_it_drops_each_waypoint_as_it_reaches_it():
    p = make_pursuer('paper_open', waypoint_tolerance=0.1)
    route = [(6.0, 5.0), (6.0, 7.0), (3.0, 7.5), (2.0, 4.0)]
    p.set_plan(0.0, route)
    s = UnicycleState(4.0, 4.0, 1.0)
    dropped = []
    for k in range(600):
        before = list(p.plan)
        cmd = p.command(at_step(k), at_step(k), s)
        gone = len(before) - len(p.plan)
        assert p.plan == before[gone:]  # it only loses its first waypoints
        for wp in before[:gone]:
            assert math.dist((s.x, s.y), wp) <= 0.1, f'{wp} dropped from {s}'
            dropped.append(wp)
        if not p.plan:
            break
        s = moved(s, cmd.v, cmd.w)
    assert dropped == route
    length = sum(math.dist(a, b) for a, b in zip([(4.0, 4.0)] + route, route))
    assert at_step(k) < length / SPEC.v_max + 4 * math.pi / SPEC.w_max  # turns included


@pytest.mark.parametrize('plan_timeout', [1.0, 30.0])
def test_a_stale_plan_is_not_followed(plan_timeout):
    p = make_pursuer('paper_open', plan_timeout=plan_timeout)
    p.set_plan(2.0, [(8.0, 5.0)])
    s = UnicycleState(5.0, 5.0, 0.0)
    assert p.command(2.0 + plan_timeout, 2.0 + plan_timeout, s).v > 0.0
    cmd = p.command(2.0 + plan_timeout + STEP, 2.0 + plan_timeout + STEP, s)
    assert (cmd.v, cmd.w) == (0.0, 0.0)


# --- Bounds and safety, near obstacles --------------------------------------------------------

OBSTACLES = [Polygon(o) for o in SCENARIOS['paper'].obstacles]


@st.composite
def near_an_obstacle(draw) -> UnicycleState:
    """Draw a pose off an obstacle's edge by RHO plus 0 to 40 cm, clear of everything."""
    poly = OBSTACLES[draw(st.integers(0, len(OBSTACLES) - 1))]
    ring = list(poly.exterior.coords)
    edge = draw(st.integers(0, len(ring) - 2))
    (ax, ay), (bx, by) = ring[edge], ring[edge + 1]
    u = draw(st.floats(0.0, 1.0))
    length = math.hypot(bx - ax, by - ay)
    nx, ny = (by - ay) / length, -(bx - ax) / length
    px, py = ax + u * (bx - ax), ay + u * (by - ay)
    if poly.distance(Point(px + nx * 1e-3, py + ny * 1e-3)) == 0.0:
        nx, ny = -nx, -ny  # outward
    gap = RHO + draw(st.floats(1e-6, 0.4))
    s = UnicycleState(px + gap * nx, py + gap * ny, draw(st.floats(-math.pi, math.pi)))
    assume(CHECKER['paper'].static_hit(s.x, s.y, RHO) is None)
    return s


points = st.tuples(st.floats(0.3, 9.7), st.floats(0.3, 9.7))


@st.composite
def situations(draw):
    """Draw a pose near an obstacle, a plan or a target, maybe another robot close by."""
    s = draw(near_an_obstacle())
    p = make_pursuer('paper', law=draw(st.sampled_from(LAWS)))
    if draw(st.booleans()):
        p.set_plan(0.0, draw(st.lists(points, min_size=1, max_size=3)))
    else:
        p.target = 3
        dx, dy = draw(st.floats(-2, 2)), draw(st.floats(-2, 2))
        # (Not slower than 1 cm/s: see test_a_stationary_target_is_chased.)
        speed, heading = draw(st.floats(0.01, 0.3)), draw(st.floats(-math.pi, math.pi))
        p.set_track(TrackEstimate(3, 0.0, s.x + dx, s.y + dy, speed * math.cos(heading),
                                  speed * math.sin(heading)))
    if draw(st.booleans()):
        gap, angle = draw(st.floats(2 * RHO + 1e-3, 1.0)), draw(st.floats(-math.pi, math.pi))
        p.set_other(1, s.x + gap * math.cos(angle), s.y + gap * math.sin(angle), RHO)
    return p, s


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situation=situations())
def test_commands_respect_the_bounds(situation):
    p, s = situation
    for k in range(3):
        cmd = p.command(at_step(k), at_step(k), s)
        assert math.isfinite(cmd.v) and math.isfinite(cmd.w)
        assert abs(cmd.v) <= SPEC.v_max and abs(cmd.w) <= SPEC.w_max, cmd
        s = moved(s, cmd.v, cmd.w)


def overlaps_another(p: Pursuer, s: UnicycleState) -> bool:
    xy = np.array([(s.x, s.y)] + [(x, y) for x, y, _ in p.others.values()])
    radii = np.array([RHO] + [r for _, _, r in p.others.values()])
    return pursuer_hits(xy, radii, 0) is not None


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(situation=situations())
def test_it_never_drives_forward_into_an_obstacle_or_a_robot(situation):
    p, s = situation
    assert not overlaps_another(p, s)
    cmd = p.command(0.0, 0.0, s)
    if cmd.v > 0.0:
        assert hit_on_the_way('paper', s, cmd.v, cmd.w) is None, (s, cmd)
        assert not overlaps_another(p, moved(s, cmd.v, cmd.w)), (s, cmd, p.others)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(start=near_an_obstacle(), route=st.lists(points, min_size=1, max_size=3))
def test_following_any_plan_from_near_an_obstacle_never_collides(start, route):
    """Closed loop, 4 s: waypoints anywhere (behind the obstacle, too): no contact ever."""
    p = make_pursuer('paper')
    p.set_plan(0.0, route)
    s = start
    for k in range(80):
        cmd = p.command(at_step(k), at_step(k), s)
        assert cmd.v >= 0.0
        assert hit_on_the_way('paper', s, cmd.v, cmd.w) is None, (start, k, s, cmd)
        s = moved(s, cmd.v, cmd.w)


def test_it_never_reverses_into_an_obstacle():
    # 1 cm below obstacle 0 (y from 1.2), facing south; the target 0.3 m behind it (over the
    # obstacle: targets pass over obstacles), so within the 0.5 m handover.
    s = UnicycleState(5.0, 1.2 - RHO - 0.01, -math.pi / 2)
    assert CHECKER['paper'].static_hit(s.x, s.y, RHO) is None
    p = make_pursuer('paper')
    p.target = 3
    p.set_track(TrackEstimate(3, 0.0, 5.0, s.y + 0.3, 0.0, 0.1))
    cmd = p.command(0.0, 0.0, s)
    assert hit_on_the_way('paper', s, cmd.v, cmd.w) is None, cmd


def test_a_stationary_target_is_chased():
    p = make_pursuer('paper_open')
    p.target = 3
    p.set_track(TrackEstimate(3, 0.0, 7.0, 5.0, 0.0, 0.0))
    cmd = p.command(0.0, 0.0, UnicycleState(5.0, 5.0, 0.0))
    assert cmd.v > 0.0 and abs(cmd.v) <= SPEC.v_max and abs(cmd.w) <= SPEC.w_max


# --- Pursuit ---------------------------------------------------------------------------------

def box_exit_time(x, y, vx, vy, lo=0.0, hi=10.0) -> float:
    """When (x, y) + t (vx, vy) leaves the square [lo, hi]^2 (closed form per axis)."""
    times = [((hi if v > 0 else lo) - q) / v for q, v in ((x, vx), (y, vy)) if v != 0.0]
    return min(times) if times else math.inf


def chase(p: Pursuer, s: UnicycleState, target, seconds: float, scenario: str):
    """Drive ``p`` after a target moving on a line (estimated exactly, every step).

    Return the first time within the capture threshold, the time the capture completes
    (within it for the whole timeframe) and the states visited.
    """
    sc = SCENARIOS[scenario]
    x0, y0, vx, vy = target
    p.target = 4
    entered = captured = inside_since = None
    states = [s]
    for k in range(round(seconds / STEP) + 1):
        t = at_step(k)
        tx, ty = x0 + vx * t, y0 + vy * t
        p.set_track(TrackEstimate(4, t, tx, ty, vx, vy))
        if math.hypot(s.x - tx, s.y - ty) <= sc.capture_threshold:
            entered = t if entered is None else entered
            inside_since = t if inside_since is None else inside_since
            if t - inside_since >= sc.capture_timeframe - 1e-9 and captured is None:
                captured = t
                break
        else:
            inside_since = None
        cmd = p.command(t, t, s)
        assert abs(cmd.v) <= SPEC.v_max and abs(cmd.w) <= SPEC.w_max
        assert hit_on_the_way(scenario, s, cmd.v, cmd.w) is None, (k, s, cmd)
        s = moved(s, cmd.v, cmd.w)
        states.append(s)
    return entered, captured, states


def test_the_brute_force_models_this_pursuer():
    assert (SPEC.v_max, SPEC.w_max) == (V, W)
    assert SCENARIOS['paper_open'].boundary == ((0, 0), (10, 0), (10, 10), (0, 10))


# Most drawn situations are not interceptable well inside S (the assumptions below): the
# health check's filter limit is about inputs, not the pursuer, so it is lifted.
@settings(max_examples=20, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(pose=st.tuples(st.floats(1.0, 9.0), st.floats(1.0, 9.0), st.floats(-math.pi, math.pi)),
       where=points, heading=st.floats(-math.pi, math.pi), speed=st.floats(0.05, 0.3))
@example(pose=(2.0, 2.0, 0.0), where=(4.0, 5.0), heading=-2.0, speed=0.28125)
def test_it_captures_by_the_predicted_interception(pose, where, heading, speed):
    vx, vy = speed * math.cos(heading), speed * math.sin(heading)
    predicted = brute_time(*pose, *where, vx, vy, box_exit_time(*where, vx, vy))
    sc = SCENARIOS['paper_open']
    # Interceptable, with time left in S to hold the capture.
    assume(predicted + sc.capture_timeframe + 1.0 < box_exit_time(*where, vx, vy))
    # Its path in C_free: the turning circles (radius 0.5 m) and the point 1.5 m inside S.
    meet = (where[0] + vx * predicted, where[1] + vy * predicted)
    assume(all(1.5 <= c <= 8.5 for c in (*pose[:2], *meet)))
    # Farther than the handover, where it tracks the target instead (no minimal time), by
    # more than a turn: a minimal path that turns inside the handover disc is not followed
    # (found: 0.82 m away, 2.25 s against 2.09 s).
    assume(math.dist(pose[:2], where) > PursuitConfig().handover + 2.0 * SPEC.turn_radius)
    entered, captured, _ = chase(make_pursuer('paper_open'), UnicycleState(*pose),
                                 (*where, vx, vy), predicted + sc.capture_timeframe + 1.0,
                                 'paper_open')
    # Within two steps of the minimal time: the controller re-solves from each step's state
    # and holds its command over the step, which can cost up to a step per turn of the path
    # (found: from (2, 2, 0) to a target at (4, 5) heading -2 rad at 0.28 m/s, the disc
    # entered at 4.80 s against 4.733 s, 1.3 steps).
    assert entered is not None and entered <= predicted + 2 * STEP, (entered, predicted)
    assert captured is not None and captured <= predicted + sc.capture_timeframe + 2 * STEP, (
        captured, predicted)


def test_it_goes_around_an_obstacle_to_capture():
    """Obstacle 0 lies between the robot and the target: a detour, no contact, a capture."""
    start = UnicycleState(5.0, 0.7, math.pi / 2)
    target = (5.0, 3.0, 0.12, 0.0)
    straight = brute_time(start.x, start.y, start.theta, *target, box_exit_time(*target))
    entered, captured, _ = chase(make_pursuer('paper'), start, target, 40.0, 'paper')
    assert captured is not None and captured < box_exit_time(*target)
    assert entered > straight + 1.0  # later than over the obstacle (chase: no contact)


def drive_at(p: Pursuer, s: UnicycleState, target_at, steps: int,
             scenario: str = 'paper') -> UnicycleState:
    """Drive ``p`` after a standing track at ``target_at(k)``, checking every step's arc."""
    p.target = 3
    for k in range(steps):
        t = at_step(k)
        p.set_track(TrackEstimate(3, t, *target_at(k), 0.0, 0.0))
        cmd = p.command(t, t, s)
        if scenario is not None:
            assert hit_on_the_way(scenario, s, cmd.v, cmd.w) is None
        s = moved(s, cmd.v, cmd.w)
    return s


# How close the robot comes to the point it drives to: follow_waypoints' own tolerance.
REACHED = inspect.signature(follow_waypoints).parameters['tolerance'].default


@pytest.mark.parametrize('law', LAWS)
def test_a_goal_in_an_obstacle_is_waited_for_or_met_at_the_nearest_free_point(law):
    """A target standing on obstacle 0: no route to it; wait stands, nearest_free goes near.

    The distance from the target to C_free is computed here from the geometry (GEOS's),
    independently of the controller; the robot must end within that, the inside margin and
    its waypoint tolerance of the target, without touching anything on the way.
    """
    sc = SCENARIOS['paper']
    target = (4.9, 1.75)  # in obstacle 0, off its middle (one nearest point of C_free)
    gap = free_space(sc.boundary, sc.obstacles, RHO).distance(Point(target))
    assert gap > 0.3
    ends = {blocked: drive_at(make_pursuer('paper', law=law, blocked_goal=blocked),
                              UnicycleState(6.5, 3.2, math.pi), lambda k: target, 800)
            for blocked in ('wait', 'nearest_free')}
    assert (ends['wait'].x, ends['wait'].y) == (6.5, 3.2)  # stood where it was
    end = ends['nearest_free']
    assert math.dist((end.x, end.y), target) <= gap + INSIDE_MARGIN + REACHED + 1e-6


def test_a_goal_jittering_about_an_obstacle_middle_does_not_stall_the_robot():
    """The target's estimate flips 2 mm about obstacle 0's middle every step.

    Its nearest point of C_free flips between the obstacle's far sides with it; without
    hysteresis the robot turned back and forth on the spot (it stopped 1.4 m away).
    """
    sc = SCENARIOS['paper']
    middle = (5.0, 1.6)
    gap = free_space(sc.boundary, sc.obstacles, RHO).distance(Point(middle))
    end = drive_at(make_pursuer('paper'), UnicycleState(7.0, 1.6, math.pi),
                   lambda k: (5.0, 1.6 + (0.002 if k % 2 else -0.002)), 400)
    assert math.dist((end.x, end.y), middle) <= gap + INSIDE_MARGIN + REACHED + \
        NEAR_HYSTERESIS


def test_the_nearest_free_point_it_cannot_reach_gives_way_to_one_it_can():
    """A wall splits S; the target stands in it, nearer the far side than the robot's."""
    boundary = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]
    wall = [(-1.0, 4.5), (11.0, 4.5), (11.0, 5.5), (-1.0, 5.5)]
    spec = SCENARIOS['paper'].pursuers[0]
    p = Pursuer(spec, boundary, [wall], PursuitConfig(), STEP)
    target = (5.0, 5.4)  # 0.1 m (plus the platform's margin) from the far side
    free = free_space(boundary, [wall], spec.platform_radius)
    mine = next(part for part in free.geoms if part.covers(Point(5.0, 2.0)))
    gap = mine.distance(Point(target))
    end = drive_at(p, UnicycleState(5.0, 2.0, math.pi / 2), lambda k: target, 400,
                   scenario=None)
    assert end.y < 4.5 - spec.platform_radius + 1e-9  # it stayed on its side
    assert math.dist((end.x, end.y), target) <= gap + INSIDE_MARGIN + REACHED + 1e-6


# --- Watchdogs --------------------------------------------------------------------------------

@pytest.mark.parametrize('odom_timeout', [0.25, 0.5, 2.0])
@pytest.mark.parametrize('pursuing', [False, True])
def test_stale_odometry_stops_it(odom_timeout, pursuing):
    p = make_pursuer('paper_open', odom_timeout=odom_timeout)
    p.set_plan(0.0, [(8.0, 8.0)])
    if pursuing:
        p.target = 2
    s = UnicycleState(5.0, 5.0, 0.7)
    stamp = 1.0
    for now in (stamp, stamp + odom_timeout):
        if pursuing:
            p.set_track(TrackEstimate(2, now, 8.0, 6.0, -0.1, 0.0))
        cmd = p.command(now, stamp, s)
        assert cmd.v > 0.0 and not cmd.stopped
    now = stamp + odom_timeout + STEP
    if pursuing:
        p.set_track(TrackEstimate(2, now, 8.0, 6.0, -0.1, 0.0))
    cmd = p.command(now, stamp, s)
    assert (cmd.v, cmd.w) == (0.0, 0.0) and cmd.stopped


@pytest.mark.parametrize('track_timeout', [0.5, 2.0])
def test_a_stale_track_stops_the_pursuit(track_timeout):
    p = make_pursuer('paper_open', track_timeout=track_timeout)
    p.set_plan(0.0, [(8.0, 8.0)])  # not followed while it has a target
    p.target = 2
    s = UnicycleState(5.0, 5.0, 0.7)
    cmd = p.command(1.0, 1.0, s)
    assert (cmd.v, cmd.w) == (0.0, 0.0) and cmd.stopped  # no estimate of the track at all
    p.set_track(TrackEstimate(2, 1.0, 8.0, 6.0, -0.1, 0.0))
    assert p.command(1.0 + track_timeout, 1.0 + track_timeout, s).v > 0.0
    cmd = p.command(1.0 + track_timeout + STEP, 1.0 + track_timeout + STEP, s)
    assert (cmd.v, cmd.w) == (0.0, 0.0) and cmd.stopped
    p.target = names.NO_TARGET  # back to its plan
    assert p.command(1.0 + track_timeout + STEP, 1.0 + track_timeout + STEP, s).v > 0.0
