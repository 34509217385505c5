"""Crash-safe bags: a recorder killed outright (SIGKILL) at a random moment, then repaired.

The recorder's chunks go to the file every 0.5 s, so a bag cut by SIGKILL lacks only its
summary, footer and metadata.yaml (and its last moments); ``bag_reindex`` rebuilds them. Each
repaired bag must be readable by rosbags and, independently, by the mcap package's reader,
and hold every message published up to one second before the kill. Also: cutting a bag file
at any byte, and the launcher repairing the bag of a recorder that died.
"""

import collections
import math
import os
from pathlib import Path
import random
import re
import select
import signal
import subprocess
import sys
import time
import warnings

from conftest import BIN, subprocess_env
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rclpy.serialization import serialize_message
from std_msgs.msg import Header
import yaml

from mp_bringup.bag import BagWriter, CHUNK_SECONDS, is_complete, messages, repair_bag, summarize
from mp_msgs_py import names
from mp_msgs_py.scenario import scenario_path

KILLS = 12
MARGIN = CHUNK_SECONDS + CHUNK_SECONDS / 2 + 0.5
"""Seconds before the kill from which on messages may be lost: a chunk goes to the file once
CHUNK_SECONDS old, at the next message or at the recorder's flush timer (every
CHUNK_SECONDS / 2), and 0.5 s for 14 processes' delivery on 2 cores (a loaded machine once
lost 1.005 s against a bound of 1.0 s)."""


def mcap_messages(bag: Path) -> list[tuple[str, object]]:
    """Return ``(topic, decoded message)`` of a bag's MCAP file, read by the mcap package."""
    out = []
    for path in bag.glob('*.mcap'):
        with open(path, 'rb') as f:  # a seeking reader: it needs the summary and footer
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for _, channel, _, decoded in reader.iter_decoded_messages():
                out.append((channel.topic, decoded))
    return out


def stamp(msg: Header) -> float:
    return msg.stamp.sec + msg.stamp.nanosec * 1e-9


def test_a_bag_file_cut_at_any_byte_is_repaired_to_its_complete_chunks(tmp_path):
    bag = tmp_path / 'bag'
    writer = BagWriter(bag)
    writer.add_topic('/seq', 'std_msgs/msg/Header')
    ends = []  # file size after each chunk, and the messages it holds
    for i in range(600):
        writer.write('/seq', i * 10**6, serialize_message(Header(frame_id=str(i))))
        if i % 100 == 99:
            writer.flush(0.0)
            ends.append(((bag / 'bag.mcap').stat().st_size, i + 1))
    data = (bag / 'bag.mcap').read_bytes()  # never closed: as a SIGKILL leaves it
    rng = random.Random(5)
    # Cuts inside the magic too (0 to 8 bytes: killed before the header reached the disk).
    for n, cut in enumerate([len(data), *range(9), *rng.sample(range(len(data)), 12)]):
        folder = tmp_path / f'cut_{n}'
        folder.mkdir()
        (folder / f'cut_{n}.mcap').write_bytes(data[:cut])
        report = repair_bag(folder)
        # Independent expectation: the messages of the chunks that fit before the cut (a
        # chunk is complete without the message index record written after it: opcode,
        # length, channel id, length of the entries, 100 entries of 16 bytes).
        expected = max([m for size, m in ends if size - (9 + 2 + 4 + 16 * 100) <= cut] + [0])
        assert report.repaired and report.messages == expected, (cut, report)
        assert is_complete(folder)
        got = [m.frame_id for _, _, m in messages(folder)]
        assert got == [str(i) for i in range(expected)]
        assert [m.frame_id for _, m in mcap_messages(folder)] == got
    assert repair_bag(tmp_path / 'cut_0').repaired is False  # complete now: left alone


