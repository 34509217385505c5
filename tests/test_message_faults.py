"""Message faults in process: lost, late, repeated and reordered detections and odometry.

The fault model (:mod:`mp_bringup.faults`) is checked against its own definition
(binomial counts, latency bounds, the same faults for the same seed); runs of the default
scenario through a faulty link check what must hold: no confirmed track that is not a
target, both targets still confirmed and caught at moderate loss, no state rolled back by a
late message, and a robot whose odometry or track goes stale stopped within its timeout.
"""

import dataclasses
import math

import numpy as np
import pytest

from mp_bringup.faults import FaultConfig, FaultModel, FaultyLink
from mp_bringup.runner import run_in_process, StageConfigs
from mp_msgs_py import conversions as cv, names
from mp_msgs_py.domain import TrackEstimate, UnicycleState
from mp_msgs_py.scenario import load_scenario
from mp_planner.ports import PlannerPorts
from mp_planner.stage import PlannerConfig
from mp_pursuit.ports import PursuitPorts
from mp_pursuit.pursuer import PursuitConfig


def test_the_model_drops_duplicates_and_delays_as_configured():
    cfg = FaultConfig(drop=0.3, delay=0.05, jitter=0.2, duplicate=0.1, seed=7)
    n = 20000
    models = [FaultModel(cfg) for _ in range(2)]
    runs = [[m.latencies('a') for _ in range(n)] for m in models]
    assert runs[0] == runs[1]  # seeded: the same faults again
    other = [models[0].latencies('b') for _ in range(50)]
    assert other != runs[0][:50]  # each topic its own stream
    lost = sum(not d for d in runs[0])
    twice = sum(len(d) == 2 for d in runs[0])
    # Binomial counts within 5 standard deviations.
    assert abs(lost - 0.3 * n) < 5 * math.sqrt(n * 0.3 * 0.7)
    kept = n - lost
    assert abs(twice - 0.1 * kept) < 5 * math.sqrt(kept * 0.1 * 0.9)
    latencies = [x for d in runs[0] for x in d]
    assert 0.05 <= min(latencies) < 0.06 and 0.24 < max(latencies) <= 0.25
    assert abs(np.mean(latencies) - 0.15) < 0.005  # uniform in [0.05, 0.25]


def test_the_link_reorders_and_leaves_other_topics_alone():
    link = FaultyLink(FaultModel(FaultConfig(jitter=0.5, seed=1)), ['x'])
    got = []
    for k in range(200):
        t = 0.05 * k
        link.send(t, 'x', k)
        link.send(t, 'y', -k)
        got += link.due(t)
    got += link.due(math.inf)
    xs = [m for topic, m in got if topic == 'x']
    assert sorted(xs) == list(range(200)) and xs != sorted(xs)  # all, some overtaken
    assert [m for topic, m in got if topic == 'y'] == [-k for k in range(200)]


def test_a_link_without_faults_is_the_clean_run():
    sc = dataclasses.replace(load_scenario('paper'), duration=60.0)
    clean = run_in_process(sc)
    linked = run_in_process(sc, link=FaultyLink(FaultModel()))
    assert linked.captures == clean.captures
    assert np.array_equal(linked.detections, clean.detections)
    assert all(np.array_equal(linked.pursuers[i], clean.pursuers[i]) for i in clean.pursuers)


def nearest_target(run, t: float, x: float, y: float) -> float:
    out = math.inf
    for rows in run.targets.values():
        k = np.argmin(abs(rows[:, 0] - t))
        if abs(rows[k, 0] - t) < 0.1:
            out = min(out, math.hypot(rows[k, 1] - x, rows[k, 2] - y))
    return out


