"""The launcher end to end: processes over DDS, a complete bag, the summary, the failures."""

import collections
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import time

from conftest import BIN, spin_until, subprocess_env
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
import yaml

from mp_bringup.bag import summarize
from mp_bringup.launcher import NodeSpec, prepare_output, run
from mp_bringup.run_data import load_run
from mp_msgs_py.scenario import load_scenario, scenario_path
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


def publishers_here(ctx, tmp_path: Path) -> tuple[dict[str, list], dict[str, str]]:
    """Return the sim's and the recorder's publishers as rclpy sees them, built here.

    By topic: the publishers' QoS profiles (what the nodes' code asks for) and the RIHS01
    type hash the rmw reports in the graph.
    """
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from mp_bringup.recorder_node import RecorderNode
    from mp_sim.sim_node import SimNode
    # The sim as the launcher starts it (lockstep: its step notices are published too).
    nodes = [SimNode(context=ctx, parameter_overrides=[Parameter('scenario', value='paper'),
                                                       Parameter('lockstep', value=True)]),
             RecorderNode(context=ctx, parameter_overrides=[
                 Parameter('output', value=str(tmp_path / 'probe_bag'))])]
    probe = Node('probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    for n in nodes + [probe]:
        executor.add_node(n)
    profiles: dict[str, list] = {}
    for n in nodes:
        for pub in n.publishers:
            profiles.setdefault(pub.topic_name, []).append(pub.qos_profile)
    assert spin_until(executor, lambda: all(probe.get_publishers_info_by_topic(t)
                                            for t in profiles), 10.0)
    hashes = {t: str(probe.get_publishers_info_by_topic(t)[0].topic_type_hash)
              for t in profiles}
    nodes[1].close()
    for n in nodes + [probe]:
        n.destroy_node()
    return profiles, hashes


def test_bag_records_the_publishers_qos_and_type_hashes(paper_run, ros_context, tmp_path):
    _, out = paper_run
    profiles, hashes = publishers_here(ros_context, tmp_path)
    info = yaml.safe_load((out / 'bag/metadata.yaml').read_text())['rosbag2_bagfile_information']
    in_yaml = {t['topic_metadata']['name']: t['topic_metadata']
               for t in info['topics_with_message_count']}
    in_mcap = {}
    for path in (out / 'bag').glob('*.mcap'):
        with open(path, 'rb') as f:  # the mcap package's reader, independently of rosbags
            in_mcap.update({c.topic: dict(c.metadata)
                            for c in make_reader(f).get_summary().channels.values()})
    # Every node has these two (rclpy's own; the start-up reports of mp_msgs_py.startup).
    own = sorted(t for t in profiles if t not in ('/parameter_events', '/startup/matches'))
    assert len(own) > 20 and set(own) <= set(in_yaml) and set(own) <= set(in_mcap)
    for topic in own:
        offered = in_yaml[topic]['offered_qos_profiles']
        assert yaml.safe_load(in_mcap[topic]['offered_qos_profiles']) == offered, topic
        # One publisher each (a sim-only run), with its real policies and depth.
        (p,) = profiles[topic]
        assert [(o['history'], o['depth'], o['reliability'], o['durability']) for o in offered] \
            == [('keep_last', p.depth, p.reliability.name.lower(), p.durability.name.lower())], \
            topic
        assert hashes[topic].startswith('RIHS01_')
        assert in_mcap[topic]['topic_type_hash'] == hashes[topic], topic
        assert in_yaml[topic]['type_description_hash'] == hashes[topic], topic
    # The figures of the contract (mp_msgs_py/qos.py), spelled out.
    depth = {t: (o[0]['durability'], o[0]['depth'])
             for t, o in ((t, in_yaml[t]['offered_qos_profiles']) for t in own)}
    assert depth['/clock'] == ('volatile', 100)
    assert depth['/markers/world'] == ('transient_local', 1)
    assert depth['/pursuer_0/captures'] == ('transient_local', 100)
    assert depth['/pursuer_0/odom'] == ('volatile', 100)
    # rclpy's own topic, one profile per publisher found when the recorder subscribed.
    events = in_yaml['/parameter_events']['offered_qos_profiles']
    assert events and all(o['depth'] == profiles['/parameter_events'][0].depth for o in events)
    reports = in_yaml['/startup/matches']['offered_qos_profiles']
    assert reports and all((o['durability'], o['depth']) == ('transient_local', 1)
                           for o in reports)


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
    assert stdout.rstrip().endswith('marco_polo: run interrupted (exit 130)'), stdout[-2000:]
    assert 'run failed' not in stdout
    # Every node stopped between two callbacks: none cut short by the signal (it was logged
    # as a FATAL exception with its traceback, its context already gone).
    ugly = [line for line in stdout.splitlines()
            if 'Traceback' in line or '[FATAL]' in line or 'context is invalid' in line]
    assert not ugly, ugly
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
             NodeSpec('sim', 'sim', package='mp_sim',
                      params={'scenario': 'paper', 'real_time_factor': 1.0})]
    env = subprocess_env(ros_domain, tmp_path)
    with open(log, 'w') as f:
        t0 = time.monotonic()
        status = run(specs, out, out=f, env=env, time_limit=60)
    text = log.read_text()
    assert status == 1, text
    assert "node 'crasher' stopped with exit code 3" in text and 'about to fail' in text
    assert time.monotonic() - t0 < 30
    assert 'finished' not in (out / 'logs/sim.log').read_text()  # the sim was stopped early


