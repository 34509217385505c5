"""The planner's upper-level decisions (coordinator.py), on scripted inputs, without rclpy.

Every rule is checked against an expectation computed here: the replan instants from the
rate in exact fractions, the pursuer with the shortest interception by the brute-force
minimum over time of test_intercept (no solver), the C-target of a hypothesis by the
closed-form distance to its segment, and a fresh coordinator for what a committed one would
have decided without its history.
"""

from fractions import Fraction
import math
from pathlib import Path
import random
import subprocess
import sys

from hypothesis import given, HealthCheck, settings, strategies as st
import pytest
from test_intercept import brute_time, V, W

from mp_msgs_py import names
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import load_scenario
from mp_planner.coordinator import Coordinator
from mp_planner.stage import PlannerConfig

SCENARIOS = {name: load_scenario(name) for name in ('paper', 'paper_open')}
STEP = 0.05  # the scenarios' simulation step
NONE = names.NO_TARGET


def make_coordinator(scenario: str = 'paper_open', replan_rate: float = 1.0,
                     hypothesis_events: int = 2, track_timeout: float = 1.5) -> Coordinator:
    """Build every coordinator of this file (the one place that knows the constructor)."""
    return Coordinator(SCENARIOS[scenario], PlannerConfig(
        replan_rate=replan_rate, hypothesis_events=hypothesis_events,
        track_timeout=track_timeout))


def at_step(k: int) -> float:
    """Return the time of step k as the wire carries it (whole nanoseconds)."""
    return round(k * STEP, 9)


def home(scenario: str) -> list[UnicycleState]:
    return [UnicycleState(p.x, p.y, p.theta) for p in SCENARIOS[scenario].pursuers]


def place(c: Coordinator, poses) -> None:
    for i, pose in enumerate(poses):
        c.set_pose(i, pose)


def moving(track_id: int, t: float, x: float, y: float, vx: float, vy: float,
           since: float = 0.0) -> TrackEstimate:
    """Return a track that was at (x, y) at time ``since``, estimated at ``t``."""
    return TrackEstimate(track_id, t, x + vx * (t - since), y + vy * (t - since), vx, vy)


def observers(decision) -> list[int]:
    return sorted(i for i, m in decision.modes.items() if m == 'observe')


def pursuing(decision) -> dict[int, int]:
    return {i: tid for i, tid in decision.targets.items() if tid != NONE}


def box_exit_time(boundary, x, y, vx, vy) -> float:
    """When (x, y) + t (vx, vy) leaves an axis-aligned box (closed form per axis)."""
    xs, ys = [p[0] for p in boundary], [p[1] for p in boundary]
    assert sorted(set(xs)) == [min(xs), max(xs)] and sorted(set(ys)) == [min(ys), max(ys)]
    times = []
    for pos, vel, lo, hi in ((x, vx, min(xs), max(xs)), (y, vy, min(ys), max(ys))):
        if vel > 0:
            times.append((hi - pos) / vel)
        elif vel < 0:
            times.append((lo - pos) / vel)
    return min(times) if times else math.inf


def segment_distance(p, a, b) -> float:
    """Distance from point p to segment ab (closed form)."""
    ax, ay = b[0] - a[0], b[1] - a[1]
    u = max(0.0, min(1.0, ((p[0] - a[0]) * ax + (p[1] - a[1]) * ay) / (ax * ax + ay * ay)))
    return math.hypot(p[0] - a[0] - u * ax, p[1] - a[1] - u * ay)


def in_c_target(point, track: TrackEstimate, sensor_radius: float, boundary) -> bool:
    """Whether ``point`` sees the rest of the track's line: the band grown by the radius.

    The band of a track with zero covariance is the 5 cm floor of the half-width.
    """
    assert track.position_cov == (0, 0, 0, 0) and track.velocity_cov == (0, 0, 0, 0)
    leave = box_exit_time(boundary, track.x, track.y, track.vx, track.vy)
    far = (track.x + track.vx * leave, track.y + track.vy * leave)
    return segment_distance(point, (track.x, track.y), far) <= 0.05 + sensor_radius + 1e-9


