"""Evaders: straight lines at constant velocity from a point of the boundary of S.

The random model is the paper's (and the notes'): entry point uniform along the perimeter
by length, heading uniform over the directions that point into S (the half-circle about the
inward normal of the entry edge), speed uniform in [v_min, v_max], Poisson arrivals.
"""

from dataclasses import dataclass
import math

import numpy as np

from mp_msgs_py.domain import ConstantVelocity
from mp_msgs_py.scenario import Scenario
from mp_msgs_py.workspace import exit_time, perimeter_points


@dataclass(frozen=True)
class Evader(ConstantVelocity):
    """A target: enters S at ``(x, y)`` at ``t_enter``, leaves it at ``t_exit``.

    Its line is :meth:`at` (also outside [t_enter, t_exit]).
    """

    target_id: int
    t_enter: float
    x: float
    y: float
    vx: float
    vy: float
    t_exit: float

    @property
    def stamp(self) -> float:
        """The time its line starts from ``(x, y)``: its entry."""
        return self.t_enter


def draw_entries(boundary: np.ndarray, rng: np.random.Generator, count: int, v_min: float,
                 v_max: float) -> list[tuple[float, float, float, float]]:
    """Draw ``count`` entries ``(x, y, heading, speed)`` from the paper's model."""
    a = np.asarray(boundary, dtype=float)
    perimeter = float(np.hypot(*(np.roll(a, -1, axis=0) - a).T).sum())
    out = []
    for _ in range(count):
        p, inward = perimeter_points(a, rng.uniform(0.0, perimeter))
        x, y, inward = float(p[0]), float(p[1]), float(inward)
        heading = inward + rng.uniform(-0.5 * math.pi, 0.5 * math.pi)
        out.append((x, y, heading, float(rng.uniform(v_min, v_max))))
    return out


def scenario_evaders(scenario: Scenario) -> list[Evader]:
    """Return every evader of a scenario (scripted and random), ids from 0 in entry order."""
    boundary = np.asarray(scenario.boundary)
    raw = [(s.t_enter, s.x, s.y, s.heading, s.speed) for s in scenario.targets.scripted]
    rnd = scenario.targets.random
    if rnd is not None and rnd.max_count > 0:
        rng = np.random.default_rng(rnd.seed)
        t_end = min(rnd.t_end, scenario.duration)
        times = []
        t = rnd.t_start
        while len(times) < rnd.max_count:
            t += rng.exponential(1.0 / rnd.rate)
            if t >= t_end:
                break
            times.append(t)
        entries = draw_entries(boundary, rng, len(times), scenario.targets.v_min,
                               scenario.targets.v_max)
        raw += [(t, x, y, h, v) for t, (x, y, h, v) in zip(times, entries)]
    raw.sort(key=lambda e: e[0])
    evaders = []
    for i, (t, x, y, h, v) in enumerate(raw):
        vx, vy = v * math.cos(h), v * math.sin(h)
        evaders.append(Evader(i, t, x, y, vx, vy, t + exit_time(boundary, x, y, vx, vy)))
    return evaders