@pytest.mark.parametrize('drop', [0.2, 0.5])
def test_tracks_stay_correct_and_state_never_rolls_back(drop):
    sc = load_scenario('paper')
    link = FaultyLink(FaultModel(FaultConfig(drop=drop, jitter=0.3, duplicate=0.1, seed=5)))
    stamps: dict = {}
    rollbacks = []
    stale: set = set()

    def watch(stage, ports, t, seconds, box):
        if stage.startswith('pursuit_'):
            # The stage's own odometry and every track it holds: never older than before.
            now = [('odom', ports.stage.odom[0] if ports.stage.odom else -1.0)]
            now += [(tid, tr.stamp) for tid, tr in ports.stage.pursuer.tracks.items()]
            for key, s in now:
                if s < stamps.get((stage, key), -math.inf):
                    rollbacks.append((t, stage, key))
                stamps[(stage, key)] = s
        if stage in ('planner', 'pursuit_0') and ports.refused.count:
            stale.add(ports.refused.last.split(' stamped')[0])
    run = run_in_process(sc, on_stage=watch, link=link)
    assert sum(link.lost.values()) > 0.8 * drop * sum(link.published.values())
    assert not rollbacks
    # The ports saw late messages (overtaken through the jitter) and refused them.
    assert {'pursuer_0/odom: odometry', 'pursuers/poses: poses'} <= stale
    # Every confirmed track is a target, one track per target, and both were caught.
    assert len(run.confirmed) == len(run.targets) == 2
    for t, x, y in run.confirmed.values():
        assert nearest_target(run, t, x, y) < 0.2
    assert sorted(c.target_id for c in run.captures) == [0, 1]


def odom(t: float, x: float):
    return cv.odometry_from_state(UnicycleState(x, 1.0, 0.0), t, 'pursuer_0/base_link')


def poses(sc, t: float, x: float):
    return cv.poses_to_msg(t, [UnicycleState(x, 1.0, 0.0)] * len(sc.pursuers))


def track(t: float, x: float):
    return cv.track_to_msg(TrackEstimate(4, t, x, 1.0, 0.1, 0.0))


def test_the_ports_keep_the_newest_state():
    sc = load_scenario('paper')
    pursuit = PursuitPorts(sc, 0)
    planner = PlannerPorts(sc)
    for t, x in ((2.0, 5.0), (1.0, 3.0)):  # the older one arrives last
        pursuit.take(names.pursuer_topic(0, names.ODOM), odom(t, x))
        pursuit.take(names.PURSUER_POSES, poses(sc, t, x))
        pursuit.take(names.TRACKS_CONFIRMED, track(t, x))
        pursuit.take(names.pursuer_topic(0, names.PLAN), cv.path_to_msg(t, [(x, 2.0)]))
        planner.take(names.PURSUER_POSES, poses(sc, t, x))
        planner.take(names.TRACKS_PARTIAL, track(t, x))
    assert pursuit.refused.count == 4 and planner.refused.count == 2
    inputs = pursuit._inputs
    assert inputs.odom[0] == 2.0 and inputs.odom[1].x == 5.0
    assert inputs.others[1].x == 5.0 and 0 not in inputs.others  # its own pose: odom's
    assert [tr.x for tr in inputs.tracks] == [5.0]
    assert inputs.plan == (2.0, [(5.0, 2.0)])
    assert planner._inputs.poses[0].x == 5.0
    assert [tr.x for tr, _ in planner._inputs.tracks] == [5.0]
    # Across steps too: the state taken at a step is not replaced by an older message.
    pursuit.step(2.0)
    pursuit.take(names.pursuer_topic(0, names.ODOM), odom(1.5, 4.0))
    pursuit.step(2.05)
    assert pursuit.stage.odom[0] == 2.0
    # A repeated plan would restart it: refused; a repeated pose is harmless: taken.
    pursuit.take(names.pursuer_topic(0, names.PLAN), cv.path_to_msg(2.0, [(5.0, 2.0)]))
    pursuit.take(names.pursuer_topic(0, names.ODOM), odom(2.0, 5.0))
    assert pursuit.refused.count == 6 and pursuit._inputs.odom[0] == 2.0


def commands(run_wire, topic: str) -> list[tuple[float, float, float]]:
    return [(ns * 1e-9, m.linear.x, m.angular.z) for tp, ns, m in run_wire if tp == topic]


# The planner forgets a track after 1.5 s (and sends its pursuer back to detection): here
# later, so that the pursuit's own watchdog is what stops the robot.
STALE_CONFIGS = StageConfigs(planner=PlannerConfig(track_timeout=10.0))


@pytest.fixture(scope='module')
def first_pursuit() -> tuple[int, float, float]:
    """``(pursuer, pursuit start, capture)`` of the default run's first capture."""
    run = run_in_process(load_scenario('paper'), STALE_CONFIGS)
    cap = min(run.captures, key=lambda c: c.stamp)
    start = max(t for t, i, m in run.modes if i == cap.pursuer and m == 'pursue' and
                t < cap.stamp)
    return cap.pursuer, start, cap.stamp