def last_waypoint(decision, i: int, pose: UnicycleState):
    plan = decision.plans[i]
    return plan[-1] if plan else (pose.x, pose.y)


def check_consistent(decision, n: int) -> None:
    """Check the invariants of every decision: modes, targets and plans agree."""
    assert set(decision.modes) == set(decision.targets) == set(range(n))
    for i in range(n):
        assert decision.modes[i] in ('detect', 'observe', 'pursue')
        assert (decision.modes[i] == 'pursue') == (decision.targets[i] != NONE)
        assert (i in decision.plans) == (decision.modes[i] != 'pursue')
    chased = list(pursuing(decision).values())
    assert len(chased) == len(set(chased)), f'one target, several pursuers: {decision.targets}'
    assert len(observers(decision)) <= decision.hypotheses


def test_the_coordinator_and_this_test_need_no_rclpy():
    """Imported alone (a fresh interpreter), this file and the core leave rclpy out."""
    code = ('import sys; sys.path.insert(0, sys.argv[1]); import test_coordinator, '
            'mp_planner.coordinator; print(sorted(m for m in sys.modules if m == "rclpy" '
            'or m.startswith("rclpy.")))')
    proc = subprocess.run([sys.executable, '-c', code, str(Path(__file__).parent)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == '[]'


# --- When a replan is due -----------------------------------------------------------------

@pytest.mark.parametrize('missing', range(5))
def test_nothing_is_due_before_every_pose_is_known(missing):
    c = make_coordinator()
    for i, pose in enumerate(home('paper_open')):
        if i != missing:
            c.set_pose(i, pose)
    # Events that would make a replan due at once do not, either.
    c.set_track(TrackEstimate(1, 0.0, 5.0, 2.0, 0.0, 0.1), True)
    c.set_events({1: 3, 2: 2})
    c.capture(0)
    assert not any(c.due(at_step(k)) for k in range(200))
    c.set_pose(missing, home('paper_open')[missing])
    assert c.due(at_step(200))
    assert c.modes == dict.fromkeys(range(5), 'detect')  # nothing was decided before


@pytest.mark.parametrize('rate', [0.5, 1.0, 2.0, 3.0, 7.0])
def test_replans_are_due_at_the_replan_rate(rate):
    c = make_coordinator(replan_rate=rate)
    place(c, home('paper_open'))
    steps = 200
    due = []
    for k in range(steps):
        if c.due(at_step(k)):
            c.replan(at_step(k))
            due.append(k)
    # Instants n / rate, each served by the first step at or after it (exact arithmetic).
    period, step = 1 / Fraction(rate), Fraction(STEP).limit_denominator(1000)
    expected = sorted({math.ceil(n * period / step) for n in range(int(steps * step * rate) + 1)
                       if math.ceil(n * period / step) < steps})
    assert due == expected


EVENTS = {  # name: (what happens, given the coordinator, time, pursuer of track 1; due?)
    'a new confirmed track': (
        lambda c, t, chaser: c.set_track(moving(3, t, 2, 8, 0.1, 0), True), True),
    'a partial track confirmed': (
        lambda c, t, chaser: c.set_track(moving(2, t, 8, 8, -0.1, 0), True), True),
    'a track gaining an event': (lambda c, t, chaser: c.set_events({1: 3, 2: 2}), True),
    'a new track with an event': (lambda c, t, chaser: c.set_events({1: 3, 2: 1, 4: 1}), True),
    'a capture': (lambda c, t, chaser: c.capture(chaser), True),
    'a capture by a pursuer without target': (
        lambda c, t, chaser: c.capture((chaser + 1) % 5), True),
    'a confirmed track updated': (
        lambda c, t, chaser: c.set_track(moving(1, t, 5, 2, 0, 0.1), True), False),
    'a partial track updated': (
        lambda c, t, chaser: c.set_track(moving(2, t, 8, 8, -0.1, 0), False), False),
    'the same event counts': (lambda c, t, chaser: c.set_events({1: 3, 2: 1}), False),
    'a track losing its events': (lambda c, t, chaser: c.set_events({1: 3}), False),
    'a pursuer moving': (
        lambda c, t, chaser: c.set_pose(2, UnicycleState(7.0, 3.0, 1.0)), False),
}


@pytest.mark.parametrize('event', sorted(EVENTS))
def test_a_replan_is_due_at_once_on_an_event(event):
    make_event, at_once = EVENTS[event]
    c = make_coordinator()
    place(c, home('paper_open'))
    c.set_track(moving(1, 0.0, 5, 2, 0, 0.1), True)
    c.set_track(moving(2, 0.0, 8, 8, -0.1, 0), False)
    c.set_events({1: 3, 2: 1})
    assert c.due(0.0)
    first = c.replan(0.0)
    ((chaser, tid),) = pursuing(first).items()
    assert tid == 1
    assert not any(c.due(at_step(k)) for k in range(1, 7))
    make_event(c, at_step(7), chaser)
    assert c.due(at_step(7)) is at_once
    if at_once:
        c.replan(at_step(7))
    assert not any(c.due(at_step(k)) for k in range(8, 20))  # once, then on the rate
    assert c.due(at_step(20))


# --- Pursuit: who goes after a confirmed track ----------------------------------------------

def interception_times(poses, track: TrackEstimate, boundary) -> list[float]:
    """Return each pursuer's brute-force minimum over time of the interception condition."""
    horizon = box_exit_time(boundary, track.x, track.y, track.vx, track.vy)
    return [brute_time(p.x, p.y, p.theta, track.x, track.y, track.vx, track.vy, horizon)
            for p in poses]


def test_the_brute_force_models_these_pursuers():
    for sc in SCENARIOS.values():
        assert {(p.v_max, p.w_max) for p in sc.pursuers} == {(V, W)}


positions = st.floats(0.5, 9.5)
headings = st.floats(-math.pi, math.pi)


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(thetas=st.lists(headings, min_size=5, max_size=5), x=positions, y=positions,
       heading=headings, speed=st.floats(0.05, 0.3))
def test_a_confirmed_track_gets_the_fastest_interceptor(thetas, x, y, heading, speed):
    sc = SCENARIOS['paper_open']
    poses = [UnicycleState(p.x, p.y, th) for p, th in zip(home('paper_open'), thetas)]
    c = make_coordinator()
    place(c, poses)
    track = TrackEstimate(9, 2.0, x, y, speed * math.cos(heading), speed * math.sin(heading))
    c.set_track(track, True)
    decision = c.replan(2.0)
    check_consistent(decision, 5)
    times = interception_times(poses, track, sc.boundary)
    chosen = pursuing(decision)
    if all(math.isinf(t) for t in times):
        assert chosen == {}  # nobody can catch it before it leaves S
        return
    assert list(chosen.values()) == [9]
    (i,) = chosen
    assert times[i] <= min(times) + 1e-6, f'pursuer_{i} ({times[i]:.3f} s), times {times}'


def test_a_stationary_confirmed_track_gets_the_fastest_interceptor():
    poses = home('paper_open')
    c = make_coordinator()
    place(c, poses)
    track = TrackEstimate(1, 0.0, 7.0, 5.0, 0.0, 0.0)
    c.set_track(track, True)
    chosen = pursuing(c.replan(0.0))
    times = [brute_time(p.x, p.y, p.theta, 7.0, 5.0, 0.0, 0.0, 60.0) for p in poses]
    assert list(chosen.values()) == [1]
    assert times[next(iter(chosen))] <= min(times) + 1e-6


@pytest.mark.parametrize('seed', range(4))
def test_one_pursuer_per_target_kept_until_captured(seed):
    sc = SCENARIOS['paper_open']
    rng = random.Random(seed)
    poses = [UnicycleState(p.x, p.y, rng.uniform(-math.pi, math.pi)) for p in sc.pursuers]
    lines = {tid: (rng.uniform(3, 7), rng.uniform(3, 7), rng.uniform(-0.15, 0.15),
                   rng.uniform(-0.15, 0.15)) for tid in (4, 6)}
    c = make_coordinator()
    place(c, poses)
    for tid, line in lines.items():
        c.set_track(moving(tid, 1.0, *line), True)
    first = c.replan(1.0)
    check_consistent(first, 5)
    # Greedy in track order: the first track the fastest of all, the second of the rest.
    times = {tid: interception_times(poses, moving(tid, 1.0, *line), sc.boundary)
             for tid, line in lines.items()}
    by_track = {tid: i for i, tid in pursuing(first).items()}
    assert sorted(by_track) == [4, 6]
    assert times[4][by_track[4]] <= min(times[4]) + 1e-6
    rest = [t for i, t in enumerate(times[6]) if i != by_track[4]]
    assert times[6][by_track[6]] <= min(rest) + 1e-6
    # Another pursuer now next to track 4, just behind it and facing it: the assignment stays.
    t = 2.0
    x, y, vx, vy = lines[4]
    now = moving(4, t, x, y, vx, vy)
    free = next(i for i in range(5) if i not in by_track.values())
    heading = math.atan2(vy, vx)
    poses[free] = UnicycleState(now.x - 0.3 * math.cos(heading), now.y - 0.3 * math.sin(heading),
                                heading)
    place(c, poses)
    for tid, line in lines.items():
        c.set_track(moving(tid, t, *line), True)
    times_now = interception_times(poses, now, sc.boundary)
    assert times_now[free] < times_now[by_track[4]] - 1.0  # from scratch it would go
    kept = c.replan(t)
    assert {tid: i for i, tid in pursuing(kept).items()} == by_track
    # The capture frees the pursuer; the captured track, still published, is not pursued.
    assert c.capture(by_track[4]) == 4
    assert c.capture(by_track[4]) is None  # it has nothing left to capture
    for tid, line in lines.items():
        c.set_track(moving(tid, 2.05, *line), True)
    assert c.due(2.05)
    after = c.replan(2.05)
    check_consistent(after, 5)
    assert pursuing(after) == {by_track[6]: 6}
    assert after.modes[by_track[4]] == 'detect'
    for k in range(1, 4):  # nor later, on the rate
        for tid, line in lines.items():
            c.set_track(moving(tid, 2.05 + k, *line), True)
        assert 4 not in pursuing(c.replan(2.05 + k)).values()


def test_a_capture_by_a_pursuer_that_was_not_chasing_frees_the_chaser():
    poses = home('paper_open')
    c = make_coordinator()
    place(c, poses)
    c.set_track(moving(4, 1.0, 5.0, 5.0, 0.1, 0.0), True)
    c.set_track(moving(6, 1.0, 2.0, 8.0, 0.0, -0.1), True)
    chaser = {tid: i for i, tid in pursuing(c.replan(1.0)).items()}
    bystander = next(i for i in range(5) if i not in chaser.values())
    # It catches track 4's target at t = 3 where track 4 is predicted: (5.2, 5.0), 3 cm off.
    assert c.capture(bystander, (3.0, 5.2, 5.03)) == 4
    for tid, line in ((4, (5.0, 5.0, 0.1, 0.0)), (6, (2.0, 8.0, 0.0, -0.1))):
        c.set_track(moving(tid, 3.05, *line), True)
    after = c.replan(3.05)
    assert pursuing(after) == {chaser[6]: 6}
    assert after.modes[chaser[4]] == 'detect'
    # A capture far from every confirmed track names none, and frees nobody.
    assert c.capture(bystander, (3.1, 9.0, 1.0)) is None
    assert c.assigned == {chaser[6]: 6}


@pytest.mark.parametrize('timeout', [0.5, 1.5, 4.0])
def test_a_lost_track_frees_its_pursuer(timeout):
    c = make_coordinator(track_timeout=timeout)
    place(c, home('paper_open'))
    c.set_track(moving(5, 0.0, 5.0, 5.0, 0.1, 0.05), True)  # never updated again
    (i,) = pursuing(c.replan(0.0))
    last = round(timeout / STEP)
    for k in range(1, last + 1):  # updated no longer ago than the timeout: still pursued
        assert pursuing(c.replan(at_step(k))) == {i: 5}
    freed = c.replan(at_step(last + 1))
    check_consistent(freed, 5)
    assert pursuing(freed) == {}
    assert freed.modes[i] == 'detect'
    c.set_track(moving(5, at_step(last + 2), 5.0, 5.0, 0.1, 0.05), True)  # back: a new track
    assert c.due(at_step(last + 2))
    assert list(pursuing(c.replan(at_step(last + 2))).values()) == [5]


# --- Observation of hypothesised tracks ----------------------------------------------------

# (x, y, vx, vy) at t = 1 s of lines that some sensor of each scenario goes to observe.
OBSERVED_LINES = [(9.5, 6.5, -0.15, 0.05), (0.5, 3.0, 0.2, 0.08), (6.0, 9.5, 0.02, -0.2)]


@pytest.mark.parametrize('scenario', sorted(SCENARIOS))
@pytest.mark.parametrize('line', OBSERVED_LINES)
@pytest.mark.parametrize('hypothesis_events', [2, 3])
def test_a_hypothesised_track_gets_exactly_one_observer(scenario, line, hypothesis_events):
    sc = SCENARIOS[scenario]
    track = TrackEstimate(7, 1.0, *line)
    below = make_coordinator(scenario, hypothesis_events=hypothesis_events)
    place(below, home(scenario))
    below.set_track(track, False)
    below.set_events({7: hypothesis_events - 1})
    fewer = below.replan(1.0)
    check_consistent(fewer, 5)
    assert fewer.hypotheses == 0 and observers(fewer) == []
    c = make_coordinator(scenario, hypothesis_events=hypothesis_events)
    place(c, home(scenario))
    c.set_track(track, False)
    c.set_events({7: hypothesis_events})
    decision = c.replan(1.0)
    check_consistent(decision, 5)
    assert decision.hypotheses == 1
    assert pursuing(decision) == {}
    (i,) = observers(decision)
    end = last_waypoint(decision, i, home(scenario)[i])
    assert in_c_target(end, track, sc.pursuers[i].sensor_radius, sc.boundary), (i, end)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(scenario=st.sampled_from(sorted(SCENARIOS)),
       lines=st.lists(st.tuples(positions, positions, headings, st.floats(0.05, 0.3)),
                      min_size=1, max_size=2))
def test_observers_go_into_the_c_target_of_a_track(scenario, lines):
    sc = SCENARIOS[scenario]
    tracks = [TrackEstimate(tid, 1.0, x, y, s * math.cos(h), s * math.sin(h))
              for tid, (x, y, h, s) in enumerate(lines)]
    c = make_coordinator(scenario)
    place(c, home(scenario))
    for track in tracks:
        c.set_track(track, False)
    c.set_events(dict.fromkeys(range(len(tracks)), 2))
    decision = c.replan(1.0)
    check_consistent(decision, 5)
    assert decision.hypotheses == len(tracks)
    for i in observers(decision):
        end = last_waypoint(decision, i, home(scenario)[i])
        seen = [t.track_id for t in tracks
                if in_c_target(end, t, sc.pursuers[i].sensor_radius, sc.boundary)]
        assert seen, f'pursuer_{i} observes, but its plan ends at {end}, in no C-target'


def test_an_observer_stays_committed_until_its_track_gains_an_event():
    line = (9.5, 6.5, -0.15, 0.05)

    def decide(c, t, poses, events):
        place(c, poses)
        c.set_track(moving(7, t, *line, since=1.0), False)
        c.set_events({7: events})
        return c.replan(t)
    poses = home('paper_open')
    c = make_coordinator()
    (observer,) = observers(decide(c, 1.0, poses, 2))
    # The observer is moved: from scratch another sensor would now be sent.
    poses[observer] = UnicycleState(3.0, 5.5, 0.0)
    fresh = observers(decide(make_coordinator(), 2.0, poses, 2))
    assert fresh and fresh != [observer]
    # Committed: the same observer, for every replan while the count stays.
    for t in (2.0, 3.0, 4.0):
        assert observers(decide(c, t, poses, 2)) == [observer]
    # The track gains an event: the commitment ends, the choice is made afresh.
    after = observers(decide(c, 4.05, poses, 3))
    assert after == observers(decide(make_coordinator(), 4.05, poses, 3)) != [observer]


def test_a_lost_partial_track_frees_its_observer():
    c = make_coordinator(track_timeout=1.5)
    place(c, home('paper_open'))
    c.set_track(TrackEstimate(7, 1.0, 9.5, 6.5, -0.15, 0.05), False)
    c.set_events({7: 2})
    (observer,) = observers(c.replan(1.0))
    assert observers(c.replan(2.5)) == [observer]
    gone = c.replan(2.55)
    assert gone.hypotheses == 0 and observers(gone) == []
    assert gone.modes[observer] == 'detect'


# --- Every decision, over random scripts --------------------------------------------------

ops = st.one_of(
    st.tuples(st.just('track'), st.integers(0, 3), st.booleans(), positions, positions,
              headings, st.floats(0.05, 0.3)),
    st.tuples(st.just('events'), st.dictionaries(st.integers(0, 3), st.integers(0, 4))),
    st.tuples(st.just('capture'), st.integers(0, 4)),
    st.tuples(st.just('pose'), st.integers(0, 4), positions, positions, headings),
)


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(script=st.lists(st.tuples(ops, st.integers(0, 40)), min_size=4, max_size=10))
def test_every_decision_follows_the_rules(script):
    """Scripted inputs, each followed by some steps, replans whenever due: the rules hold.

    Tracked alongside, from the inputs alone: which tracks are confirmed and fresh, captured,
    and hypothesised; a pursuer keeps its target until that target is captured or lost.
    """
    timeout, boundary = 1.5, SCENARIOS['paper_open'].boundary
    c = make_coordinator(track_timeout=timeout)
    poses = home('paper_open')
    place(c, poses)
    k, stamps, confirmed, captured, events = 0, {}, set(), set(), {}
    lines = {}
    previous = dict.fromkeys(range(5), NONE)
    for op, wait in script:
        t = at_step(k)
        if op[0] == 'track':
            _, tid, conf, x, y, h, s = op
            conf = conf or tid in confirmed  # the tracker never demotes a track
            lines[tid] = TrackEstimate(tid, t, x, y, s * math.cos(h), s * math.sin(h))
            c.set_track(lines[tid], conf)
            stamps[tid] = t
            if conf:
                confirmed.add(tid)
        elif op[0] == 'events':
            events = dict(op[1])
            c.set_events(events)
        elif op[0] == 'capture':
            track = c.capture(op[1])
            assert track == (previous[op[1]] if previous[op[1]] != NONE else None)
            if track is not None:
                captured.add(track)
                previous[op[1]] = NONE
        elif op[0] == 'pose':
            poses[op[1]] = UnicycleState(*op[2:])
            c.set_pose(op[1], poses[op[1]])
        for _ in range(wait + 1):  # this step, and ``wait`` more
            t = at_step(k)
            k += 1
            if not c.due(t):
                continue
            d = c.replan(t)
            check_consistent(d, 5)
            fresh = {tid for tid, s in stamps.items() if t - s <= timeout}
            for i, tid in pursuing(d).items():
                assert tid in confirmed & fresh and tid not in captured, (i, tid)
                # A free pursuer takes a new target; a pursuer keeps its own.
                assert previous[i] in (NONE, tid) or previous[i] not in fresh \
                    or previous[i] in captured, (i, previous[i], tid)
            for i, tid in previous.items():
                if tid != NONE and tid in fresh and tid not in captured:
                    assert d.targets[i] == tid, f'pursuer_{i} dropped track_{tid}'
            hyps = [tid for tid in fresh - confirmed if events.get(tid, 0) >= 2 and box_exit_time(
                boundary, *lines[tid].at(t), lines[tid].vx, lines[tid].vy) > 0]
            assert d.hypotheses == len(hyps)
            previous = dict(d.targets)
