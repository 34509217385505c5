"""The clairvoyant bounds: leg times against brute force, the assignment against enumeration."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from mp_bringup.bounds import assignment_bound, entry_bound, LegSolver, target_lines
from mp_bringup.suites import build_scenario, Family, scenario_tree
from mp_msgs_py.scenario import load_scenario, ScriptedTarget
from mp_pursuit.intercept import path_length


def _brute_meet(spec, x, y, theta, start, line, step=1e-3):
    """Return the first grid time the turn-then-straight path fits (no obstacles)."""
    r = spec.v_max / spec.w_max
    t = np.arange(0.0, line.t_exit - start, step)
    px = line.x + line.vx * (start + t - line.t_enter)
    py = line.y + line.vy * (start + t - line.t_enter)
    length = np.minimum(path_length(x, y, theta, r, 1, px, py)[0],
                        path_length(x, y, theta, r, -1, px, py)[0])
    ok = np.nonzero(length <= spec.v_max * t)[0]
    return start + t[ok[0]] if len(ok) else None


def _open_family(**kw) -> Family:
    sc = load_scenario('paper_open')
    return Family('test', boundary=tuple(sc.boundary), obstacles=(), **kw)


def test_leg_times_in_the_open_match_a_brute_force_scan():
    fam = _open_family(rate=0.2, max_count=4, t_end=20.0)
    checked = 0
    for seed in range(6):
        sc = build_scenario(scenario_tree(fam, seed, fam.poses))
        solver = LegSolver(sc)
        for line in target_lines(sc):
            for p in sc.pursuers:
                got = solver.meet(p, p.x, p.y, p.theta, line.t_enter, line)
                want = _brute_meet(p, p.x, p.y, p.theta, line.t_enter, line)
                if want is None:
                    assert got is None or got[0] > line.t_exit - 2e-3
                    continue
                checked += 1
                assert got is not None and got[0] == pytest.approx(want, abs=2e-3)
                # At the target, or (near the boundary, outside C_free) within capture range.
                gap = math.hypot(*np.subtract(got[1:], line.at(got[0])))
                assert gap < 1e-6 or gap <= sc.capture_threshold
    assert checked > 20


def test_an_obstacle_never_makes_a_leg_faster_and_the_route_fits():
    """A wall between a pursuer and a target: the leg waits for a route around it."""
    base = load_scenario('paper_open')
    wall = ((4.8, 1.0), (5.2, 1.0), (5.2, 9.0), (4.8, 9.0))
    p = dataclasses.replace(base.pursuers[0], x=2.0, y=5.0, theta=0.0)
    target = ScriptedTarget(0.0, 10.0, 5.0, math.pi, 0.05)
    open_sc = dataclasses.replace(base, pursuers=(p,), k_coverage=1, targets=dataclasses.replace(
        base.targets, scripted=(target,), random=None))
    walled = dataclasses.replace(open_sc, obstacles=(wall,))
    line = target_lines(open_sc)[0]
    free = LegSolver(open_sc).meet(p, p.x, p.y, p.theta, 0.0, line)
    blocked = LegSolver(walled).meet(p, p.x, p.y, p.theta, 0.0, line)
    assert free is not None and blocked is not None
    # Around the wall's end (platform radius 0.177 m off it) and back: a lower bound.
    corner = (5.0, 9.0 + 0.177)
    around = math.dist((p.x, p.y), corner) + math.dist(corner, blocked[1:])
    assert blocked[0] > free[0] + 1.0
    assert around <= p.v_max * blocked[0] + 0.05  # the route it found fits in the time
    assert blocked[0] <= (around + 1.0) / p.v_max  # and it is not much slower than needed


def _enumerate(sc, solver) -> int:
    """Return the most targets captured over every assignment and order (brute force)."""
    lines = target_lines(sc)
    n = len(sc.pursuers)
    dwell = sc.capture_timeframe
    best = 0
    for owner in itertools.product(range(-1, n), repeat=len(lines)):
        total = 0
        for i in range(n):
            mine = [line for line, o in zip(lines, owner) if o == i]
            most = 0
            for order in itertools.permutations(mine):
                spec = sc.pursuers[i]
                x, y, th, t = spec.x, spec.y, spec.theta, 0.0
                ok = 0
                for line in order:
                    m = solver.meet(spec, x, y, th, t, line)
                    if m is None:
                        break
                    ok += 1
                    t, x, y, th = m[0] + dwell, m[1], m[2], line.heading
                most = max(most, ok if ok == len(order) else 0)
            total += most
        best = max(best, total)
    return best


def test_the_assignment_is_the_best_over_every_assignment_and_order():
    fam = _open_family(radii=(1.5, 1.0), poses=((3.0, 3.0, 0.0), (7.0, 7.0, math.pi)),
                       rate=0.15, max_count=3, t_end=30.0)
    seen = set()
    for seed in range(8):
        sc = build_scenario(scenario_tree(fam, seed, fam.poses))
        solver = LegSolver(sc)
        got = assignment_bound(sc, solver)
        assert len(got.captured) == _enumerate(sc, solver), seed
        # Its legs are real: each pursuer's targets in order of capture, legs that fit.
        for i in range(len(sc.pursuers)):
            legs = sorted((leg for leg in got.legs if leg.pursuer == i), key=lambda g: g.meet)
            assert all(b.start >= a.meet for a, b in zip(legs, legs[1:]))
        entry = entry_bound(sc, solver)
        assert set(entry.captured) >= {leg.target for leg in got.legs
                                       if leg.start == target_lines(sc)[leg.target].t_enter
                                       and not any(g.pursuer == leg.pursuer and g.meet <
                                                   leg.meet for g in got.legs)}
        seen.add((len(target_lines(sc)), len(got.captured)))
    # The search met three targets at once, and cases where not all can be taken.
    assert any(n == 3 for n, _ in seen) and any(c < n for n, c in seen)