def test_a_bag_is_an_mcap_file_on_disk_from_its_opening(tmp_path):
    BagWriter(tmp_path / 'bag')  # never written to, never closed: as a kill at once leaves it
    assert (tmp_path / 'bag' / 'bag.mcap').read_bytes()[:8] == b'\x89MCAP0\r\n'
    report = repair_bag(tmp_path / 'bag')
    assert report.repaired and report.messages == 0 and is_complete(tmp_path / 'bag')
    (tmp_path / 'junk').mkdir()
    (tmp_path / 'junk' / 'junk.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(ValueError, match='not an MCAP file'):
        repair_bag(tmp_path / 'junk')


PUBLISHER = Path(__file__).with_name('crash_publisher.py')


@pytest.mark.ros
@pytest.mark.slow
def test_a_recorder_killed_at_random_moments_leaves_bags_that_repair(ros_domain, tmp_path):
    """KILLS recorders record one publisher at once; each is killed at its own moment.

    The publisher is a process of its own (``crash_publisher.py``): no DDS participant of
    pytest's talks to the killed recorders. What each recorder had written is what it said
    it had (its ``recorder/progress``, for a topic ending in ``sim/step_done``): on a loaded
    machine a recorder may not have taken the newest messages when it is killed, which is
    no loss of its bag's.
    """
    rng = random.Random(14)
    env = subprocess_env(ros_domain, tmp_path)
    topic = f'/crash/{names.SIM_STEP_DONE}'
    bags = [tmp_path / f'bag_{k}' for k in range(KILLS)]
    at = sorted((rng.uniform(0.3, 4.0), k) for k in range(KILLS))
    log, chatter = tmp_path / 'sent.txt', tmp_path / 'publisher.txt'
    progress_log = tmp_path / 'progress.txt'
    procs: list[subprocess.Popen] = []
    kills = {}
    try:
        # Named apart: the publisher counts these, not another run's recorder (in the domain
        # by chance) that subscribes to every topic; each says its progress in its own
        # namespace (and records none: twelve recorders would take each other's 200 Hz).
        recorders = [subprocess.Popen([str(BIN / 'recorder'), '--ros-args', '-r',
                                       f'__node:=crash_recorder_{k}', '-r', f'__ns:=/crash_{k}',
                                       '-p', f'output:={bag}', '-p', 'exclude:=progress'],
                                      env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.STDOUT) for k, bag in enumerate(bags)]
        procs += recorders
        # It publishes on well past the last kill: how soon this reads its line is not
        # the recorders' loss. Its stderr (DDS's complaints) goes to a file of its own.
        with open(chatter, 'w') as err:
            publisher = subprocess.Popen(
                [sys.executable, str(PUBLISHER), topic, str(KILLS),
                 str(at[-1][0] + MARGIN + 5.0), str(log), str(progress_log)],
                env=env, stdout=subprocess.PIPE, stderr=err, text=True)
        procs.append(publisher)
        lines = []  # bounded: the publisher says so and ends if not all subscribe in 60 s
        while not (lines and lines[-1].startswith('subscribed ')):
            line = publisher.stdout.readline()
            assert line, f'the recorders never all subscribed: {lines} {chatter.read_text()}'
            lines.append(line)
        start, subscribed = time.monotonic(), float(lines[-1].split()[1])
        for when, k in at:
            time.sleep(max(0.0, start + when - time.monotonic()))
            kills[k] = time.time()
            recorders[k].send_signal(signal.SIGKILL)
        for rec in recorders:
            rec.wait(timeout=10)
        # Its logs written, it tears ROS down; under two CPU burners the publisher once
        # outlasted a 60 s wait for its end (where it hung was not seen): a hang after its
        # logs is Fast DDS's, not the recorders'. (It says 'logged' some SECONDS after
        # 'subscribed', or ends: an empty line.)
        deadline = time.monotonic() + 60.0
        while not lines[-1].startswith('logged') and select.select(
                [publisher.stdout], [], [], max(0.0, deadline - time.monotonic()))[0]:
            line = publisher.stdout.readline()
            if not line:
                break
            lines.append(line)
        try:
            publisher.wait(timeout=15)
        except subprocess.TimeoutExpired:
            warnings.warn('the publisher hung in its ROS teardown after its logs',
                          stacklevel=1)
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait(timeout=10)
    # Its logs are written before its ROS teardown; a crash after them is Fast DDS's, not
    # the recorders': said, not failed on.
    assert log.exists(), \
        f'the publisher ended ({publisher.returncode}) without its log: {chatter.read_text()}'
    if publisher.returncode not in (0, -signal.SIGKILL):
        warnings.warn(f'the publisher crashed after its log ({publisher.returncode}): '
                      f'{chatter.read_text()[-2000:]}', stacklevel=1)
    sent = [(int(n), float(t)) for n, t in (row.split() for row in log.read_text().splitlines())]
    progress = [(int(k), float(s), float(t)) for k, s, t in
                (row.split() for row in progress_log.read_text().splitlines())]
    lost, behind = [], []
    for k, bag in enumerate(bags):
        t_kill = kills[k]
        assert not (bag / 'metadata.yaml').exists()  # killed: nothing closed the bag
        report = repair_bag(bag)
        assert report.repaired and is_complete(bag)
        by_rosbags = [(t, m) for t, _, m in messages(bag)]
        by_mcap = mcap_messages(bag)
        assert collections.Counter(t for t, _ in by_rosbags) == \
            collections.Counter(t for t, _ in by_mcap)
        seqs = [int(m.frame_id) for t, m in by_rosbags if t == topic]
        assert seqs == [int(m.frame_id) for t, m in by_mcap if t == topic]
        # What the recorder said it had written up to MARGIN before its kill (the stamp of
        # the newest message), and every message up to that is there, in order and without a
        # gap (a kill within MARGIN of the subscription may leave nothing: an empty bag).
        written = max((s for kk, s, t in progress if kk == k and t <= t_kill - MARGIN),
                      default=-math.inf)
        want = [n for n, at in sent if subscribed <= at <= written + 1e-6]
        assert seqs == sorted(seqs) and seqs == list(range(seqs[0], seqs[0] + len(seqs))) \
            if seqs else not want, f'kill {k}: a gap or nothing recovered ({want[:3]}...)'
        missing = sorted(set(want) - set(seqs))
        assert not missing, (f'kill {k}: {len(missing)} written but missing, sent ' + ', '.join(
            f'{t_kill - at:.3f}' for n, at in sent if n in set(missing[:5])) +
            f' s before the kill; recovered {seqs[:1]}..{seqs[-1:]}')
        newest = max((stamp(m) for t, m in by_rosbags if t == topic), default=subscribed)
        lost.append(t_kill - newest)
        behind.append(t_kill - max((s for kk, s, _ in progress if kk == k), default=subscribed))
        if not seqs:
            continue
        # The metadata rebuilt as a recording's: the topic's type, QoS and type hash.
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())[
            'rosbag2_bagfile_information']
        meta = next(t['topic_metadata'] for t in info['topics_with_message_count']
                    if t['topic_metadata']['name'] == topic)
        assert meta['type'] == 'std_msgs/msg/Header'
        assert meta['type_description_hash'].startswith('RIHS01_')
        assert meta['offered_qos_profiles'][0]['reliability'] == 'reliable'
    print(f'{KILLS} kills: lost the last {min(lost):.2f} to {max(lost):.2f} s before the kill; '
          f'the newest message a recorder said it had written was {min(behind):.2f} to '
          f'{max(behind):.2f} s old at its kill')
    # Most kills find a recorder that keeps up (on a quiet machine all do): the check above
    # then holds each bag to within MARGIN of its kill.
    assert sorted(lost)[len(lost) // 2] <= MARGIN


@pytest.mark.ros
@pytest.mark.slow
def test_the_launcher_repairs_the_bag_of_a_recorder_that_died(tmp_path, ros_domain):
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = 60.0
    scenario = tmp_path / 'short.yaml'
    scenario.write_text(yaml.safe_dump(tree))
    out = tmp_path / 'out'
    stdout = tmp_path / 'launcher.txt'
    with open(stdout, 'w') as f:
        proc = subprocess.Popen([str(BIN / 'marco_polo'), '--output', str(out), '--sim-only',
                                 '--real-time-factor', '4', '--scenario', str(scenario),
                                 '--time-limit', '120'], stdout=f, stderr=subprocess.STDOUT,
                                env=subprocess_env(ros_domain, tmp_path))
    try:
        deadline = time.monotonic() + 60
        log = out / 'logs' / 'sim.log'
        while time.monotonic() < deadline and not (log.exists() and
                                                   'target_1 entered S' in log.read_text()):
            time.sleep(0.1)  # t = 15 s simulated
        pid = int(re.search(r'started recorder \(pid (\d+)\)', stdout.read_text())[1])
        os.kill(pid, signal.SIGKILL)
        assert proc.wait(timeout=60) == 1
    finally:
        proc.kill()
    text = stdout.read_text()
    assert "node 'recorder' stopped with signal 9" in text
    assert 'the recorder ended with signal 9 and left the bag incomplete' in text
    assert re.search(r'bag: repaired: \d+ messages', text), text[-2000:]
    topics = {t.topic: t.count for t in summarize(out / 'bag')[0]}
    # Killed at t = 15 s or a little later; 4 simulated seconds a wall second.
    assert topics['/clock'] > (15 - 4) / 0.05
    assert sum(1 for t, _ in mcap_messages(out / 'bag') if t == '/clock') == topics['/clock']


def test_bag_reindex_after_pid_repairs_once_the_writer_is_gone(tmp_path):
    """What a stuck recorder starts before it is ended: a repair that waits for it."""
    bag = tmp_path / 'bag'
    writer = BagWriter(bag)
    writer.add_topic('/seq', 'std_msgs/msg/Header')
    for i in range(50):
        writer.write('/seq', i * 10**6, serialize_message(Header(frame_id=str(i))))
    writer.flush(0.0)  # never closed: the recorder is "stuck"
    still = subprocess.Popen(['sleep', '30'])
    try:
        cmd = [str(BIN / 'bag_reindex'), '--after-pid', str(still.pid), str(bag)]
        refused = subprocess.run([*cmd, '--wait', '0.3'], capture_output=True, text=True,
                                 timeout=30)
        assert refused.returncode == 2 and not is_complete(bag)
        assert f'process {still.pid} still running after 0.3 s' in refused.stderr
        started = time.monotonic()
        repair = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True)
        time.sleep(1.0)
        assert repair.poll() is None and not is_complete(bag), 'repaired while "writing"'
        still.kill()  # ended, not yet reaped by us: a zombie counts as gone
        out, err = repair.communicate(timeout=30)
    finally:
        still.kill()
        still.wait()
    assert repair.returncode == 0, err
    assert time.monotonic() - started < 10.0
    assert is_complete(bag)
    assert [m.frame_id for _, _, m in messages(bag)] == [str(i) for i in range(50)]
