"""Simulator benchmarks: core steps per second; real-time factor of the node (figures printed).

    .venv/bin/python benchmarks/bench_sim.py

1. The world core alone (no ROS): steps per second for the paper's scenario and for 20
   pursuers x 50 targets (random arrivals, clutter), pursuers driving in circles.
2. The ``sim`` node as its own process, as fast as possible (real_time_factor 0): the
   real-time factor reached free-running, and in lockstep with five controllers that answer
   every odometry message (a small rclpy process each), medians of the run.
"""

import dataclasses
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

from mp_msgs_py.scenario import load_scenario, RandomTargets, Sensing
from mp_sim.world import World

BIN = Path(sys.executable).parent


def bench_core() -> None:
    """Print core steps per second."""
    paper = load_scenario('paper')
    base = paper.pursuers[0]
    big = dataclasses.replace(
        load_scenario('paper_open'), duration=60.0,
        pursuers=tuple(dataclasses.replace(base, name=f'p{i}', x=1.0 + 2.0 * (i % 5),
                                           y=1.0 + 2.0 * (i // 5), sensor_radius=0.8)
                       for i in range(20)),
        sensing=Sensing(10.0, 0.05, 0.95, 0.5),
        targets=dataclasses.replace(paper.targets, scripted=(), random=RandomTargets(
            50.0, 50, 3, 0.0, 1.0)))
    for name, sc in (('paper scenario (5 pursuers, 2 targets)', paper),
                     ('20 pursuers x 50 targets, clutter 0.5/s', big)):
        world = World(sc)
        n = len(sc.pursuers)
        v, w = np.full(n, 0.3), np.full(n, 0.2)
        t = time.perf_counter()
        steps = 0
        while not world.finished:
            world.step(v, w)
            steps += 1
        rate = steps / (time.perf_counter() - t)
        print(f'   {name}: {rate:.0f} steps/s ({rate * sc.step:.0f}x real time)')


CONTROLLER = textwrap.dedent("""
    import sys
    import rclpy
    from nav_msgs.msg import Odometry
    from geometry_msgs.msg import Twist
    from mp_msgs_py import names, qos
    rclpy.init()
    node = rclpy.create_node(f'answer_{sys.argv[1]}')
    i = int(sys.argv[1])
    pub = node.create_publisher(Twist, names.pursuer_topic(i, names.CMD_VEL), qos.COMMAND)
    cmd = Twist()
    cmd.linear.x, cmd.angular.z = 0.2, 0.1
    node.create_subscription(Odometry, names.pursuer_topic(i, names.ODOM),
                             lambda _: pub.publish(cmd), qos.SENSOR_STREAM)
    try:
        rclpy.spin(node)
    except BaseException:
        pass
""")


def run_sim(lockstep: bool) -> float:
    """Return the real-time factor of one run of the sim node."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(150 + lockstep), ROS_AUTOMATIC_DISCOVERY_RANGE=
               'LOCALHOST', ROS_LOG_DIR=tempfile.mkdtemp())
    helpers = []
    if lockstep:
        script = Path(tempfile.mkdtemp()) / 'answer.py'
        script.write_text(CONTROLLER)
        helpers = [subprocess.Popen([sys.executable, str(script), str(i)], env=env)
                   for i in range(5)]
    args = [str(BIN / 'sim'), '--ros-args', '-p', 'real_time_factor:=0.0', '-p',
            'marker_rate:=0.0', '-p', f'lockstep:={str(lockstep).lower()}', '-p',
            f'expected_controllers:={5 if lockstep else 0}']
    t = time.monotonic()
    proc = subprocess.run(args, env=env, capture_output=True, text=True, timeout=600)
    wall = time.monotonic() - t
    for h in helpers:
        h.send_signal(signal.SIGINT)
        try:
            h.wait(timeout=10)
        except subprocess.TimeoutExpired:
            h.kill()
            h.wait(timeout=10)
    assert proc.returncode == 0, proc.stderr
    return 120.0 / wall


def bench_node() -> None:
    """Print the node's real-time factor, free and in lockstep."""
    free = run_sim(False)
    print(f'   sim node alone, as fast as possible: {free:.0f}x real time (120 s simulated, '
          'start-up included)')
    lock = run_sim(True)
    print(f'   lockstep with 5 answering controllers: {lock:.0f}x real time')


def main() -> None:
    """Run the simulator benchmarks."""
    print('1. world core')
    bench_core()
    print('2. sim node')
    bench_node()


if __name__ == '__main__':
    main()
