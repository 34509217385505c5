"""Which pursuer does what: pursue a confirmed track, observe a hypothesised one, or detect.

ROS-free rules of the paper's upper-level controller (Section IV-V):

- a confirmed track without a pursuer gets the free pursuer with the shortest predicted
  interception time (one pursuer per target, kept until the target is captured or lost);
- every other pursuer takes its maximum-reward channel, where a hypothesised track may be
  credited to one pursuer only: the channels are taken in order of reward, and a pursuer
  whose best channel credits a track already claimed is re-planned without that track.
"""

from dataclasses import dataclass
import math
from typing import Iterable, Mapping, Sequence

import numpy as np
from shapely.geometry.base import BaseGeometry

from mp_msgs_py.domain import TrackEstimate
from mp_msgs_py.hypothesis import TrackHypothesis
from mp_msgs_py.optimal_assignment import linear_sum_assignment
from mp_msgs_py.workspace import exit_time
from mp_planner.channel import Weights
from mp_planner.replan import (
    CellCache,
    DetectionPlan,
    plan_detection,
    PursuerState,
)
from mp_pursuit.intercept import Interception, Problem, solve, solve_many, Status


@dataclass(frozen=True)
class PursuerInfo:
    """What the planner knows of a pursuer."""

    x: float
    y: float
    theta: float
    sensor_radius: float
    v_max: float
    w_max: float


def pick_pursuer(track: TrackEstimate, pursuers: Mapping[int, PursuerInfo],
                 boundary: Sequence[Sequence[float]]) -> tuple[int, float] | None:
    """Return ``(pursuer, time)`` of the shortest predicted interception, or None."""
    horizon = exit_time(np.asarray(boundary), track.x, track.y, track.vx, track.vy)
    sols = solve_many([Problem(p.x, p.y, p.theta, p.v_max, p.w_max, track.x, track.y,
                               track.vx, track.vy, horizon) for p in pursuers.values()])
    best = None
    for i, sol in zip(pursuers, sols):
        if sol.status in (Status.OK, Status.ALREADY_THERE) and (best is None or
                                                                sol.time < best[1]):
            best = (i, sol.time)
    return best


def interception_time(track: TrackEstimate, pursuer: PursuerInfo,
                      boundary: Sequence[Sequence[float]]) -> float:
    """Return the predicted interception time of ``track`` by ``pursuer`` (inf: none)."""
    horizon = exit_time(np.asarray(boundary), track.x, track.y, track.vx, track.vy)
    return _time_of(solve(pursuer.x, pursuer.y, pursuer.theta, pursuer.v_max, pursuer.w_max,
                          track.x, track.y, track.vx, track.vy, horizon))


def _time_of(sol: Interception) -> float:
    return sol.time if sol.status in (Status.OK, Status.ALREADY_THERE) else math.inf


class InterceptionTimes:
    """:func:`interception_time` of pairs ``(pursuer, track)``, each solved once, if asked.

    An assignment reads only some of the pairs (a pursuer already pursuing is asked about
    its own track only, unless it becomes free), and the solves are most of its time: those
    it will read are :meth:`prefetch`-ed in one batch, any other is solved when read.
    """

    def __init__(self, tracks: Mapping[int, TrackEstimate], pursuers: Mapping[int, PursuerInfo],
                 boundary: Sequence[Sequence[float]]):
        self._tracks, self._pursuers = tracks, pursuers
        self._boundary = np.asarray(boundary)
        self._horizons: dict[int, float] = {}
        self._times: dict[tuple[int, int], float] = {}

    def __getitem__(self, pair: tuple[int, int]) -> float:
        out = self._times.get(pair)
        if out is None:
            self.prefetch([pair])
            out = self._times[pair]
        return out

    def prefetch(self, pairs: Iterable[tuple[int, int]]) -> None:
        """Solve the pairs not solved yet, all at once (:func:`solve_many`: the same times)."""
        todo = [pair for pair in dict.fromkeys(pairs) if pair not in self._times]
        problems = []
        for i, tid in todo:
            track, p = self._tracks[tid], self._pursuers[i]
            horizon = self._horizons.get(tid)
            if horizon is None:
                horizon = self._horizons[tid] = exit_time(self._boundary, track.x, track.y,
                                                          track.vx, track.vy)
            problems.append(Problem(p.x, p.y, p.theta, p.v_max, p.w_max, track.x, track.y,
                                    track.vx, track.vy, horizon))
        for pair, sol in zip(todo, solve_many(problems)):
            self._times[pair] = _time_of(sol)

    def __contains__(self, pair: tuple[int, int]) -> bool:
        return pair[0] in self._pursuers and pair[1] in self._tracks

    def solved(self) -> int:
        """Return how many pairs were solved."""
        return len(self._times)


