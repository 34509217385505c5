"""``bag_summary`` as a command line tool: its output into a pipe that closes early."""

from pathlib import Path
import subprocess

from conftest import BIN
import numpy as np
import pytest
from rosbags.typesys import get_typestore, Stores

from mp_bringup.bag import BagWriter, offered_qos

TOPICS = 200
LONG = '/with_a_rather_long_name' * 16
"""TOPICS lines of this length fill a pipe's buffer (64 kB) before the reader stops."""


@pytest.fixture(scope='module')
def bag(tmp_path_factory) -> Path:
    """Return a bag of TOPICS topics, one std_msgs/Header message on each."""
    path = tmp_path_factory.mktemp('bag') / 'bag'
    store = get_typestore(Stores.ROS2_JAZZY)
    header = store.types['std_msgs/msg/Header']
    stamp = store.types['builtin_interfaces/msg/Time']
    bag = BagWriter(path)
    for i in range(TOPICS):
        topic = f'/topic_{i:04d}{LONG}'
        bag.add_topic(topic, 'std_msgs/msg/Header',
                      [offered_qos('reliable', 'volatile', 'keep_last', 10)])
        raw = store.serialize_cdr(header(stamp=stamp(sec=i, nanosec=0), frame_id='map'),
                                  'std_msgs/msg/Header')
        bag.write(topic, i * 10**9, bytes(raw))
    bag.close()
    return path


def test_reader_gone_before_the_first_line(bag, tmp_path):
    assert TOPICS * len(LONG) > 65536
    npz = tmp_path / 'run.npz'
    err = tmp_path / 'stderr.txt'
    with open(err, 'w') as stderr:
        proc = subprocess.Popen([str(BIN / 'bag_summary'), str(bag), '--npz', str(npz)],
                                stdout=subprocess.PIPE, stderr=stderr)
        proc.stdout.close()  # before the tool has written anything (it is still importing)
        code = proc.wait(timeout=120)
    assert err.read_text() == ''  # no traceback, no "Exception ignored"
    assert code == 0
    assert set(np.load(npz).files) >= {'detections', 'tracks'}  # the file work still done


def test_piped_into_head(bag):
    proc = subprocess.run(['bash', '-c', 'set -o pipefail; "$0" "$1" | head -n 3', str(BIN /
                           'bag_summary'), str(bag)], capture_output=True, text=True,
                          timeout=120)
    assert proc.stderr == ''
    assert proc.returncode == 0
    assert proc.stdout.splitlines() == [
        f'bag: {bag}', f'duration: {TOPICS - 1}.000 s (from 0.000 to {TOPICS - 1}.000 s)',
        f'messages: {TOPICS} on {TOPICS} topics']


def test_whole_listing_without_a_pipe_closing(bag):
    proc = subprocess.run([str(BIN / 'bag_summary'), str(bag)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0 and proc.stderr == ''
    lines = proc.stdout.splitlines()
    assert len(lines) == 3 + TOPICS
    assert lines[-1].split() == [f'/topic_{TOPICS - 1:04d}{LONG}', '1',
                                 'std_msgs/msg/Header']


def test_an_npz_that_cannot_be_written_is_one_line_and_exit_1(bag, tmp_path, capsys):
    from mp_bringup.bag_summary import main
    (tmp_path / 'afile').write_text('')
    assert main([str(bag), '--npz', str(tmp_path / 'afile' / 'run.npz')]) == 1
    err = capsys.readouterr().err
    assert err.splitlines() == [f'bag_summary: error: --npz {tmp_path}/afile/run.npz: cannot '
                                'be written: Not a directory']


@pytest.mark.parametrize('npz', [False, True])
def test_a_definition_that_does_not_match_its_type_hash_is_one_line_and_exit_2(
        tmp_path, capsys, npz):
    from mp_bringup.bag_summary import main
    store = get_typestore(Stores.ROS2_JAZZY)
    bag = BagWriter(tmp_path / 'bag', 'sqlite3')  # its hashes in metadata.yaml, as text
    bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    clock = store.types['rosgraph_msgs/msg/Clock'](
        clock=store.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0))
    bag.write('/clock', 10**9, bytes(store.serialize_cdr(clock, 'rosgraph_msgs/msg/Clock')))
    bag.close()
    meta = tmp_path / 'bag' / 'metadata.yaml'
    good = store.hash_rihs01('rosgraph_msgs/msg/Clock')
    assert good in meta.read_text()
    meta.write_text(meta.read_text().replace(good, 'RIHS01_' + '0' * 64))
    args = [str(tmp_path / 'bag')] + (['--npz', str(tmp_path / 'run.npz')] if npz else [])
    assert main(args) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith(f'bag_summary: error: {tmp_path}/bag: cannot '
                                               'be read as a rosbag2 bag: ')
    assert 'topic /clock: its rosgraph_msgs/msg/Clock definition hashes to ' in err[0]
