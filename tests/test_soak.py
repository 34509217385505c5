"""A long-ish run with continuous arrivals keeps what the stages hold bounded (not timed).

``benchmarks/soak.py`` runs hours; this runs four minutes of the default suite's map with
arrivals at 0.08/s (about 19 targets) and checks, at every step, that nothing the stages
keep grows with the run's length: the live tracks stay within the targets that can still
have one, the tracker remembers detections only for a repeat's window, the pursuits hold
only fresh track estimates.
"""

from bisect import bisect_left
from dataclasses import replace

import pytest

from mp_bringup.runner import run_in_process
from mp_bringup.suites import build_scenario, optimised_poses, scenario_tree, SUITES
from mp_msgs_py.validation import Latest, MessageError
from mp_pursuit.pursuer import PursuitConfig
from mp_tracker.tracker import REPEATS_KEPT


def test_a_long_run_keeps_its_tracks_and_memory_bounded():
    family = replace(SUITES['default'].family, rate=0.08, max_count=40, t_end=240.0,
                     duration=240.0)
    sc = build_scenario(scenario_tree(family, 3, optimised_poses(SUITES['default'].family)))
    detections: list[float] = []
    last_seen: dict[int, float] = {}  # target -> last time in S
    worst = {'live': 0, 'seen': 0, 'excess': 0, 'window': 0}
    stale = []
    stages: dict = {}
    support_max = 120.0  # the tracker's longest life without support (TrackerConfig)

    def watch(name, ports, t, seconds, box):
        stages[name] = ports
        if name == 'sim':
            detections.extend(t for topic, _ in box if topic.endswith('/detections'))
            for tid in ports.stage.world.active:
                last_seen[tid] = t
        elif name == 'tracker' and box:
            tr = ports.stage.tracker
            live = len(ports.last.partial) + len(ports.last.confirmed)
            # A track outlives its target by its support at most (no clutter here).
            could = sum(t - s <= support_max + 1.0 for s in last_seen.values())
            worst['live'] = max(worst['live'], live)
            worst['excess'] = max(worst['excess'], live - could)
            window = len(detections) - bisect_left(detections, t - 1.5 * REPEATS_KEPT - 0.1)
            worst['seen'] = max(worst['seen'], len(tr._seen) - window)
            worst['window'] = max(worst['window'], window)
        elif name.startswith('pursuit_'):
            timeout = PursuitConfig().track_timeout
            if any(t - e.stamp > timeout for e in ports.stage.pursuer.tracks.values()):
                stale.append((t, name))
    run = run_in_process(sc, on_stage=watch, keep=lambda topic: topic.endswith('/captures'))
    assert len(last_seen) >= 12  # the run had many targets come and go
    # More than twice what the repeat window ever held: the run outgrew it.
    assert len(detections) > 2 * worst['window'], (len(detections), worst['window'])
    assert worst['live'] >= 2 and worst['excess'] <= 0
    assert worst['seen'] <= 0  # only the repeat window's detections are remembered
    assert not stale
    assert run.captures


def test_the_newest_stamps_forget_silent_sources():
    latest = Latest(horizon=10.0)
    for k in range(1000):  # a new source every second: tracks that come and go
        latest.check(('track', k), 'track', float(k))
        latest.check('odom', 'odometry', float(k))
    assert len(latest) <= 65  # pruned to the last 10 s whenever it passes 64 (of 1 001)
    latest.check(('track', 999), 'track', 999.0)  # a repeat: still remembered
    with pytest.raises(MessageError):
        latest.check('odom', 'odometry', 998.0)