def short_scenario(tmp_path: Path, duration: float) -> Path:
    """Write the default scenario cut to ``duration`` simulated seconds; return its path."""
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = duration
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


def test_time_limit_is_a_failed_run(tmp_path, ros_domain):
    out = tmp_path / 'out'
    t0 = time.monotonic()
    proc = subprocess.run([str(BIN / 'marco_polo'), '--output', str(out), '--sim-only',
                           '--no-record', '--real-time-factor', '1', '--time-limit', '3'],
                          capture_output=True, text=True, timeout=120,
                          env=subprocess_env(ros_domain, tmp_path))
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr
    assert 'the run took longer than 3 s, stopping' in proc.stdout
    assert proc.stdout.rstrip().endswith('marco_polo: run failed (exit 1)')
    assert time.monotonic() - t0 < 60
    assert 'finished' not in (out / 'logs/sim.log').read_text()  # 120 s at real time: stopped


def test_nodes_are_never_taken_from_path(tmp_path, ros_domain):
    """The venv install: the nodes' modules with this Python, not a `sim` found on PATH."""
    fake_bin = tmp_path / 'fake_bin'
    fake_bin.mkdir()
    marker = tmp_path / 'fake_sim_ran'
    for name in ('sim', 'recorder', 'python', 'python3'):
        (fake_bin / name).write_text(f'#!/bin/sh\necho {name} >> {marker}\nexit 0\n')
        (fake_bin / name).chmod(0o755)
    env = subprocess_env(ros_domain, tmp_path)
    env['PATH'] = f'{fake_bin}{os.pathsep}{env.get("PATH", "")}'
    env.pop('AMENT_PREFIX_PATH', None)  # as scripts/bootstrap.sh leaves it
    out = tmp_path / 'out'
    proc = subprocess.run([str(BIN / 'marco_polo'), '--output', str(out), '--sim-only',
                           '--no-animation', '--scenario', str(short_scenario(tmp_path, 2.0)),
                           '--time-limit', '120'],
                          capture_output=True, text=True, timeout=180, env=env)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr
    assert not marker.exists(), marker.read_text()
    started = dict(m.groups() for m in re.finditer(
        r'^marco_polo: started (\S+) \(pid \d+\): (.*)$', proc.stdout, re.MULTILINE))
    assert started == {'recorder': f'{sys.executable} -m mp_bringup.recorder_node',
                       'sim': f'{sys.executable} -m mp_sim.sim_node'}
    topics = {t.topic: t.count for t in summarize(out / 'bag')[0]}
    assert topics['/clock'] == 2.0 / 0.05 + 1  # the real sim ran, every step recorded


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
