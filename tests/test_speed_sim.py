"""The simulator's fast paths (issue 15) against the step-by-step code they replace."""

import dataclasses
import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mp_msgs_py.domain import Capture, Collision, Detection
from mp_msgs_py.scenario import load_scenario, RandomTargets, Sensing
from mp_sim.collision import CollisionChecker, pursuer_hits
from mp_sim.sensing import CLUTTER, LabelledDetection, sense
from mp_sim.world import World


class _PlainWorld(World):
    """The world as it stepped before the fast paths: pursuer by pursuer, disc by disc."""

    def _move_pursuers(self, nx, ny, nth, v, w, ev):
        new_xy = np.stack([nx, ny], axis=1)
        for i in range(len(nx)):
            other = self._checker.static_hit(nx[i], ny[i], self.platform_radius[i])
            if other is None:
                j = pursuer_hits(new_xy, self.platform_radius, i)
                other = None if j is None else f'pursuer_{j}'
            if other is None:
                self._contact[i] = False
                self.distance[i] += math.hypot(nx[i] - self.x[i], ny[i] - self.y[i])
                self.x[i], self.y[i], self.theta[i] = nx[i], ny[i], nth[i]
                self.v[i], self.w[i] = v[i], w[i]
                continue
            new_xy[i] = (self.x[i], self.y[i])
            self.v[i] = self.w[i] = 0.0
            if not self._contact[i]:
                ev.collisions.append(Collision(ev.t, i, other, float(self.x[i]),
                                               float(self.y[i])))
            self._contact[i] = True

    def _update_captures(self, ev):
        sc = self.scenario
        for target in self.target_states():
            d = np.hypot(self.x - target.x, self.y - target.y)
            nearest = int(np.argmin(d))
            if d[nearest] >= sc.capture_threshold:
                self._close_since.pop(target.target_id, None)
                continue
            since = self._close_since.setdefault(target.target_id, ev.t)
            if ev.t - since >= sc.capture_timeframe - 1e-9:
                cap = Capture(ev.t, target.target_id, nearest, target.x, target.y)
                self.captured[target.target_id] = cap
                del self.active[target.target_id]
                del self._close_since[target.target_id]
                ev.captures.append((cap, target))


