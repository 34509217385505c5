"""The closed loop: nine processes over DDS in lockstep, against the in-process runner.

The multi-node run (the launcher's default, as fast as the lockstep chain goes) must be
the paper's run, in the paper's order, with every topic in its bag; and the deterministic
in-process runner must give the same run: the same detections, confirmations, captures and
mode changes, the same trajectories.
"""

from pathlib import Path
import re
import subprocess

from conftest import BIN, next_domain, subprocess_env
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
import yaml

from mp_bringup.bag import summarize
from mp_bringup.run_data import attribute_detections, detection_events, load_run, RunData
from mp_bringup.runner import run_in_process
from mp_msgs_py import names
from mp_msgs_py.scenario import load_scenario, scenario_path
from mp_msgs_py.startup import report_from_msg, unmatched, WRITER

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def launch(tmp: Path, scenario: str) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp / 'out'
    proc = subprocess.run([str(BIN / 'marco_polo'), '--scenario', scenario, '--output',
                           str(out), '--no-animation', '--time-limit', '600'],
                          capture_output=True, text=True, timeout=700,
                          env=subprocess_env(next_domain(), tmp))
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-4000:]
    sim_log = (out / 'logs' / 'sim.log').read_text()
    assert ', 0 lockstep timeouts' in sim_log, sim_log[-2000:]
    # Started on the nodes' reports that every endpoint matched, not on the graph's settle.
    assert re.search(r'starting after [0-9.]+ s: every endpoint of the 9 nodes matched',
                     sim_log), sim_log[:3000]
    return proc, out


def random_scenario(tmp: Path, seed: int) -> str:
    """Write the paper's map and sensors with random targets, clutter and misses."""
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['name'] = f'random_{seed}'
    del tree['targets']['scripted']
    tree['targets']['random'] = {'rate': 0.1, 'max_count': 3, 'seed': seed, 't_start': 0.0,
                                 't_end': 10.0}
    tree['simulation'].update(duration=40.0, seed=seed)
    tree['sensing'].update(p_detect=0.9, clutter_rate=0.2)
    path = tmp / f'random_{seed}.yaml'
    path.write_text(yaml.safe_dump(tree))
    return str(path)


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('closed_loop')
    proc, out = launch(tmp, 'paper')
    return proc, out, load_run(out / 'bag')


def assert_same_run(a: RunData, b: RunData) -> None:
    """Check that ``a`` (the runner) and ``b`` (the nodes, from the bag) are the same run."""
    assert a.detections.shape == b.detections.shape
    np.testing.assert_array_equal(a.detections, b.detections)
    key = [(c.stamp, c.pursuer, c.target_id) for c in a.captures]
    assert key == [(c.stamp, c.pursuer, c.target_id) for c in b.captures]
    assert a.confirmed.keys() == b.confirmed.keys()
    for tid in a.confirmed:
        np.testing.assert_allclose(a.confirmed[tid], b.confirmed[tid], atol=1e-9)
    assert [(i, m) for _, i, m in a.modes] == [(i, m) for _, i, m in b.modes]
    for (ta, _, _), (tb, _, _) in zip(a.modes, b.modes):
        assert abs(ta - tb) < 0.051, 'a mode change a step or more apart'
    assert a.collisions == b.collisions
    for i in a.pursuers:
        assert a.pursuers[i].shape == b.pursuers[i].shape
        np.testing.assert_allclose(a.pursuers[i], b.pursuers[i], rtol=0, atol=1e-9)
    np.testing.assert_allclose(a.tracks, b.tracks, rtol=0, atol=1e-9)


def test_the_paper_run_end_to_end(paper_run):
    proc, out, run = paper_run
    sc = load_scenario('paper')
    assert 'run completed' in proc.stdout
    for name in ('summary.txt', 'summary.json', 'run.png'):
        assert (out / name).is_file()
    # Both targets detected, confirmed and captured, by different pursuers, no collision.
    per_target = attribute_detections(run, gate=4 * sc.sensing.noise_sigma + 0.05)
    assert sorted(per_target) == [0, 1]
    assert all(len(d) for d in per_target.values())
    assert len(run.confirmed) == 2
    assert sorted(c.target_id for c in run.captures) == [0, 1]
    assert len({c.pursuer for c in run.captures}) == 2
    assert run.collisions == []


