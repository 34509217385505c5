"""The catch strategy's rules, on scripted inputs, without rclpy."""

import itertools
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest
from test_intercept import brute_time

from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import load_scenario
from mp_planner.assignment import (
    assign_by_time,
    interception_time,
    InterceptionTimes,
    PursuerInfo,
)
from mp_planner.coordinator import Coordinator
from mp_planner.coverage import track_coverage
from mp_planner.stage import PlannerConfig

SC = load_scenario('paper_open')
TIGHT = (1e-4, 0.0, 0.0, 1e-4)  # a well-fitted line's velocity covariance: 1 cm/s
LOOSE = (0.04, 0.0, 0.0, 0.04)  # 20 cm/s: one or two detections' worth


def make(**kwargs) -> Coordinator:
    c = Coordinator(SC, PlannerConfig(strategy='catch', **kwargs))
    for i, p in enumerate(SC.pursuers):
        c.set_pose(i, UnicycleState(p.x, p.y, p.theta))
    return c


def track(tid, x, y, vx, vy, t=0.0, vcov=TIGHT) -> TrackEstimate:
    return TrackEstimate(tid, t, x, y, vx, vy, (1e-4, 0.0, 0.0, 1e-4), vcov)


def pursued(decision) -> dict[int, int]:
    return {i: tid for i, tid in decision.targets.items() if tid >= 0}


@settings(max_examples=150, deadline=None)
@given(st.integers(1, 4), st.integers(1, 4),
       st.lists(st.one_of(st.floats(1.0, 60.0), st.just(math.inf)), min_size=16,
                max_size=16))
def test_assignment_catches_the_most_then_the_fastest(n_p, n_t, values):
    pursuers, tracks = list(range(n_p)), list(range(10, 10 + n_t))
    times = {(i, tid): values[4 * a + b] for a, i in enumerate(pursuers)
             for b, tid in enumerate(tracks)}
    got = assign_by_time(pursuers, tracks, times)
    assert len({i for i, _ in got}) == len(got) == len({tid for _, tid in got})
    assert all(math.isfinite(times[pair]) for pair in got)
    # Brute force over every partial matching.
    best = (0, 0.0)
    for k in range(min(n_p, n_t) + 1):
        for ps in itertools.permutations(pursuers, k):
            for ts in itertools.combinations(tracks, k):
                pairs = list(zip(ps, ts))
                if all(math.isfinite(times[p]) for p in pairs):
                    score = (len(pairs), -sum(times[p] for p in pairs))
                    best = max(best, score)
    assert (len(got), -sum(times[p] for p in got)) == pytest.approx(best)


class Reads(dict):
    """A table of times that remembers which pairs were read."""

    def __init__(self, *args):
        super().__init__(*args)
        self.read = set()

    def __getitem__(self, pair):
        self.read.add(pair)
        return super().__getitem__(pair)


def test_assignment_reads_only_its_own_pairs():
    times = Reads({(i, tid): float(1 + i + tid) for i in range(4) for tid in range(10, 14)})
    times[(3, 13)] = math.inf
    assign_by_time([0, 3], [11, 13], times)
    assert times.read == {(0, 11), (0, 13), (3, 11), (3, 13)}


def test_interception_times_are_solved_when_first_asked():
    rng = np.random.default_rng(4)
    pursuers = {i: PursuerInfo(*rng.uniform(1, 9, 2), rng.uniform(-3, 3), 1.0, 0.5, 1.0)
                for i in range(5)}
    tracks = {tid: track(tid, *rng.uniform(2, 8, 2), *rng.uniform(-0.2, 0.2, 2))
              for tid in (7, 8, 9)}
    times = InterceptionTimes(tracks, pursuers, SC.boundary)
    assert times.solved() == 0
    assert (4, 9) in times and (5, 9) not in times and (4, 6) not in times
    for pair in [(0, 7), (4, 9), (0, 7), (2, 8)]:
        assert times[pair] == interception_time(tracks[pair[1]], pursuers[pair[0]],
                                                SC.boundary)
    assert times.solved() == 3  # each pair once
    with pytest.raises(KeyError):
        times[(0, 6)]


def test_a_tight_partial_track_is_pursued_at_once_by_the_fastest():
    c = make()
    line = track(3, 5.0, 9.0, 0.0, -0.2)
    c.set_track(line, confirmed=False)
    c.set_events({3: 1})
    decision = c.replan(0.0)
    (chaser, tid), = pursued(decision).items()
    assert tid == 3 and decision.modes[chaser] == 'pursue'
    times = [brute_time(p.x, p.y, p.theta, 5.0, 9.0, 0.0, -0.2, 45.0) for p in SC.pursuers]
    assert times[chaser] <= min(times) + 1e-6


@pytest.mark.parametrize('events,vcov,expected', [
    (0, TIGHT, False),   # tentative: no event yet
    (1, LOOSE, False),   # an event, but the line is not tight: maybe clutter
    (1, TIGHT, True),
])
def test_only_a_tight_line_with_an_event_is_pursued(events, vcov, expected):
    c = make()
    c.set_track(track(3, 5.0, 9.0, 0.0, -0.2, vcov=vcov), confirmed=False)
    c.set_events({3: events} if events else {})
    assert (3 in pursued(c.replan(0.0)).values()) is expected


