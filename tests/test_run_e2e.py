"""The launcher end to end: processes over DDS, a complete bag, the summary, the failures."""

import collections
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from conftest import BIN, subprocess_env
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest

from mp_bringup.bag import summarize
from mp_bringup.launcher import NodeSpec, prepare_output, run
from mp_bringup.run_data import load_run
from mp_msgs_py.scenario import load_scenario
from mp_sim.world import World

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def mcap_counts(bag: Path) -> collections.Counter:
    """Count messages per topic with the mcap package's own ROS 2 decoder."""
    counts: collections.Counter = collections.Counter()
    for path in bag.glob('*.mcap'):
        with open(path, 'rb') as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                counts[channel.topic] += 1
    return counts


@pytest.fixture(scope='module')
def paper_run(tmp_path_factory):
    """Run the default scenario once with the simulator alone (the robots stand still)."""
    from conftest import next_domain
    tmp = tmp_path_factory.mktemp('run')
    out = tmp / 'out'
    proc = subprocess.run([str(BIN / 'marco_polo'), '--output', str(out), '--sim-only',
                           '--real-time-factor', '0', '--time-limit', '120'],
                          capture_output=True, text=True, timeout=180,
                          env=subprocess_env(next_domain(), tmp))
    return proc, out


def test_default_run_completes(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert 'run completed' in proc.stdout
    for name in ('summary.txt', 'summary.json', 'run.png', 'run.gif', 'logs/sim.log',
                 'logs/recorder.log'):
        assert (out / name).is_file(), name
    from PIL import Image
    assert Image.open(out / 'run.gif').n_frames == 121  # one per simulated second, 0..120
    assert '[sim' in proc.stdout and '[recorder' in proc.stdout  # prefixed node output


def test_bag_holds_every_step_and_readers_agree(paper_run):
    _, out = paper_run
    sc = load_scenario('paper')
    topics, start, end = summarize(out / 'bag')
    by_rosbags = {t.topic: t.count for t in topics}
    steps = round(sc.duration / sc.step)
    assert by_rosbags['/clock'] == steps + 1
    for i in range(len(sc.pursuers)):
        assert by_rosbags[f'/pursuer_{i}/odom'] == steps + 1
    assert by_rosbags['/markers/world'] == 1
    by_mcap = mcap_counts(out / 'bag')
    assert {t: n for t, n in by_rosbags.items() if n} == dict(by_mcap)
    assert end == pytest.approx(sc.duration)


def test_bag_matches_the_world_run_in_process(paper_run):
    """The multi-process run and the core stepped here agree detection for detection."""
    _, out = paper_run
    sc = load_scenario('paper')
    world = World(sc)
    expected = []
    while not world.finished:
        expected += [(d.detection.stamp, d.detection.sensor, d.detection.x, d.detection.y)
                     for d in world.step([0.0] * 5, [0.0] * 5).detections]
    got = load_run(out / 'bag').detections
    assert len(got) == len(expected) > 100
    for row, exp in zip(sorted(map(tuple, got)), sorted(expected)):
        assert row == pytest.approx(exp, abs=1e-9)


def test_summary(paper_run):
    _, out = paper_run
    s = json.loads((out / 'summary.json').read_text())
    assert s['targets_entered'] == 2 and s['targets_detected'] == 2
    assert s['targets_left'] == 2 and s['collisions'] == 0
    assert s['false_alarms'] == 0  # no clutter in the default scenario


def test_ctrl_c_leaves_a_complete_bag(tmp_path, ros_domain):
    out = tmp_path / 'out'
    proc = subprocess.Popen([str(BIN / 'marco_polo'), '--output', str(out),
                             '--real-time-factor', '1'], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True,
                            env=subprocess_env(ros_domain, tmp_path))
    deadline = time.monotonic() + 60
    log = out / 'logs/sim.log'
    while time.monotonic() < deadline and not (log.exists() and 'entered S' in log.read_text()):
        time.sleep(0.1)  # every node up and the sim stepping (target_0 enters at t = 2 s)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, stdout
    topics, start, end = summarize(out / 'bag')
    counts = {t.topic: t.count for t in topics}
    assert counts['/clock'] > 10
    assert end > 2.0
    for node in ('tracker', 'planner', 'pursuit_0'):
        assert (out / 'logs' / f'{node}.log').exists()  # the whole system ran
    assert sum(mcap_counts(out / 'bag').values()) == sum(counts.values())


def test_a_dying_node_stops_the_run(tmp_path, ros_domain):
    crasher = tmp_path / 'crasher'
    crasher.write_text(f'#!{sys.executable}\nimport sys, time\nprint("about to fail")\n'
                       'time.sleep(1.0)\nsys.exit(3)\n')
    crasher.chmod(0o755)
    out = tmp_path / 'out'
    prepare_output(out)
    log = tmp_path / 'launcher.txt'
    specs = [NodeSpec('crasher', str(crasher)),
             NodeSpec('sim', 'sim', params={'scenario': 'paper', 'real_time_factor': 1.0})]
    env = subprocess_env(ros_domain, tmp_path)
    env['PATH'] = f'{BIN}{os.pathsep}{env.get("PATH", "")}'
    with open(log, 'w') as f:
        t0 = time.monotonic()
        status = run(specs, out, out=f, env=env, time_limit=60)
    text = log.read_text()
    assert status == 1, text
    assert "node 'crasher' stopped with exit code 3" in text and 'about to fail' in text
    assert time.monotonic() - t0 < 30
    assert 'finished' not in (out / 'logs/sim.log').read_text()  # the sim was stopped early


def test_output_folder_that_is_not_a_run_is_never_replaced(tmp_path):
    keep = tmp_path / 'precious'
    keep.mkdir()
    (keep / 'data.txt').write_text('x')
    proc = subprocess.run([str(BIN / 'marco_polo'), '--output', str(keep)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 2 and 'not a marco_polo run folder' in proc.stderr
    assert (keep / 'data.txt').read_text() == 'x'


def test_bag_summary_exports_the_run_to_numpy(paper_run, tmp_path):
    _, out = paper_run
    npz = tmp_path / 'run.npz'
    proc = subprocess.run([str(BIN / 'bag_summary'), str(out / 'bag'), '--npz', str(npz)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert 'messages:' in proc.stdout and '/pursuer_0/odom' in proc.stdout
    arrays = np.load(npz)
    sc = load_scenario('paper')
    steps = round(sc.duration / sc.step)
    for i in range(len(sc.pursuers)):
        assert arrays[f'pursuer_{i}'].shape == (steps + 1, 6)
    assert arrays['detections'].shape[1] == 4 and len(arrays['detections']) > 100
    assert set(arrays.files) >= {'target_0', 'target_1', 'tracks', 'captures', 'exits'}
    assert len(arrays['exits']) == 2
