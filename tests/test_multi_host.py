"""More than one machine: the run's nodes on two hosts (network namespaces), the link cut.

Two network namespaces joined by a veth pair stand for two hosts: "host A" runs the sim,
the recorder and the tracker, "host B" the planner and the five pursuits, each part started
by its own launcher (``--nodes``) with the same scenario and options. DDS finds the other
host by multicast (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``) over the veth, and only over
UDP (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``): the namespaces share ``/dev/shm``, which Fast
DDS would otherwise use between them, as it never can between real hosts.

The run is in lockstep, so a cut link stalls the chain: the sim waits for the pursuits'
answers and takes no step, so the robots stop where they are (the simulated world is
frozen; ``lockstep_timeout`` is set beyond the cut, so that the sim never steps without
the answers). After the link is back, DDS resends what was lost (every topic is
reliable), writer by writer, so a step's notice may come before its data: the notice's
manifest makes each stage wait for that data (a pursuit once answered a notice that
overtook its odometry with nothing, and the run stalled), and the run goes on. Watched
from host A (a probe on ``/clock``) and read from the bag: no step while the link was
down, steps again after, and the same run as the in-process runner's (both targets
captured, the same trajectories).

Lockstep, not free run: a lockstep run does not depend on timing, so the run after the cut
can be checked against the in-process runner to the last bit. A free run depends on the
load (on this shared 2-core machine at a load of 17 to 25, free runs at a real-time factor
of 1.5 to 2.5 confirmed no track and hardly drove, on one host as on two), so that whether
the robots drive again after the cut would test the machine's load, not the link.

Needs root (``ip netns``); skipped otherwise, with the reason. Addresses are the test's
own, inside its namespaces only; the namespaces (and so the link) are deleted at the end.
"""

from dataclasses import dataclass
import itertools
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

from conftest import BIN, next_domain, subprocess_env
import numpy as np
import pytest
import yaml

from mp_bringup.run_data import load_run
from mp_bringup.runner import run_in_process
from mp_msgs_py.scenario import load_scenario, scenario_path

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DURATION = 56.0
"""Simulated seconds of the default scenario kept: both captures (37.85 s, 54.55 s) are in."""
CUT_AT = 37.0
"""Sim time after which the link is cut (pursuer_3 is closing on target_0, caught at 37.85 s)."""
CUT_FOR = 4.0
"""Wall seconds the link stays down."""
ADDRESSES = ('10.231.0.1', '10.231.0.2')
"""Host A's and host B's, on the veth inside the namespaces (nothing else has them)."""
_names = itertools.count()

PROBE = """
import sys, time
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from mp_msgs_py import conversions as cv, names, qos
ctx = Context()
rclpy.init(context=ctx)
node = rclpy.create_node('probe', context=ctx, start_parameter_services=False)
out = open(sys.argv[1], 'w', buffering=1)
node.create_subscription(Clock, names.CLOCK, lambda m: out.write(
    f'c {time.monotonic():.4f} {cv.time_from_msg(m.clock):.4f}\\n'), qos.CLOCK)
executor = SingleThreadedExecutor(context=ctx)
executor.add_node(node)
deadline = time.monotonic() + float(sys.argv[2])
while time.monotonic() < deadline:
    executor.spin_once(timeout_sec=0.05)
"""
"""Host A's view of the sim's progress: each ``/clock``, with the wall time it came."""


def ip(*args: str) -> None:
    subprocess.run(['ip', *args], check=True, capture_output=True, timeout=10)


def netns_unavailable() -> str:
    if os.geteuid() != 0:
        return 'needs root to create network namespaces (ip netns add)'
    if shutil.which('ip') is None:
        return 'needs iproute2 (ip)'
    probe = f'mpchk{os.getpid()}'
    try:
        ip('netns', 'add', probe)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired) as exc:
        return f'network namespaces unavailable: {exc}'
    ip('netns', 'del', probe)
    return ''


