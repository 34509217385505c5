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
