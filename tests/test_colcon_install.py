"""The workspace as a ROS user builds it: colcon, ``source install/setup.bash``, run.

The launcher of the install tree finds every node the ROS way (the ament index, then
``<prefix>/lib/<package>/<executable>``, as ``ros2 run`` does), never by ``PATH``.
"""

import os
from pathlib import Path
import re
import shutil
import subprocess
import time

from conftest import BIN, next_domain, ROOT
import pytest
import yaml

from mp_msgs_py.scenario import scenario_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]

VENV = BIN.parent


def descendants(root: int) -> dict[int, list[str]]:
    """Return the command lines of every living descendant of process ``root``, from /proc."""
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found: dict[int, list[str]] = {}
    todo = list(children.get(root, []))
    while todo:
        pid = todo.pop()
        try:
            raw = (Path('/proc') / str(pid) / 'cmdline').read_bytes()
        except OSError:
            continue
        found[pid] = [part.decode() for part in raw.split(b'\0') if part]
        todo += children.get(pid, [])
    return found


@pytest.fixture(scope='module')
def workspace(tmp_path_factory) -> Path:
    """Build a copy of the workspace with colcon (from PyPI, in the venv)."""
    ws = tmp_path_factory.mktemp('ws')
    shutil.copytree(ROOT / 'src', ws / 'src', ignore=shutil.ignore_patterns(
        '*.egg-info', '__pycache__'))
    shutil.copy(ROOT / 'colcon.meta', ws / 'colcon.meta')
    proc = subprocess.run([str(BIN / 'colcon'), 'build', '--base-paths', 'src'], cwd=ws,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return ws


def user_env(tmp_path: Path, fake_bin: Path, domain: int) -> dict:
    """Return a ROS user's shell environment before sourcing the workspace.

    The venv stands for the ROS install (``/opt/ros/jazzy``: its ``bin`` on ``PATH``, an
    ament prefix); nothing else of this test process's environment is passed on (the ROS
    wheels' LD_LIBRARY_PATH and its guard variable are dropped together).
    """
    return {'PATH': os.pathsep.join([str(fake_bin), str(BIN), '/usr/bin', '/bin']),
            'HOME': str(tmp_path), 'AMENT_PREFIX_PATH': str(VENV),
            'ROS_DOMAIN_ID': str(domain), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'ROS_LOG_DIR': str(tmp_path / 'ros_log'), 'PYTHONUNBUFFERED': '1'}


def test_installed_launcher_runs_the_install_trees_nodes(workspace, tmp_path):
    install = workspace / 'install'
    # An unrelated program named `sim`, first on PATH: it must never be started.
    fake_bin = tmp_path / 'fake_bin'
    fake_bin.mkdir()
    marker = tmp_path / 'fake_sim_ran'
    (fake_bin / 'sim').write_text(f'#!/bin/sh\necho ran > {marker}\nexit 0\n')
    (fake_bin / 'sim').chmod(0o755)
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = 3.0
    scenario = tmp_path / 'short.yaml'
    scenario.write_text(yaml.safe_dump(tree))
    out = tmp_path / 'out'
    launcher = install / 'mp_bringup/lib/mp_bringup/marco_polo'  # what `ros2 run` runs
    script = (f'source {install}/setup.bash && exec {launcher} --sim-only --no-animation '
              f'--scenario {scenario} --output {out} --time-limit 120')
    env = user_env(tmp_path, fake_bin, next_domain())
    with open(tmp_path / 'stdout.txt', 'w') as stdout:
        proc = subprocess.Popen(['bash', '-c', script], cwd=tmp_path, env=env, stdout=stdout,
                                stderr=subprocess.STDOUT)
        seen: dict[int, list[str]] = {}
        deadline = time.monotonic() + 240
        while proc.poll() is None and time.monotonic() < deadline:
            for pid, cmd in descendants(proc.pid).items():
                # The latest command line: between fork and exec a child still shows the
                # launcher's; a process that has exited (a zombie) has none left.
                if cmd:
                    seen[pid] = cmd
            time.sleep(0.05)
        if proc.poll() is None:
            proc.kill()
        code = proc.wait(timeout=30)
    text = (tmp_path / 'stdout.txt').read_text()
    assert code == 0, text[-3000:]
    assert 'marco_polo: run completed (exit 0)' in text
    assert not marker.exists(), 'the unrelated sim on PATH was started'

    # The launcher says what it started: the install tree's executables.
    started = dict(m.groups() for m in re.finditer(
        r'^marco_polo: started (\S+) \(pid \d+\): (.*)$', text, re.MULTILINE))
    assert started == {'recorder': str(install / 'mp_bringup/lib/mp_bringup/recorder'),
                       'sim': str(install / 'mp_sim/lib/mp_sim/sim')}, text[-3000:]
    # And /proc agrees: each node is the venv's Python running the install tree's script.
    nodes = {Path(cmd[1]).name: cmd for cmd in seen.values()
             if len(cmd) > 1 and '--ros-args' in cmd}
    assert set(nodes) == {'recorder', 'sim'}, seen
    for name, package in (('recorder', 'mp_bringup'), ('sim', 'mp_sim')):
        cmd = nodes[name]
        assert cmd[1] == str(install / package / 'lib' / package / name), cmd
        assert Path(cmd[0]).parent == BIN, cmd  # the Python environment's interpreter
    assert not any(str(fake_bin) in ' '.join(cmd) for cmd in seen.values())
    assert (out / 'summary.txt').is_file() and (out / 'bag/metadata.yaml').is_file()

    # In that environment the packages come from the install tree, the rest from the venv.
    probe = subprocess.run(['bash', '-c', f'source {install}/setup.bash && python3 -c "'
                            'import mp_sim.sim_node, mp_bringup, rclpy; '
                            'print(mp_sim.sim_node.__file__, mp_bringup.__file__, '
                            'rclpy.__file__)"'],
                           env=env, capture_output=True, text=True, timeout=120)
    assert probe.returncode == 0, probe.stderr
    sim_file, bringup_file, rclpy_file = probe.stdout.split()
    assert sim_file.startswith(str(install / 'mp_sim/lib')), sim_file
    assert bringup_file.startswith(str(install / 'mp_bringup/lib')), bringup_file
    assert rclpy_file.startswith(str(VENV)), rclpy_file
