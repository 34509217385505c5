"""The planner's cell cache: the same plans as without it, and bounded."""

import numpy as np

from mp_msgs_py.scenario import load_scenario
from mp_planner.channel import Weights
from mp_planner.cspace import free_space
from mp_planner.replan import CellCache, plan_detection, PursuerState, TrackHypothesis


def test_cached_plans_equal_fresh_ones():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    boundary = np.asarray(sc.boundary)
    pursuers = [PursuerState(p.x, p.y, p.sensor_radius) for p in sc.pursuers]
    tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.1)]
    cache = CellCache()
    for i in range(len(pursuers)):  # one at a time, as the coordinator plans
        cached = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage, Weights(),
                                movable=[i], cache=cache)
        fresh = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage, Weights(),
                               movable=[i])
        assert [(p.channel, p.waypoints) for p in cached] == \
            [(p.channel, p.waypoints) for p in fresh]
    distinct = len({p.sensor_radius for p in pursuers})
    assert (cache.misses, cache.hits) == (distinct, len(pursuers) - distinct)


def test_cache_keeps_the_last_used_entries():
    cache = CellCache(size=2)
    made = []

    def make(key):
        made.append(key)
        return key
    for key in ('a', 'b', 'a', 'c', 'a', 'b'):
        assert cache.get(key, lambda key=key: make(key)) == key
    assert made == ['a', 'b', 'c', 'b']  # 'b' was evicted by 'c', 'a' kept by its use


def test_the_sensors_entry_follows_the_pursuers():
    # One cache over pursuers that move between calls (replans): every plan equals a fresh
    # one, and the sensors' coverage is computed once per set of positions.
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    boundary = np.asarray(sc.boundary)
    tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.1)]
    cache, made = CellCache(), []
    sensors = cache.sensors
    cache.sensors = lambda key, make: sensors(key, lambda: made.append(key) or make())
    for step in range(3):
        pursuers = [PursuerState(p.x + 0.2 * step, p.y, p.sensor_radius) for p in sc.pursuers]
        for i in range(len(pursuers)):
            cached = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage,
                                    Weights(), movable=[i], cache=cache)
            fresh = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage,
                                   Weights(), movable=[i])
            assert [(p.channel, p.waypoints) for p in cached] == \
                [(p.channel, p.waypoints) for p in fresh]
    assert len(made) == 3


def _paper_inputs():
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    pursuers = [PursuerState(p.x, p.y, p.sensor_radius) for p in sc.pursuers]
    return sc, free, np.asarray(sc.boundary), pursuers


def test_a_pursuers_last_plans_are_kept_by_all_their_inputs():
    # The same call again is answered from the cache (equal to a fresh plan); a change to
    # any input (another pursuer moved, a hypothesis, k, the weights, the quadrature) is
    # planned anew, and a call four others have followed is no longer kept.
    sc, free, boundary, pursuers = _paper_inputs()
    moved = [*pursuers[:-1], PursuerState(pursuers[-1].x + 0.5, pursuers[-1].y,
                                          pursuers[-1].sensor_radius)]
    tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.1)]
    wider = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.3)]
    k = sc.k_coverage
    calls = [  # (team, hypotheses, k, weights, panels per metre), a hit expected or not
        ((pursuers, tracks, k, Weights(), 1.0), False),
        ((pursuers, tracks, k, Weights(), 1.0), True),
        ((moved, tracks, k, Weights(), 1.0), False),
        ((moved, wider, k, Weights(), 1.0), False),
        ((pursuers, tracks, k + 1, Weights(), 1.0), False),
        ((pursuers, tracks, k, Weights(w1=2.0), 1.0), False),
        ((pursuers, tracks, k, Weights(), 1.0), False),  # four others since: planned again
        ((pursuers, tracks, k, Weights(), 2.0), False),
        ((pursuers, tracks, k, Weights(w1=2.0), 1.0), True),
    ]
    cache = CellCache()
    for (team, hyps, kk, weights, panels), hit in calls:
        hits = cache.plan_hits
        cached = plan_detection(boundary, free, team, hyps, kk, weights, movable=[0],
                                panels_per_metre=panels, cache=cache)
        fresh = plan_detection(boundary, free, team, hyps, kk, weights, movable=[0],
                               panels_per_metre=panels)
        assert [(p.channel, p.waypoints) for p in cached] == \
            [(p.channel, p.waypoints) for p in fresh]
        assert cache.plan_hits == hits + hit