def _crowded(seed: int):
    """Return the paper's map with the pursuers packed together and many targets."""
    sc = load_scenario('paper')
    rng = np.random.default_rng(seed)
    poses = [(3.0 + 0.45 * i, 5.0 + rng.uniform(-0.3, 0.3), rng.uniform(-3.0, 3.0))
             for i in range(len(sc.pursuers))]
    pursuers = tuple(dataclasses.replace(p, x=x, y=y, theta=th)
                     for p, (x, y, th) in zip(sc.pursuers, poses))
    targets = dataclasses.replace(sc.targets, scripted=(), random=RandomTargets(
        rate=1.0, max_count=40, seed=seed, t_start=0.0, t_end=30.0))
    return dataclasses.replace(sc, pursuers=pursuers, targets=targets, seed=seed,
                               capture_threshold=0.6)


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('still', [False, True])
def test_world_steps_as_the_plain_loop(seed, still):
    # ``still``: every other stretch of 20 steps, a pursuer held back by what it touches
    # repeats its command (it proposes the same blocked position again) and the others
    # stop, so the positions checked last step, and what they touch, come again.
    sc = _crowded(seed)
    fast, plain = World(sc), _PlainWorld(sc)
    rng = np.random.default_rng(seed)
    collisions = captures = 0
    v = w = np.zeros(len(sc.pursuers))
    for k in range(600):
        if still and (k // 20) % 2:
            touching = np.array(fast._contact)
            v, w = np.where(touching, v, 0.0), np.where(touching, w, 0.0)
        else:
            v = rng.uniform(-0.2, 0.6, len(sc.pursuers))
            w = rng.uniform(-1.5, 1.5, len(sc.pursuers))
        a, b = fast.step(v, w), plain.step(v, w)
        assert a == b
        assert fast.pursuer_states() == plain.pursuer_states()
        assert np.array_equal(fast.distance, plain.distance)
        assert fast._contact == plain._contact
        collisions += len(a.collisions)
        captures += len(a.captures)
    assert collisions > 10 and captures > 0  # both paths ran


def _plain_sense(t, sensing, sensor_xy, radii, target_ids, target_xy, rng):
    sigma = sensing.noise_sigma
    cov = (sigma * sigma, 0.0, 0.0, sigma * sigma)
    out = []
    target_xy = np.asarray(target_xy, dtype=float).reshape(-1, 2)
    for i, (centre, r) in enumerate(zip(np.asarray(sensor_xy, dtype=float), radii)):
        inside = np.flatnonzero(np.hypot(*(target_xy - centre).T) <= r) if len(target_xy) \
            else np.empty(0, dtype=int)
        hit = rng.random(len(inside)) < sensing.p_detect
        noise = rng.normal(0.0, sigma, size=(len(inside), 2))
        for j, n in zip(inside[hit], noise[hit]):
            x, y = target_xy[j] + n
            out.append(LabelledDetection(Detection(t, i, float(x), float(y), cov),
                                         int(target_ids[j])))
        n_false = rng.poisson(sensing.clutter_rate / sensing.rate) if sensing.clutter_rate \
            else 0
        if n_false:
            rho = r * np.sqrt(rng.random(n_false))
            phi = rng.uniform(0.0, 2.0 * np.pi, n_false)
            for rr, pp in zip(rho, phi):
                out.append(LabelledDetection(
                    Detection(t, i, float(centre[0] + rr * np.cos(pp)),
                              float(centre[1] + rr * np.sin(pp)), cov), CLUTTER))
    return out


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(0, 12), st.integers(1, 6),
       st.sampled_from([0.0, 0.5]), st.sampled_from([1.0, 0.7]))
def test_sense_is_the_plain_sensor_by_sensor_loop(seed, m, n, clutter, p_detect):
    rng = np.random.default_rng(seed)
    sensing = Sensing(rate=10.0, noise_sigma=0.05, p_detect=p_detect, clutter_rate=clutter)
    sensors = rng.uniform(0.0, 4.0, (n, 2))
    radii = rng.uniform(0.5, 1.5, n)
    targets = rng.uniform(0.0, 4.0, (m, 2))
    # Some targets exactly on a disc's edge.
    for k in range(0, m, 3):
        angle = rng.uniform(0.0, 2.0 * math.pi)
        targets[k] = sensors[k % n] + radii[k % n] * np.array([math.cos(angle),
                                                               math.sin(angle)])
    ids = np.arange(m)
    ga, gb = np.random.default_rng(seed + 1), np.random.default_rng(seed + 1)
    assert sense(1.5, sensing, sensors, radii, ids, targets, ga) == \
        _plain_sense(1.5, sensing, sensors, radii, ids, targets, gb)
    assert ga.bit_generator.state == gb.bit_generator.state


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.0, 11.0), st.floats(-1.0, 11.0), st.floats(0.0, 1.0))
def test_static_hits_near_everything_is_static_hit(x, y, r):
    sc = load_scenario('paper')
    checker = CollisionChecker(sc.boundary, sc.obstacles)
    # Also the same disc moved to just touch (within rounding) each obstacle's box.
    xs, ys = [x], [y]
    for x0, y0, x1, y1 in checker._boxes:
        xs += [x0 - r, x1 + r, x0 - r - 1e-9, x1 + r + 2e-9, x, x]
        ys += [y, y, y, y, y0 - r, y1 + r]
    got = checker.static_hits(np.array(xs), np.array(ys), np.full(len(xs), r))
    assert got == [checker.static_hit(a, b, r) for a, b in zip(xs, ys)]
