"""The planner's upper-level rules (assignment.py) against direct computations."""


import numpy as np
import pytest

from mp_msgs_py.domain import TrackEstimate
from mp_msgs_py.hypothesis import hypothesis_band
from mp_msgs_py.scenario import load_scenario
from mp_msgs_py.workspace import exit_time, free_space
from mp_planner.assignment import (
    pick_pursuer,
    plan_free_pursuers,
    PursuerInfo,
    seen_by,
)
from mp_planner.channel import Weights
from mp_pursuit.intercept import solve

SC = load_scenario('paper_open')
BOUNDARY = np.asarray(SC.boundary)
FREE = free_space(SC.boundary, SC.obstacles, SC.pursuers[0].platform_radius)


def info(x, y, theta=0.0, r=1.0):
    return PursuerInfo(x, y, theta, r, 0.5, 1.0)


def test_pick_pursuer_takes_the_shortest_interception():
    rng = np.random.default_rng(2)
    for _ in range(30):
        pursuers = {i: info(*rng.uniform(1, 9, 2), rng.uniform(-3, 3)) for i in range(4)}
        track = TrackEstimate(0, 0.0, *rng.uniform(2, 8, 2), *rng.uniform(-0.2, 0.2, 2))
        horizon = exit_time(BOUNDARY, track.x, track.y, track.vx, track.vy)
        times = {i: solve(p.x, p.y, p.theta, 0.5, 1.0, track.x, track.y, track.vx, track.vy,
                          horizon).time for i, p in pursuers.items()}
        best, t = pick_pursuer(track, pursuers, SC.boundary)
        assert t == pytest.approx(min(times.values()))
        assert times[best] == pytest.approx(t)


def test_seen_by_uses_the_disc_and_margin():
    pursuers = {0: info(5.0, 5.0, r=1.0), 1: info(8.0, 8.0, r=1.0)}
    tracks = [TrackEstimate(7, 0.0, 6.2, 5.0, 0.1, 0.0)]
    assert seen_by(pursuers, tracks) == {0: {7}, 1: set()}
    assert seen_by(pursuers, tracks, margin=0.0) == {0: set(), 1: set()}


def test_one_observer_per_track_and_not_the_one_that_sees_it():
    track = TrackEstimate(1, 0.0, 1.0, 8.0, 0.15, 0.0)
    hyp = hypothesis_band(track, SC.boundary)
    near = {0: info(5.0, 6.5), 1: info(6.0, 6.5)}  # both a short way from the line y = 8
    everyone = [near[0], near[1]]
    w = Weights(5.0, 1.0, 1.0)
    plans = plan_free_pursuers(BOUNDARY, FREE, near, everyone, [hyp], 2, w)
    credited = [i for i, p in plans.items() if 1 in p.channel.credited]
    assert len(credited) == 1  # the track is credited once
    # The one whose disc already covers the track gets no credit: the other goes.
    plans = plan_free_pursuers(BOUNDARY, FREE, near, everyone, [hyp], 2, w,
                               seeing={credited[0]: {1}})
    assert [i for i, p in plans.items() if 1 in p.channel.credited] == \
        [1 - credited[0]]
    # A committed observer keeps its track even if the other would be credited first.
    plans = plan_free_pursuers(BOUNDARY, FREE, near, everyone, [hyp], 2, w,
                               committed={1 - credited[0]: 1})
    assert [i for i, p in plans.items() if 1 in p.channel.credited] == [1 - credited[0]]