def test_the_narrative_holds_in_order(paper_run):
    _, _, run = paper_run
    sc = load_scenario('paper')
    dets = run.detections
    first_detection = dets[0, 0]
    # The first detections happen while every sensor stands still.
    for i, rows in run.pursuers.items():
        before = rows[rows[:, 0] <= first_detection + 1e-9]
        assert np.all(before[:, 4] == 0.0) and np.ptp(before[:, 1]) == 0.0, f'pursuer_{i}'
    changes = [(t, i, m) for t, i, m in run.modes if t > 0.0]
    # A sensor is sent to observe only after some target's second detection event.
    first_observe = next(t for t, _, m in changes if m == 'observe')
    per_target = attribute_detections(run, gate=4 * sc.sensing.noise_sigma + 0.05)
    events_then = {tid: detection_events(d[d[:, 0] <= first_observe + 1e-9])
                   for tid, d in per_target.items()}
    assert max(events_then.values()) >= 2, events_then
    # Each confirmation sends a pursuer at once (the same step), and no pursuit before.
    pursue = [(t, i) for t, i, m in changes if m == 'pursue']
    assert len(pursue) == 2
    confirmed_at = sorted(t for t, _, _ in run.confirmed.values())
    assert min(t for t, _ in pursue) >= first_observe
    for (t, _), tc in zip(sorted(pursue), confirmed_at):
        assert abs(t - tc) < 0.051, (pursue, confirmed_at)
    # And after its capture, each pursuer goes back to detection.
    for cap in run.captures:
        back = [t for t, i, m in changes if i == cap.pursuer and m == 'detect' and
                t >= cap.stamp - 1e-9]
        assert back and back[0] - cap.stamp < 0.051


def test_the_bag_holds_every_topic(paper_run):
    _, out, run = paper_run
    sc = load_scenario('paper')
    topics = {s.topic: s.count for s in summarize(out / 'bag')[0]}
    steps = round(sc.duration / sc.step) + 1
    system = [names.CLOCK, *(f'/{t}' for t in (
        names.GROUND_TRUTH_TARGETS, names.TARGET_EXITS, names.TRACKS_PARTIAL,
        names.TRACKS_CONFIRMED, names.TRACK_EVENTS, names.WORLD_MARKERS, names.SIM_MARKERS,
        names.TRACK_MARKERS, names.PLAN_MARKERS, names.SIM_STEP_DONE,
        names.TRACKER_STEP_DONE, names.PLANNER_STEP_DONE, names.PURSUER_POSES))]
    per_pursuer = [f'/{names.pursuer_topic(i, t)}' for i in range(len(sc.pursuers)) for t in (
        names.CMD_VEL, names.ODOM, names.DETECTIONS, names.CAPTURES, names.COLLISIONS,
        names.PLAN, names.MODE, names.TARGET, names.INTERCEPT_POINT, names.INTERCEPT_PATH)]
    missing = [t for t in system + per_pursuer if t not in topics]
    assert not missing
    # Every node's reports of its matched endpoints, read back by rosbags: the last of each
    # (at its first step) holds the whole run matched, exactly.
    with AnyReader([out / 'bag']) as reader:
        reports = dict(report_from_msg(reader.deserialize(raw, c.msgtype)) for c, _, raw in
                       reader.messages([c for c in reader.connections
                                        if c.topic == f'/{names.STARTUP_MATCHES}']))
    assert sorted(reports) == sorted(['/sim', '/recorder', '/tracker', '/planner', *(
        f'/{names.pursuer_namespace(i)}/pursuit' for i in range(len(sc.pursuers)))])
    assert reports['/planner'][WRITER, f'/{names.pursuer_topic(0, names.PLAN)}'] == (2,)
    assert unmatched(reports) == []
    # One message per step on the lockstep topics, from the first step to the last.
    for topic in (names.CLOCK, f'/{names.SIM_STEP_DONE}', f'/{names.TRACKER_STEP_DONE}',
                  f'/{names.PLANNER_STEP_DONE}', f'/{names.PURSUER_POSES}',
                  *(f'/{names.pursuer_topic(i, names.ODOM)}' for i in range(len(sc.pursuers)))):
        assert topics[topic] == steps, topic
    for i in range(len(sc.pursuers)):
        assert topics[f'/{names.pursuer_topic(i, names.CMD_VEL)}'] >= steps - 1


def test_the_in_process_runner_gives_the_same_run(paper_run):
    _, _, run = paper_run
    assert_same_run(run_in_process(load_scenario('paper')), run)


def test_the_summaries_are_the_same_byte_for_byte(paper_run, tmp_path):
    _, out, _ = paper_run
    twin = tmp_path / 'in_process'
    proc = subprocess.run([str(BIN / 'marco_polo'), '--in-process', '--output', str(twin),
                           '--no-animation'], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    nodes, runner = (out / 'summary.json').read_bytes(), (twin / 'summary.json').read_bytes()
    assert nodes == runner, (nodes.decode()[:3000], runner.decode()[:3000])
    # The mode changes are timed by the planner's decisions (sim time), not by their arrival.
    assert b'"mode_changes"' in nodes


@pytest.mark.parametrize('seed', [2, 6])
def test_same_run_on_random_scenarios(tmp_path, seed):
    path = random_scenario(tmp_path, seed)
    expected = run_in_process(load_scenario(path))
    assert len(expected.detections) > 0, 'the scenario must have something to track'
    _, out = launch(tmp_path, path)
    assert_same_run(expected, load_run(out / 'bag'))
