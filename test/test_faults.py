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
from ros_helpers import spinning_node, wait_for

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
import bench_faults  # noqa: E402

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
    simulator = bench_faults.start(node_processes, tmp_path, "lfd_sim", "simulator", clock_mode="lockstep",
                                   stamped_cmd=True, initial_conditions=str(CONDITIONS))
    bench_faults.start(node_processes, tmp_path, "lfd_sim", "teacher", stamped_cmd=True, use_sim_time=True)
    with spinning_node("faults_test") as node:
        episodes = bench_faults.Episodes(node)

        assert wait_for(lambda: episodes.reset.wait_for_service(1.0), TIMEOUT)
        said: list[str] = []
        threading.Thread(target=lambda: said.extend(subscriber.stdout), daemon=True).start()
        index = 0
        while not said:  # until the subscriber has its first message
            episodes.run("teacher", "test", index % 100)
            index += 1
        os.killpg(subscriber.pid, signal.SIGKILL)
        log = tmp_path / "simulator.log"

        def run_until(said: str, timeout: float) -> bool:
            """Episodes until the simulator's log says this; False after timeout s."""
            nonlocal index
            deadline = time.monotonic() + timeout
            while said not in log.read_text():
                if time.monotonic() > deadline:
                    return False
                episodes.run("teacher", "test", index % 100, timeout=120)
                simulator.check_running()
                index += 1
            return True

        # The writer's history (5000 samples) fills before DDS drops the dead reader, unless the
        # machine is too slow to run that many steps meanwhile: then there is no fault to survive.
        assert run_until("cannot publish on /odom", 300), "the history never filled"
        assert run_until("publishing on /odom again", 120), "the dead reader was never dropped"
        for _ in range(5):
            episodes.run("teacher", "test", index % 100, timeout=60)
            index += 1
        simulator.check_running()


def test_hostile_requests_to_every_service_change_nothing_they_are_refused(tmp_path: Path) -> None:
    """bench/bench_faults.py's fuzz, briefly: the nodes stay up, every request is answered, and
    no refused critique changes the memory file (issue 13 kept: 0 in 6,000)."""
    figures, ended = bench_faults.fuzz(tmp_path, requests=12)
    assert ended == []
    for name, f in figures.items():
        assert f.unanswered == 0 and f.requests == 12, name
        assert f.changed_on_refusal == 0, name
    assert figures["/critic/critique"].refused and figures["/learner/apply_critique"].refused


def test_kills_of_the_learner_while_it_saves_leave_a_memory_that_loads(tmp_path: Path) -> None:
    """bench/bench_faults.py's kills during saves, three times: the memory file loads after each,
    and the next learner removes what an interrupted save left (issue 13 kept: 0 corrupt files
    in 265 kills)."""
    figures = bench_faults.kill_during_saves(tmp_path, kills=3)
    assert figures.kills == 3 and figures.saves > 0
    assert figures.unreadable == 0 and figures.left_after_restart == 0
