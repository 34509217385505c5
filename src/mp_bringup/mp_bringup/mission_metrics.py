"""What one benchmark run achieved, per target, from its recorded run and the ground truth.

Evaluation only (the truth is used here, never by a stage). Per target: when it entered
and left, its speed, its detection events (passes through a sensor's disc, by the tracker's
rule, :func:`mp_bringup.run_data.detection_events`, on the detections attributed to it as
:mod:`mp_bringup.report` does) and the sensors that saw it at all, whether and when a confirmed
track of it appeared (the report's matching: the target nearest the track's first confirmed
estimate, within 1 m) and whether it was captured. Per run: distance driven, collisions
and the pursuits, each judged true or false: a pursuit is *false* when the pursued track is
no target's (its estimate when the pursuit began is within 1 m of no target then).
"""

import math
from typing import Optional, Sequence

import numpy as np

from mp_bringup.report import summarize_run
from mp_bringup.run_data import attribute_detections, detection_events, RunData
from mp_msgs_py.scenario import Scenario

MATCH_DISTANCE = 1.0
"""m; a track is a target's when its estimate is this close to it (the report's rule)."""


def target_at(run: RunData, t: float, x: float, y: float) -> Optional[int]:
    """Return the target nearest ``(x, y)`` at ``t`` within :data:`MATCH_DISTANCE`, or None."""
    near = [(math.hypot(np.interp(t, tr[:, 0], tr[:, 1]) - x,
                        np.interp(t, tr[:, 0], tr[:, 2]) - y), tid)
            for tid, tr in run.targets.items() if tr[0, 0] <= t <= tr[-1, 0] + 1.0]
    return min(near)[1] if near and min(near)[0] < MATCH_DISTANCE else None


def pursued_target(run: RunData, t: float, track: int) -> Optional[int]:
    """Return the target a pursuit of ``track`` begun at ``t`` went after, or None."""
    rows = run.tracks[(run.tracks[:, 1] == track) & (run.tracks[:, 0] <= t + 1e-9)] \
        if len(run.tracks) else run.tracks
    if not len(rows):
        return None
    last = rows[-1]
    return target_at(run, float(last[0]), float(last[2]), float(last[3]))


def run_metrics(scenario: Scenario, run: RunData, horizon: float,
                pursuits: Sequence[tuple[float, int, int]]) -> dict:
    """Return the run's figures up to ``horizon`` (and the events over the whole run).

    ``pursuits`` are ``(t, pursuer, track)``: each pursuit as the planner began it. The
    run may go on after ``horizon`` (a detection-only run, until every target has left S):
    detections, confirmations and captures count up to ``horizon``; ``events_all`` counts
    every event of the target, for the check of P_S^k on complete crossings.
    """
    summary = summarize_run(scenario, run)
    gate = max(5.0 * scenario.sensing.noise_sigma, 0.05)
    by_target = attribute_detections(run, gate)
    exits = {e.target_id: e.stamp for e in run.exits}
    targets = []
    for t in summary['targets']:
        tid = t['id']
        dets = by_target[tid]
        truth = run.targets[tid]
        seen = dets[dets[:, 0] <= horizon + 1e-9]
        confirmed = t['confirmed'] if t['confirmed'] is not None and \
            t['confirmed'] <= horizon + 1e-9 else None
        captured = t['captured'] if t['captured'] is not None and \
            t['captured'] <= horizon + 1e-9 else None
        targets.append({
            'id': tid, 'entered': t['entered'], 'left': exits.get(tid),
            'speed': float(math.hypot(truth[0, 3], truth[0, 4])),
            'events': detection_events(seen), 'events_all': detection_events(dets),
            'sensors_all': int(len(np.unique(dets[:, 1]))),
            'detected': bool(len(seen)), 'confirmed': confirmed, 'captured': captured,
            'captured_by': t['captured_by'] if captured is not None else None})
    judged = [{'t': t, 'pursuer': i, 'track': k, 'target': pursued_target(run, t, k)}
              for t, i, k in pursuits if t <= horizon + 1e-9]
    moved = {i: p[p[:, 0] <= horizon + 1e-9] for i, p in run.pursuers.items()}
    distance = sum(float(np.hypot(*np.diff(p[:, 1:3], axis=0).T).sum()) for p in moved.values()
                   if len(p) > 1)
    return {'targets': targets, 'distance': distance,
            'collisions': sum(1 for c in run.collisions if c[0] <= horizon + 1e-9),
            'pursuits': judged,
            'false_pursuits': sum(1 for p in judged if p['target'] is None),
            'false_alarms': summary['false_alarms']}
