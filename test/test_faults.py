"""Issue 13's fault suite, the part that runs with the tests: hostile requests to every service,
a killed subscriber, kills during saves, on the real nodes over DDS. The long runs of the same
faults, with their figures, are bench/bench_faults.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from lfd_experiment.graph import NodeProcess, node_process, ros_arguments
from lfd_learner.controller_node import EPISODE_QOS
from rclpy.node import Node
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import Reset

REPO = Path(__file__).resolve().parents[1]
PARAMETERS = REPO / "config" / "lfd.yaml"
CONDITIONS = REPO / "config" / "initial_conditions.csv"
TIMEOUT = 30.0
# A subscriber in a process of its own, to be killed: as plain as one gets (reliable, depth 10).
# It says when the first message came: the simulator's writer has matched it then.
SUBSCRIBER = """
import rclpy
from nav_msgs.msg import Odometry
rclpy.init()
node = rclpy.create_node("plain_subscriber")
received = []
def on_odometry(msg):
    if not received:
        print("received", flush=True)
    received.append(1)
node.create_subscription(Odometry, "odom", on_odometry, 10)
rclpy.spin(node)
"""


def start(processes: list, directory: Path, package: str, executable: str,
          **parameters: object) -> NodeProcess:
    process = node_process(package, executable, log_dir=directory, arguments=ros_arguments(
        [PARAMETERS], parameters, node_name=executable)).start()
    processes.append(process)
    return process


class Episodes:
    """Episodes started over /simulator/reset, each awaited to its END."""

    def __init__(self, node: Node) -> None:
        self.ends: set[int] = set()
        node.create_subscription(EpisodeEvent, "lfd/episode", self._on_event, EPISODE_QOS)
        self.reset = node.create_client(Reset, "/simulator/reset")

    def _on_event(self, msg: EpisodeEvent) -> None:
        if msg.event == EpisodeEvent.END:
            self.ends.add(msg.episode_id)

    def run(self, phase: str, index: int, timeout: float = TIMEOUT) -> bool:
        """One episode; False if it did not end within timeout s."""
        response = call_service(self.reset, Reset.Request(phase=phase, set="test", index=index % 100),
                                TIMEOUT)
        assert response.success, response.message
        return bool(wait_for(lambda: response.episode_id in self.ends, timeout))


@pytest.fixture
def subscriber() -> Iterator[subprocess.Popen]:
    process = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], start_new_session=True,
                               stdout=subprocess.PIPE, text=True)
    yield process
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def test_a_killed_subscriber_does_not_take_the_lockstep_simulator_down(
        node_processes: list, tmp_path: Path, subscriber: subprocess.Popen) -> None:
    """Issue 13: a kill -9 of any reliable subscriber crashed the lockstep simulator about 15 s
    later (4 of 4): its KEEP_ALL writers filled with samples the dead reader never acknowledges
    until DDS drops it, and publish raised. Now the simulation waits for DDS to drop the dead
    reader, as for a slow one, and goes on."""
    simulator = start(node_processes, tmp_path, "lfd_sim", "simulator", clock_mode="lockstep",
                      stamped_cmd=True, initial_conditions=str(CONDITIONS))
    start(node_processes, tmp_path, "lfd_sim", "teacher", stamped_cmd=True, use_sim_time=True)
    with spinning_node("faults_test") as node:
        episodes = Episodes(node)

        assert wait_for(lambda: episodes.reset.wait_for_service(1.0), TIMEOUT)
        said: list[str] = []
        threading.Thread(target=lambda: said.extend(subscriber.stdout), daemon=True).start()
        index = 0
        while not said:  # until the subscriber has its first message
            assert episodes.run("teacher", index), f"episode {index} did not end"
            index += 1
        os.killpg(subscriber.pid, signal.SIGKILL)
        log = tmp_path / "simulator.log"
        deadline = time.monotonic() + 180
        after = 0
        while after < 20:  # episodes once it publishes again
            assert time.monotonic() < deadline, "the simulation did not go on"
            ended = episodes.run("teacher", index, timeout=60)
            simulator.check_running()
            assert ended, f"episode {index} did not end"
            index += 1
            after += "publishing on /odom again" in log.read_text()
    text = log.read_text()
    assert "cannot publish on /odom" in text, "the history never filled: no fault to survive"