def test_two_tracks_one_fast_pursuer_the_assignment_is_joint():
    # Pursuer 0 is the fastest for both tracks; one by one (in id order) it would take the
    # first, leaving the second to a slow one; jointly the total is smaller.
    c = make()
    lines = {1: (2.0, 9.5, 0.0, -0.05), 2: (9.0, 5.0, -0.05, 0.0)}
    for tid, (x, y, vx, vy) in lines.items():
        c.set_track(track(tid, x, y, vx, vy), confirmed=True)
    c.set_events({1: 3, 2: 3})
    chosen = pursued(c.replan(0.0))
    assert sorted(chosen.values()) == [1, 2]
    ps = SC.pursuers
    t = {(i, tid): brute_time(ps[i].x, ps[i].y, ps[i].theta, *lines[tid], 60.0)
         for i in range(len(ps)) for tid in lines}
    total = sum(t[(i, tid)] for i, tid in chosen.items())
    best = min(t[(a, 1)] + t[(b, 2)] for a in range(len(ps)) for b in range(len(ps)) if a != b)
    assert total <= best + 1e-3


def test_the_others_are_re_placed_for_coverage_when_one_leaves():
    c = make(detection='station', station_weight=100.0)
    c.set_track(track(3, 5.0, 9.0, 0.0, -0.2), confirmed=True)
    c.set_events({3: 3})
    decision = c.replan(0.0)
    chaser = next(iter(pursued(decision)))
    before = [(p.x, p.y) for p in SC.pursuers]
    radii = [p.sensor_radius for p in SC.pursuers]
    others = [i for i in range(len(before)) if i != chaser]
    moved = [i for i in others if decision.plans.get(i)]
    assert moved, 'nobody re-placed'
    # Each plan's end, alone moved, raises the coverage of the team without the chaser.
    for i in moved:
        goal = decision.plans[i][-1]
        rest = [before[j] for j in others]
        r = [radii[j] for j in others]
        k = others.index(i)
        old = track_coverage(SC.boundary, rest, r, 1, tol=1e-6)
        rest[k] = goal
        assert track_coverage(SC.boundary, rest, r, 1, tol=1e-6) > old


def test_a_freed_pursuer_takes_over_when_much_faster():
    c = make(reassign_gain=2.0)
    c.set_track(track(3, 8.5, 9.5, 0.0, -0.1), confirmed=True)
    c.set_events({3: 3})
    first = pursued(c.replan(0.0))
    (chaser, _), = first.items()
    # Everyone else is busy far away; then one becomes free right next to the target.
    near = next(i for i in range(5) if i != chaser)
    c.set_pose(near, UnicycleState(8.5, 8.0, math.pi / 2))
    c.set_track(track(3, 8.5, 9.4, 0.0, -0.1, t=1.0), confirmed=True)
    after = pursued(c.replan(1.0))
    assert after == {near: 3}


def test_patrol_strips_split_s_and_legs_turn_at_the_ends():
    from shapely.geometry import LineString

    from mp_planner.cspace import planning_free_space
    from mp_planner.patrol import Patrol, REACHED, strip_of
    sc = load_scenario('paper')
    rho = max(p.platform_radius for p in sc.pursuers)
    free = planning_free_space(sc.boundary, sc.obstacles, rho)
    patrol = Patrol(free)
    where = {i: (p.x, p.y) for i, p in enumerate(sc.pursuers)}
    plans = patrol.plans(where, [0, 1, 2, 3, 4])
    x0, _, x1, _ = free.bounds
    strips = sorted(leg.strip for leg in patrol.legs.values())
    assert strips[0][0] == pytest.approx(x0) and strips[-1][1] == pytest.approx(x1)
    assert all(a[1] == pytest.approx(b[0]) for a, b in zip(strips, strips[1:]))
    # In the order of x: nobody crosses another's strip to reach its own.
    by_x = sorted(where, key=lambda i: where[i][0])
    assert [strip_of(0.5 * sum(patrol.legs[i].strip), patrol.legs) for i in by_x] == by_x
    for i, waypoints in plans.items():
        path = LineString([where[i], *waypoints])
        assert free.buffer(1e-6).covers(path), i  # around the obstacles
        assert waypoints[-1] in patrol.legs[i].ends
    # At a leg's end it turns back.
    i = 2
    end = patrol.legs[i].ends[patrol.legs[i].to]
    before = patrol.legs[i].to
    patrol.plans({**where, i: (end[0], end[1] - 0.5 * REACHED)}, [0, 1, 2, 3, 4])
    assert patrol.legs[i].to == 1 - before
    # One leaves to pursue: four strips, cut anew.
    patrol.plans(where, [0, 2, 3, 4])
    assert len(patrol.legs) == 4 and 1 not in patrol.legs


def test_catch_patrols_when_nothing_is_pursued():
    c = make()
    decision = c.replan(0.0)
    assert all(m == 'detect' for m in decision.modes.values())
    assert all(decision.plans[i] for i in range(5))  # everyone moves


@pytest.mark.parametrize('field,param,expected', [
    (None, '', 'catch'),          # a scenario that names none plays the default
    ('paper', '', 'paper'),       # the shipped Section V scenario names the paper's method
    ('paper', 'catch', 'catch'),  # the node parameter overrides the scenario
    (None, 'greedy', 'greedy'),
])
def test_the_strategy_comes_from_the_parameter_then_the_scenario(field, param, expected):
    import yaml

    from mp_msgs_py.scenario import parse_scenario, scenario_path
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree.pop('strategy', None)
    if field is not None:
        tree['strategy'] = field
    sc = parse_scenario(tree)
    assert Coordinator(sc, PlannerConfig(strategy=param)).strategy == expected


def test_a_bad_strategy_in_a_scenario_is_one_clear_error():
    import yaml

    from mp_msgs_py.scenario import parse_scenario, scenario_path, ScenarioError
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['strategy'] = 'charge'
    with pytest.raises(ScenarioError, match='strategy: must be one of catch, paper'):
        parse_scenario(tree, 'x.yaml')


def test_the_shipped_scenarios_play_the_papers_method():
    assert load_scenario('paper').strategy == 'paper'
    assert load_scenario('paper_open').strategy == 'paper'
