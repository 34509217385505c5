"""A recorded run read back from its bag into numpy arrays, for analysis and figures.

Only the bag is read (through the contract's codecs), so what is analysed is what was on
the wire. Arrays are indexed by pursuer or target id; times are seconds of sim time.
"""

from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

import numpy as np

from mp_msgs_py import conversions as cv, names
from mp_tracker.events import count_events
from mp_tracker.tracker import TrackerConfig


@dataclass
class RunData:
    """Trajectories, detections and events of one run."""

    pursuers: dict[int, np.ndarray] = field(default_factory=dict)
    """Per pursuer, rows ``(t, x, y, theta, v, w)`` from its odometry."""
    targets: dict[int, np.ndarray] = field(default_factory=dict)
    """Per target, rows ``(t, x, y, vx, vy)`` from the ground truth."""
    detections: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    """Rows ``(t, sensor, x, y)``."""
    captures: list = field(default_factory=list)
    exits: list = field(default_factory=list)
    collisions: list = field(default_factory=list)
    """``(t, pursuer, x, y)`` each."""
    confirmed: dict = field(default_factory=dict)
    """Per confirmed track, its first confirmed estimate ``(t, x, y)``."""
    tracks: np.ndarray = field(default_factory=lambda: np.empty((0, 7)))
    """Every published track estimate: rows ``(t, track_id, x, y, vx, vy, confirmed)``."""
    modes: list = field(default_factory=list)
    """``(t, pursuer, mode)``: every pursuer's first mode and each change, by the sim time of
    the planner's decision (``planner/status``)."""
    end_time: float = 0.0


def _topic_index(topic: str) -> int:
    return names.parse_indexed(topic.lstrip('/'), names.PURSUER_PREFIX)


_READ = (names.GROUND_TRUTH_TARGETS, names.TARGET_EXITS, names.PLANNER_STATUS,
         names.TRACKS_CONFIRMED, names.TRACKS_PARTIAL)
"""The topics read that are not a pursuer's, by their relative names."""
_PER_PURSUER = (names.ODOM, names.DETECTIONS, names.CAPTURES, names.COLLISIONS)


def _kind(topic: str) -> tuple[str, int]:
    """Return what ``topic`` (an absolute name) is read as, and its pursuer (-1: none).

    ``('', -1)``: a topic the run's data does not hold (markers, plans, ...); its name is
    not parsed (a pursuer topic it does hold with a malformed index raises ValueError).
    """
    if topic.startswith(f'/{names.PURSUER_PREFIX}'):
        leaf = topic.rsplit('/', 1)[-1]
        if leaf in _PER_PURSUER:
            return leaf, _topic_index(topic)
        return '', -1
    if topic == names.CLOCK:
        return names.CLOCK, -1
    if topic[:1] == '/' and topic[1:] in _READ:
        return topic[1:], -1
    return '', -1


def load_run(bag: Path) -> RunData:
    """Read a run's bag into a :class:`RunData`."""
    # Imported here: rosbags takes some 60 ms to import, and a run in process (the runner,
    # the benchmark's workers) reads no bag.
    from mp_bringup.bag import messages
    # Only the topics it holds: the others (commands, notices, markers) are half a run's
    # messages and most of its decoding.
    return run_from_messages(messages(Path(bag), select=lambda topic: _kind(topic)[0] != ''))


def run_from_messages(items: Iterable[tuple[str, int, object]]) -> RunData:
    """Return the :class:`RunData` of a run's messages: ``(topic, stamp in ns, message)``.

    The messages of a bag, or those the in-process runner would have published: one
    reading for both.
    """
    run = RunData()
    pursuers: dict[int, list] = {}
    targets: dict[int, list] = {}
    dets, tracks = [], []
    modes: dict[int, str] = {}
    kinds: dict[str, tuple[str, int]] = {}  # a run has a few dozen topics, read many times
    for topic, _, msg in items:
        kind = kinds.get(topic)
        if kind is None:
            kind = kinds[topic] = _kind(topic)
        what, i = kind
        if what == names.ODOM:
            t, s = cv.state_from_odometry(msg)
            pursuers.setdefault(i, []).append((t, s.x, s.y, s.theta, s.v, s.w))
        elif what == names.DETECTIONS:
            d = cv.detection_from_msg(msg, i)
            dets.append((d.stamp, i, d.x, d.y))
        elif what == names.CAPTURES:
            run.captures.append(cv.capture_from_msg(msg, i))
        elif what == names.COLLISIONS:
            run.collisions.append((cv.time_from_msg(msg.header.stamp), i, msg.point.x,
                                   msg.point.y))
        elif what == names.GROUND_TRUTH_TARGETS:
            s = cv.target_from_msg(msg)
            targets.setdefault(s.target_id, []).append((s.stamp, s.x, s.y, s.vx, s.vy))
        elif what == names.TARGET_EXITS:
            run.exits.append(cv.target_from_msg(msg))
        elif what == names.PLANNER_STATUS:
            t, status = cv.status_from_msg(msg)
            for i, (mode, _) in sorted(status.items()):
                if modes.get(i) != mode:
                    modes[i] = mode
                    run.modes.append((t, i, mode))
        elif what == names.CLOCK:
            run.end_time = max(run.end_time, cv.clock_time(msg))
        elif what in (names.TRACKS_CONFIRMED, names.TRACKS_PARTIAL):
            track = cv.track_from_msg(msg)
            confirmed = what == names.TRACKS_CONFIRMED
            tracks.append((track.stamp, track.track_id, track.x, track.y, track.vx, track.vy,
                           float(confirmed)))
            if confirmed:
                run.confirmed.setdefault(track.track_id, (track.stamp, track.x, track.y))
    run.pursuers = {i: np.array(v) for i, v in sorted(pursuers.items())}
    run.targets = {i: np.array(v) for i, v in sorted(targets.items())}
    if dets:
        run.detections = np.array(sorted(dets))
    if tracks:
        run.tracks = np.array(sorted(tracks))
    return run


def attribute_detections(run: RunData, gate: float) -> dict[int, np.ndarray]:
    """Return, per target, the detections within ``gate`` metres of its true position then.

    Evaluation only: it uses the ground truth, which no node of the system may use.
    """
    out: dict[int, np.ndarray] = {}
    for tid, truth in run.targets.items():
        if not len(run.detections):
            out[tid] = np.empty((0, 4))
            continue
        t = run.detections[:, 0]
        inside = (t >= truth[0, 0] - 1e-9) & (t <= truth[-1, 0] + 1e-9)
        d = run.detections[inside]
        x = np.interp(d[:, 0], truth[:, 0], truth[:, 1])
        y = np.interp(d[:, 0], truth[:, 0], truth[:, 2])
        out[tid] = d[np.hypot(d[:, 2] - x, d[:, 3] - y) <= gate]
    return out


def detection_events(dets: np.ndarray, event_gap: float = TrackerConfig.event_gap,
                     min_detections: int = TrackerConfig.min_detections) -> int:
    """Count one target's detection events by the tracker's rule (:mod:`mp_tracker.events`).

    ``dets`` has rows ``(t, sensor, ...)``; the rule's parameters default to the tracker's.
    """
    return count_events(dets[:, 1], dets[:, 0], event_gap, min_detections) if len(dets) else 0
