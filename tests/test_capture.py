"""A caught target's track ends with it: the rule (mp_msgs_py.capture) and the tracker's use.

Before, the tracker did not hear of captures: a caught target's confirmed track lived on
without support, published as confirmed, 25 s and 60 s past the default run's two captures.
"""

import pytest

from mp_bringup.runner import run_in_process
from mp_msgs_py import conversions as cv, names
from mp_msgs_py.capture import CAPTURE_GATE, caught_track
from mp_msgs_py.domain import Capture, TargetState
from mp_msgs_py.scenario import load_scenario
from mp_sim.world import World
from mp_tracker.ports import TrackerPorts
from mp_tracker.stage import TrackerInputs, TrackerStage


@pytest.mark.parametrize('positions, at, expected', [
    ({}, (0.0, 0.0), None),
    ({3: (0.5, 0.0), 1: (0.2, 0.1)}, (0.0, 0.0), 1),
    ({4: (0.0, 1.0), 2: (1.0, 0.0)}, (0.0, 0.0), 2),  # a tie: the lower id
    ({7: (CAPTURE_GATE, 0.0)}, (0.0, 0.0), 7),  # on the gate: still it
    ({7: (CAPTURE_GATE + 1e-9, 0.0)}, (0.0, 0.0), None),
    ({1: (5.0, 5.0), 2: (-3.0, 0.0)}, (0.0, 0.0), None),
])
def test_caught_track_is_the_nearest_within_the_gate(positions, at, expected):
    assert caught_track(positions, *at) == expected


def test_no_caught_targets_track_outlives_its_capture():
    run = run_in_process(load_scenario('paper'))
    assert len(run.captures) == 2
    for cap in run.captures:
        rows = run.tracks
        # The track that was that target's: the one whose estimate was nearest the capture.
        near = rows[abs(rows[:, 0] - cap.stamp) < 0.1 + 1e-9]
        d = ((near[:, 2] - cap.x) ** 2 + (near[:, 3] - cap.y) ** 2) ** 0.5
        tid = int(near[d.argmin(), 1])
        assert d.min() < 0.2
        last = rows[rows[:, 1] == tid, 0].max()
        # Ended at the first update after the capture (the tracker updates every 0.1 s).
        assert cap.stamp - 0.1 <= last <= cap.stamp + 1e-9, (tid, last, cap)


def stage_with_a_partial_track(until: float = 20.0):
    """Run the default scenario with parked sensors up to ``until``; return stage and world."""
    scenario = load_scenario('paper')
    world = World(scenario)
    stage = TrackerStage(scenario)
    n = len(scenario.pursuers)
    while world.t < until - 1e-9:
        ev = world.step([0.0] * n, [0.0] * n)
        stage.step(ev.t, TrackerInputs(detections=[d.detection for d in ev.detections]))
    return stage, world


def test_a_capture_ends_the_track_predicted_there_and_nothing_else():
    stage, world = stage_with_a_partial_track()
    tracker = stage.tracker
    live = {tid for tid, t in tracker.tracks.items() if tracker.status(t) != 'tentative'}
    assert live, 'no partial track by 20 s'
    x, y = world.evaders[0].at(world.t)
    est = {tid: tracker.tracks[tid].estimate(world.t) for tid in live}
    mine = min(est, key=lambda tid: (est[tid].x - x) ** 2 + (est[tid].y - y) ** 2)
    # Far from every track: nothing ends.
    out = stage.step(world.t + 0.1, TrackerInputs(captures=[
        Capture(world.t, 1, 0, x + 5.0, y + 5.0)]))
    assert out is not None and mine in tracker.tracks
    out = stage.step(world.t + 0.2, TrackerInputs(captures=[Capture(world.t, 0, 1, x, y)]))
    assert out is not None
    assert mine not in tracker.tracks and tracker.deleted[-1].track_id == mine
    assert mine not in out.events and all(e.track_id != mine for e in out.partial)
    assert f'track_{mine} ended: its target was caught by pursuer_1' in ' '.join(out.notes)
    assert live - {mine} <= set(tracker.tracks)


def test_a_repeated_capture_is_refused():
    scenario = load_scenario('paper')
    ports = TrackerPorts(scenario)
    msg = cv.capture_to_msg(Capture(3.0, 0, 2, 5.0, 1.0), TargetState(0, 3.0, 5.0, 1.0, 0.1, 0.0))
    topic = names.pursuer_topic(2, names.CAPTURES)
    ports.take(topic, msg)
    ports.take(topic, msg)
    assert ports.refused.count == 1
    assert [(c.target_id, c.pursuer) for c in ports._inputs.captures] == [(0, 2)]