@pytest.mark.parametrize('cut,timeout', [
    ('odom', PursuitConfig().odom_timeout), ('tracks/*', PursuitConfig().track_timeout)])
def test_a_robot_whose_inputs_go_stale_is_stopped(first_pursuit, cut, timeout):
    # The pursuer of the first capture loses its odometry, or every track, halfway through
    # its pursuit (long before the capture).
    i, start, caught = first_pursuit
    at = round((start + caught) / 2 / 0.05) * 0.05
    assert at + timeout + 1.0 < caught
    sc = dataclasses.replace(load_scenario('paper'), duration=at + timeout + 3.0)
    topic = names.pursuer_topic(i, names.ODOM) if cut == 'odom' else cut
    link = FaultyLink(FaultModel(FaultConfig(drop=1.0)), [topic], start=at)
    cmd_vel = names.pursuer_topic(i, names.CMD_VEL)
    wire = []

    def keep(stage, ports, t, seconds, box):
        wire.extend((tp, round(t * 1e9), msg) for tp, msg in box if tp == cmd_vel)
    run = run_in_process(sc, STALE_CONFIGS, on_stage=keep, link=link)
    cmds = commands(wire, cmd_vel)
    before = [c for c in cmds if at - 0.5 <= c[0] < at]
    assert before and all(c[1:] != (0.0, 0.0) for c in before), 'standing before the cut'
    step = sc.step
    late = [c for c in cmds if c[0] > at + timeout + step + 1e-9]
    assert late and all(c[1] == 0.0 and c[2] == 0.0 for c in late)
    # Within the timeout: still moving (driving or turning) on its last state.
    assert any(c[1:] != (0.0, 0.0) for c in cmds if at <= c[0] < at + timeout - step)
    # The sim applies the zero command: the robot stands (its recorded odometry).
    rows = run.pursuers[i]
    still = rows[rows[:, 0] > at + timeout + 2 * step]
    assert np.ptp(still[:, 1]) == 0.0 and np.ptp(still[:, 2]) == 0.0


@pytest.mark.parametrize('delay_steps', [0, 1, 3, 6])
def test_a_late_odometry_is_carried_forward_to_the_pose_the_sim_reached(delay_steps):
    # The world core moves every pursuer with the pursuit stage's commands; the stage gets
    # its odometry delay_steps late (and only every other step). Carried forward with the
    # commands it sent, the late pose is where the sim put the robot (the sim saturates and
    # integrates on its own arrays).
    from mp_pursuit.stage import PursuitInputs, PursuitStage
    from mp_sim.world import World
    sc = load_scenario('paper')
    i = 3
    stage = PursuitStage(sc, i)
    p = sc.pursuers[i]
    stage.take(PursuitInputs(plan=(0.0, [(p.x - 1.5, p.y + 1.0), (p.x - 2.0, p.y - 0.5)])))
    world = World(sc)
    history = {0: world.pursuer_states()[i]}
    moved = 0
    for k in range(120):
        t = round(k * sc.step, 9)
        late = k - delay_steps
        odom = None
        if late >= 0 and late % 2 == 0:
            odom = (round(late * sc.step, 9), history[late])
        if stage.odom is not None:
            stamp, s = stage.odom if odom is None else odom
            got = stage.predicted(stamp, s, t)
            now = world.pursuer_states()[i]
            assert math.hypot(got.x - now.x, got.y - now.y) < 1e-9, (k, got, now)
            assert abs(math.remainder(got.theta - now.theta, math.tau)) < 1e-9
        out = stage.step(t, PursuitInputs(odom=odom) if odom is not None else None)
        assert len(stage.sent) <= delay_steps + 3  # only the commands since the stamp kept
        v = [0.0] * len(sc.pursuers)
        w = [0.0] * len(sc.pursuers)
        if out is not None:
            v[i], w[i] = out.v, out.w
            moved += out.v != 0.0 or out.w != 0.0
        world.step(v, w)
        history[k + 1] = world.pursuer_states()[i]
    assert moved > 50  # it drove (and turned) all along: the prediction had work to do