def test_plans_go_with_their_decompositions():
    # A cache of one decomposition keeps no plan made on one it evicted (a plan holds its
    # decomposition: the memory stays bounded by the cache's size).
    sc, free, boundary, pursuers = _paper_inputs()
    cache = CellCache(size=1)
    for width in (0.1, 0.2, 0.3):
        tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), width)]
        for i in range(len(pursuers)):
            plan_detection(boundary, free, pursuers, tracks, sc.k_coverage, Weights(),
                           movable=[i], cache=cache)
            kept = [plan.decomposition for entries in cache._plans.values()
                    for _, plans in entries.values() for plan in plans]
            live = [entry.decomposition for entry in cache._entries.values()]
            assert kept and all(any(d is e for e in live) for d in kept)


def test_a_cache_of_size_zero_keeps_nothing_and_plans_the_same():
    # Several pursuers share a radius in the default scenario: the path through the end
    # ranks' cache, which with size 0 once raised KeyError.
    sc = load_scenario('paper')
    free = free_space(sc.boundary, sc.obstacles, sc.pursuers[0].platform_radius)
    boundary = np.asarray(sc.boundary)
    pursuers = [PursuerState(p.x, p.y, p.sensor_radius) for p in sc.pursuers]
    assert len({p.sensor_radius for p in pursuers}) < len(pursuers)
    tracks = [TrackHypothesis(0, ((0.0, 3.0), (10.0, 6.0)), 0.1)]
    cache = CellCache(size=0)
    for _ in range(2):
        for i in range(len(pursuers)):
            none = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage, Weights(),
                                  movable=[i], cache=cache)
            fresh = plan_detection(boundary, free, pursuers, tracks, sc.k_coverage,
                                   Weights(), movable=[i])
            assert [(p.channel, p.waypoints) for p in none] == \
                [(p.channel, p.waypoints) for p in fresh]
    assert (cache.hits, cache.plan_hits) == (0, 0)


def test_a_run_decides_the_same_with_and_without_the_cache():
    # What the planner publishes over 60 s of the default scenario (hypotheses, replans on
    # the cadence with nobody moved, captures), with the cache and with none.
    from dataclasses import replace

    from mp_bringup.runner import run_in_process, stage_configs
    scenario = replace(load_scenario('paper'), duration=60.0)
    published, hits = {}, {}
    for size in (16, 0):
        out = published[size] = []

        def keep(name, ports, t, wall, box, out=out, size=size):
            if name == 'planner':
                out.extend((t, topic, repr(getattr(msg, 'msg', msg))) for topic, msg in box)
                hits[size] = ports.stage.coordinator.cells.plan_hits
        run_in_process(scenario, stage_configs({'planner': {'cell_cache': size}}),
                       on_stage=keep)
    assert published[16] == published[0]
    assert len(published[0]) > 100
    assert hits[0] == 0 and hits[16] > 100  # the run did take kept plans


def test_pursuers_of_every_radius_share_the_decomposition_without_tracks():
    # Without hypotheses there are no C-targets: one decomposition for all radii, each
    # radius its own cell intervals, and every plan equal to a fresh one.
    sc, free, boundary, pursuers = _paper_inputs()
    radii = (0.8, 1.0, 1.7)
    team = [PursuerState(p.x, p.y, radii[i % len(radii)]) for i, p in enumerate(pursuers)]
    cache = CellCache()
    for i in range(len(team)):
        cached = plan_detection(boundary, free, team, [], sc.k_coverage, Weights(),
                                movable=[i], cache=cache)
        fresh = plan_detection(boundary, free, team, [], sc.k_coverage, Weights(), movable=[i])
        assert [(p.channel, p.waypoints) for p in cached] == \
            [(p.channel, p.waypoints) for p in fresh]
    entries = list(cache._entries.values())
    assert len(entries) == len(set(radii)) == cache.misses
    assert all(e.decomposition is entries[0].decomposition for e in entries)
    assert len({e.intervals[0].tobytes() for e in entries}) == len(radii)


def test_a_cache_of_size_zero_keeps_no_bare_decomposition():
    sc, free, boundary, pursuers = _paper_inputs()
    cache = CellCache(size=0)
    for i in range(len(pursuers)):
        plan_detection(boundary, free, pursuers, [], sc.k_coverage, Weights(), movable=[i],
                       cache=cache)
    assert cache._bare is None and not cache._entries and (cache.hits, cache.plan_hits) == (0, 0)