class Hosts:
    """Two network namespaces joined by a veth pair: host A and host B."""

    def __init__(self):
        n = next(_names)
        self.a, self.b = f'mpa{os.getpid()}x{n}', f'mpb{os.getpid()}x{n}'
        self.dev_a, self.dev_b = 'mp0', 'mp1'
        ip('netns', 'add', self.a)
        ip('netns', 'add', self.b)
        # Created straight inside the namespaces: no interface of the machine is touched.
        ip('link', 'add', self.dev_a, 'netns', self.a, 'type', 'veth', 'peer', 'name',
           self.dev_b, 'netns', self.b)
        for ns, dev, address in ((self.a, self.dev_a, ADDRESSES[0]),
                                 (self.b, self.dev_b, ADDRESSES[1])):
            ip('-n', ns, 'link', 'set', 'lo', 'up')
            ip('-n', ns, 'addr', 'add', f'{address}/24', 'dev', dev)
            ip('-n', ns, 'link', 'set', dev, 'up', 'multicast', 'on')
            self.route(ns, dev)

    @staticmethod
    def route(ns: str, dev: str) -> None:
        # DDS discovery is multicast; a namespace has no default route to send it by.
        ip('-n', ns, 'route', 'replace', '224.0.0.0/4', 'dev', dev)

    def cut(self) -> None:
        ip('-n', self.a, 'link', 'set', self.dev_a, 'down')

    def restore(self) -> None:
        ip('-n', self.a, 'link', 'set', self.dev_a, 'up')
        self.route(self.a, self.dev_a)  # the kernel dropped it with the link

    def popen(self, ns: str, cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
        with open(log, 'w') as f:
            return subprocess.Popen(['ip', 'netns', 'exec', ns, *cmd], env=env, stdout=f,
                                    stderr=subprocess.STDOUT, start_new_session=True)

    def delete(self) -> None:
        for ns in (self.a, self.b):
            # Anything still running in them was started by this test.
            pids = subprocess.run(['ip', 'netns', 'pids', ns], capture_output=True,
                                  text=True, timeout=10).stdout.split()
            for pid in pids:
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            subprocess.run(['ip', 'netns', 'del', ns], capture_output=True, timeout=10)


@pytest.fixture
def hosts():
    reason = netns_unavailable()
    if reason:
        pytest.skip(reason)
    h = Hosts()
    try:
        yield h
    finally:
        h.delete()


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def probe_lines(path: Path, kind: str, fields: int) -> np.ndarray:
    """Rows of one kind the probe wrote (a last line still being written is left out)."""
    text = path.read_text() if path.exists() else ''
    rows = [line.split()[1:] for line in text.splitlines()
            if line.startswith(kind + ' ') and len(line.split()) == fields + 1]
    return np.array(rows, dtype=float) if rows else np.empty((0, fields))


def clock_seen(path: Path) -> np.ndarray:
    """Rows ``(wall, sim time)``: every ``/clock`` host A's probe received."""
    return probe_lines(path, 'c', 2)


def wait_for(condition, timeout: float, procs, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():
            return
        assert all(p.poll() is None for p in procs), f'a launcher ended before {what}'
        time.sleep(0.1)
    raise AssertionError(f'no {what} within {timeout:g} s')


def default_scenario(tmp_path: Path, duration: float = DURATION) -> Path:
    tree = yaml.safe_load(scenario_path('paper').read_text())
    tree['simulation']['duration'] = duration
    path = tmp_path / f'paper_{duration:g}.yaml'
    path.write_text(yaml.safe_dump(tree))
    return path


@dataclass
class CutRun:
    """What happened in a run across the two hosts whose link was cut."""

    codes: list
    text: str
    """Both launchers' output."""
    probe: Path
    cut: float
    restored: float
    """Wall times (monotonic) of the cut and of the link back."""
    out_a: Path


def run_across(hosts: 'Hosts', tmp_path: Path, options: list[str], cut_when) -> CutRun:
    """Run the scenario on both hosts; cut the link once ``cut_when(probe file)`` holds."""
    env = subprocess_env(next_domain(), tmp_path)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', FASTDDS_BUILTIN_TRANSPORTS='UDPv4')
    env.pop('ROS_STATIC_PEERS', None)
    common = ['--no-animation', '--time-limit', '150', *options]
    marco_polo = str(BIN / 'marco_polo')
    out_a, out_b = tmp_path / 'host_a', tmp_path / 'host_b'
    probe_out = tmp_path / 'probe.txt'
    (tmp_path / 'probe.py').write_text(PROBE)
    procs = [
        hosts.popen(hosts.a, [marco_polo, *common, '--output', str(out_a),
                              '--nodes', 'sim,recorder,tracker'], env, tmp_path / 'a.txt'),
        hosts.popen(hosts.b, [marco_polo, *common, '--output', str(out_b),
                              '--nodes', 'planner,pursuit'], env, tmp_path / 'b.txt')]
    probe = hosts.popen(hosts.a, [sys.executable, str(tmp_path / 'probe.py'), str(probe_out),
                                  '170'], env, tmp_path / 'probe_log.txt')
    try:
        wait_for(lambda: cut_when(probe_out), 100.0, procs, 'moment to cut the link')
        hosts.cut()
        cut = time.monotonic()
        time.sleep(CUT_FOR)
        restored = time.monotonic()
        hosts.restore()
        codes = [p.wait(timeout=max(1.0, 150.0 - (time.monotonic() - cut))) for p in procs]
    finally:
        for p in (*procs, probe):
            stop(p)
    text = (tmp_path / 'a.txt').read_text() + (tmp_path / 'b.txt').read_text()
    return CutRun(codes, text, probe_out, cut, restored, out_a)


def test_in_lockstep_a_cut_link_stalls_the_run_which_resumes_and_completes(hosts, tmp_path):
    scenario = default_scenario(tmp_path)
    expected = run_in_process(load_scenario(str(scenario)))
    assert sorted(c.target_id for c in expected.captures) == [0, 1]  # both caught in time

    # The same options on both hosts; a lockstep timeout beyond the cut: no step without
    # every answer (with the default 5 s the sim would step on, degraded, after the cut).
    r = run_across(hosts, tmp_path, ['--scenario', str(scenario),
                                     '-p', 'sim.lockstep_timeout=60'],
                   lambda probe: len(clock_seen(probe)) and clock_seen(probe)[-1, 1] >= CUT_AT)
    assert r.codes == [0, 0], r.text[-6000:]
    assert f'simulated the end (t = {DURATION:.2f} s)' in r.text
    sim_log = (r.out_a / 'logs' / 'sim.log').read_text()
    assert ', 0 lockstep timeouts' in sim_log, sim_log[-2000:]
    cut, restored, out_a, probe_out = r.cut, r.restored, r.out_a, r.probe

    seen = clock_seen(probe_out)
    at_cut = seen[seen[:, 0] <= cut, 1].max()
    # A step whose answers were under way may still be taken; then none while cut.
    settled = seen[seen[:, 0] <= cut + 1.0, 1].max()
    assert settled - at_cut <= 0.1 + 1e-9
    during = seen[(seen[:, 0] > cut + 1.0) & (seen[:, 0] <= restored), 1]
    assert np.all(during <= settled + 1e-9), 'the sim stepped while the link was down'
    after = seen[seen[:, 0] > restored]
    assert after[-1, 1] == pytest.approx(DURATION)
    resumed = after[after[:, 1] > settled + 1e-9, 0].min() - restored
    waited = [line for line in r.text.splitlines() if 'after its notice for' in line]
    print(f'sim time at the cut {at_cut:.2f} s, stalled at {settled:.2f} s for the '
          f'{CUT_FOR:g} s cut; first step {resumed:.2f} s after the link was back; '
          f'{len(waited)} steps waited for data resent after their notice', *waited, sep='\n')

    run = load_run(out_a / 'bag')
    # The robots were moving (driving or turning) before the cut: the stall stopped them.
    moving = [i for i, rows in run.pursuers.items()
              if np.any(np.abs(rows[(rows[:, 0] > settled - 1.0) & (rows[:, 0] <= settled),
                                    4:6]) > 0.01)]
    assert moving, 'no robot was moving when the link was cut'
    # Nothing lost, nothing changed: the in-process runner's run, both targets captured.
    assert [(c.stamp, c.pursuer, c.target_id) for c in run.captures] == [
        (c.stamp, c.pursuer, c.target_id) for c in expected.captures]
    for i in expected.pursuers:
        np.testing.assert_allclose(run.pursuers[i], expected.pursuers[i], rtol=0, atol=1e-9)

