"""The benchmark's strategies as stage parameters: planner strategy, pursuit law, sim captures."""

import dataclasses
import math
import random

import pytest

from mp_bringup.strategies import STRATEGIES
from mp_msgs_py import names
from mp_msgs_py.config import params_of
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import load_scenario, ScriptedTarget
from mp_planner.assignment import nearest_pursuer, PursuerInfo
from mp_planner.coordinator import Coordinator
from mp_planner.stage import PlannerConfig
from mp_pursuit.pursuer import PursuitConfig
from mp_pursuit.stage import PursuitInputs, PursuitStage
from mp_sim.stage import SimConfig, SimInputs, SimStage


def _coordinator(strategy: str) -> Coordinator:
    sc = load_scenario('paper_open')
    c = Coordinator(sc, PlannerConfig(strategy=strategy))
    for i, p in enumerate(sc.pursuers):
        c.set_pose(i, UnicycleState(p.x, p.y, p.theta, 0.0, 0.0))
    return c


def test_the_baselines_change_only_their_own_parameters():
    """Capture and the interception law stay the defaults; each strategy names its planner."""
    defaults = {name: d for cls in (PursuitConfig, SimConfig)
                for name, d, _, _ in params_of(cls)}
    assert (defaults['law'], defaults['captures']) == ('intercept', True)
    assert STRATEGIES['paper'].overrides['planner']['strategy'] == 'paper'
    for name in ('static', 'static-random', 'greedy'):
        s = STRATEGIES[name]
        assert s.overrides['planner']['strategy'] in PlannerConfig.__dataclass_fields__[
            'strategy'].metadata['param'].choices
    assert STRATEGIES['static'].overrides['sim'] == {'captures': False}
    assert STRATEGIES['greedy'].overrides['pursuit'] == {'law': 'pure_pursuit'}


def test_nearest_pursuer_is_the_brute_force_nearest():
    rng = random.Random(4)
    for _ in range(200):
        pursuers = {i: PursuerInfo(rng.uniform(0, 10), rng.uniform(0, 10), 0.0, 1.0, 0.5, 1.0)
                    for i in rng.sample(range(10), rng.randint(1, 6))}
        track = TrackEstimate(0, 0.0, rng.uniform(0, 10), rng.uniform(0, 10), 0.1, 0.0)
        i, d = nearest_pursuer(track, pursuers)
        dists = {j: math.hypot(p.x - track.x, p.y - track.y) for j, p in pursuers.items()}
        assert d == pytest.approx(min(dists.values()))
        assert dists[i] == min(dists.values())


def test_greedy_sends_the_nearest_free_pursuer_and_never_observes():
    c = _coordinator('greedy')
    sc = c.scenario
    # A partial track with two events (the paper's method would send an observer) and a
    # confirmed one next to pursuer 2.
    c.set_track(TrackEstimate(7, 10.0, 2.0, 0.5, 0.0, 0.1), confirmed=False)
    p2 = sc.pursuers[2]
    c.set_track(TrackEstimate(8, 10.0, p2.x + 0.3, p2.y, 0.0, 0.1), confirmed=True)
    c.set_events({7: 2, 8: 3})
    d = c.replan(10.0)
    assert d.targets[2] == 8 and d.modes[2] == 'pursue'
    assert sorted(m for i, m in d.modes.items() if i != 2) == ['detect'] * 4
    assert all(d.plans[i] == [] for i in d.plans)  # nobody moves for coverage
    paper = _coordinator('paper')
    paper.set_track(TrackEstimate(7, 10.0, 2.0, 0.5, 0.0, 0.1), confirmed=False)
    paper.set_events({7: 2})
    assert 'observe' in paper.replan(10.0).modes.values()  # what greedy left out


def test_static_never_moves_nor_pursues():
    c = _coordinator('static')
    c.set_track(TrackEstimate(8, 10.0, 5.0, 5.0, 0.0, 0.1), confirmed=True)
    c.set_track(TrackEstimate(7, 10.0, 2.0, 0.5, 0.0, 0.1), confirmed=False)
    c.set_events({7: 2, 8: 3})
    for t in (10.0, 11.0, 12.0):
        d = c.replan(t)
        assert set(d.modes.values()) == {'detect'}
        assert set(d.targets.values()) == {names.NO_TARGET}
        assert all(plan == [] for plan in d.plans.values())


def _crossing(captures: bool):
    """Return the captures of a target driving straight over parked pursuer 0 (open map)."""
    sc = load_scenario('paper_open')
    p = sc.pursuers[0]
    target = ScriptedTarget(1.0, p.x, 0.0, math.pi / 2, 0.2)
    sc = dataclasses.replace(sc, duration=20.0, targets=dataclasses.replace(
        sc.targets, scripted=(target,), random=None))
    sim = SimStage(sc, SimConfig(captures=captures))
    caught = []
    while not sim.finished:
        caught += sim.step(sim.t, SimInputs()).captures
    return caught


def test_a_detection_only_run_captures_nothing():
    assert len(_crossing(True)) == 1  # it does stay within 0.25 m for 0.5 s
    assert _crossing(False) == []


def test_pure_pursuit_catches_a_target_in_the_world():
    sc = load_scenario('paper_open')
    sim = SimStage(sc, SimConfig())
    e = sim.world.evaders[0]  # the scenario's first scripted target
    pursuer = PursuitStage(sc, 2, PursuitConfig(law='pure_pursuit'))
    pursuer.take(PursuitInputs(target=e.target_id))
    out = sim.start()
    caught = []
    while not sim.finished and not caught and e.target_id not in sim.world.exited:
        state = out.pursuers[2]
        x, y = e.at(out.t)
        track = TrackEstimate(e.target_id, out.t, x, y, e.vx, e.vy)
        cmd = pursuer.step(out.t, PursuitInputs(odom=(out.t, state), tracks=[track]))
        if out.t >= e.t_enter:
            heading = math.atan2(y - state.y, x - state.x)
            if math.hypot(x - state.x, y - state.y) > PursuitConfig().handover and \
                    cmd.intercept is not None and len(cmd.intercept[2]) == 2 and \
                    cmd.intercept[2][-1] == (x, y):
                # far and in the open (straight at the target, not at the point of C_free
                # nearest one still outside S): full speed, turning towards where it is
                err = math.remainder(heading - state.theta, 2 * math.pi)
                assert cmd.v == pytest.approx(sc.pursuers[2].v_max)
                assert cmd.w * err >= 0.0
        out = sim.step(sim.t, SimInputs({2: (cmd.v, cmd.w)}))
        caught = [c for c, _ in out.captures if c.pursuer == 2]
    assert caught, 'pure pursuit did not catch the target before it left S'