def assign_by_time(pursuers: Sequence[int], tracks: Sequence[int],
                   times: Mapping[tuple[int, int], float] | InterceptionTimes
                   ) -> list[tuple[int, int]]:
    """Return ``(pursuer, track)`` pairs: the most tracks caught, then the least total time.

    One optimal assignment (:mod:`mp_msgs_py.optimal_assignment`: scipy's Hungarian solver
    for more than one row and column) over every free pursuer and open
    track, instead of one track after another: a pursuer that is the fastest for two tracks
    takes the one where it matters more. Pairs with no interception are never made.
    ``times`` is read for the pairs of ``pursuers`` and ``tracks`` only.
    """
    if not pursuers or not tracks:
        return []
    table = [[times[(i, tid)] for tid in tracks] for i in pursuers]
    finite = [v for row in table for v in row if math.isfinite(v)]
    # A cost above any sum of finite times makes "one more catch" always worth more.
    miss = 1.0 + len(tracks) * (max(finite, default=0.0) + 1.0)
    cost = np.array([[min(v, miss) for v in row] for row in table])
    rows, cols = linear_sum_assignment(cost)
    return [(pursuers[r], tracks[c]) for r, c in zip(rows, cols) if cost[r, c] < miss]


def nearest_pursuer(track: TrackEstimate,
                    pursuers: Mapping[int, PursuerInfo]) -> tuple[int, float] | None:
    """Return ``(pursuer, distance)`` of the pursuer nearest the track now (greedy baseline).

    The greedy strategy's rule: no prediction, only where the track is; ties go to the
    lowest index, so the choice is deterministic.
    """
    best = None
    for i, p in sorted(pursuers.items()):
        d = math.hypot(track.x - p.x, track.y - p.y)
        if best is None or d < best[1]:
            best = (i, d)
    return best


def plan_free_pursuers(boundary: np.ndarray, free: BaseGeometry,
                       pursuers: Mapping[int, PursuerInfo], all_pursuers: Sequence[PursuerInfo],
                       tracks: Sequence[TrackHypothesis], k: int, weights: Weights,
                       seeing: Mapping[int, set] | None = None,
                       committed: Mapping[int, int] | None = None,
                       cache: CellCache | None = None) -> dict[int, DetectionPlan]:
    """Return each free pursuer's channel, with every hypothesised track credited once.

    ``seeing[i]`` are the tracks pursuer i's disc covers now: its continued detections would
    extend the current event, not make a new one, so it gets no credit for them.
    ``committed[i]`` is the track pursuer i was sent to observe: it is planned first, for
    that track alone, so that replanning does not hand the track back and forth.
    """
    states = [PursuerState(p.x, p.y, p.sensor_radius) for p in all_pursuers]
    seeing = seeing or {}
    cache = CellCache() if cache is None else cache  # shared by the calls below

    def plan_one(i: int, excluded: set) -> DetectionPlan | None:
        own = [t for t in tracks if t.track_id not in excluded | seeing.get(i, set())]
        out = plan_detection(boundary, free, states, own, k, weights, movable=[i], cache=cache)
        return out[0] if out else None

    claimed: set = set()
    final: dict[int, DetectionPlan] = {}
    for i, tid in sorted((committed or {}).items()):
        if i not in pursuers:
            continue
        own = [t for t in tracks if t.track_id == tid and tid not in claimed]
        out = plan_detection(boundary, free, states, own, k, weights, movable=[i], cache=cache)
        if out and tid in out[0].channel.credited:
            final[i] = out[0]
            claimed.add(tid)
    plans = {i: p for i in pursuers if i not in final and
             (p := plan_one(i, claimed)) is not None}
    for i in sorted(plans, key=lambda i: -plans[i].channel.reward):
        plan = plans[i]
        if plan.channel.credited & claimed:
            plan = plan_one(i, claimed)
            if plan is None:
                continue
        claimed |= plan.channel.credited
        final[i] = plan
    return final


def seen_by(pursuers: Mapping[int, PursuerInfo], tracks: Sequence[TrackEstimate],
            margin: float = 0.3) -> dict[int, set]:
    """Return, per pursuer, the tracks whose predicted position its disc (+ margin) covers."""
    return {i: {t.track_id for t in tracks
                if math.hypot(t.x - p.x, t.y - p.y) <= p.sensor_radius + margin}
            for i, p in pursuers.items()}
