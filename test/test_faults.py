"""Issue 13's fault suite, the part that runs with the tests: hostile requests to every service,
a subscriber that takes nothing, kills during saves, on the real nodes over DDS. The long runs of the same
faults, with their figures, are bench/bench_faults.py."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from ros_helpers import spinning_node, wait_for
from std_srvs.srv import SetBool

from lfd_msgs.srv import Reset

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


# Its participant announces a lease of 5 minutes (Fast DDS's default is 20 s), so that DDS keeps
# it while it is stopped, whatever the machine's speed.
LONG_LEASE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="long_lease" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>300</sec></leaseDuration>
    </discovery_config></builtin></rtps>
  </participant>
</profiles>
"""


@pytest.fixture
def subscriber(tmp_path: Path) -> Iterator[subprocess.Popen]:
    profiles = tmp_path / "long_lease.xml"
    profiles.write_text(LONG_LEASE)
    process = subprocess.Popen([sys.executable, "-c", SUBSCRIBER], start_new_session=True,
                               stdout=subprocess.PIPE, text=True,
                               env={**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profiles)})
    yield process
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)
    process.wait()


def test_a_subscriber_that_takes_nothing_does_not_take_the_lockstep_simulator_down(
        node_processes: list, tmp_path: Path, subscriber: subprocess.Popen) -> None:
    """Issue 13: a kill -9 of any reliable subscriber crashed the lockstep simulator about 15 s
    later (4 of 4): its KEEP_ALL writers filled with samples the dead reader never acknowledged,
    before DDS dropped it (its lease), and publish raised. Here the subscriber is stopped
    (SIGSTOP) rather than killed, with a lease DDS keeps meanwhile: a reader that takes nothing
    and is not dropped, as a killed one is until its lease runs out, so that the history fills
    however slow the machine (bench/bench_faults.py kills one with SIGKILL). The simulation waits
    with what it could not publish; SIGCONT then frees the history, as dropping the dead reader
    does, and it goes on."""
    simulator = bench_faults.start(node_processes, tmp_path, "lfd_sim", "simulator", clock_mode="lockstep",
                                   stamped_cmd=True, initial_conditions=str(CONDITIONS))
    bench_faults.start(node_processes, tmp_path, "lfd_sim", "teacher", stamped_cmd=True, use_sim_time=True)
    log = tmp_path / "simulator.log"
    with spinning_node("faults_test") as node:
        episodes = bench_faults.Episodes(node)
        # The teacher too: a step it does not answer waits lockstep_timeout (1 s).
        bench_faults.settle(node, [(Reset, "/simulator/reset"), (SetBool, "/teacher/enable")])
        said: list[str] = []
        threading.Thread(target=lambda: said.extend(subscriber.stdout), daemon=True).start()
        index = 0
        while not said:  # until the subscriber has its first message
            episodes.run("teacher", "test", index % 100, timeout=120)
            index += 1

        def resume_when_full() -> None:
            wait_for(lambda: "cannot publish on /odom" in log.read_text(), 600, interval=0.1)
            os.killpg(subscriber.pid, signal.SIGCONT)

        resume = threading.Thread(target=resume_when_full, daemon=True)
        os.killpg(subscriber.pid, signal.SIGSTOP)
        resume.start()
        while resume.is_alive():  # about 5000 steps, the writer's history, then a wait
            episodes.run("teacher", "test", index % 100, timeout=120)
            simulator.check_running()
            index += 1
        assert "cannot publish on /odom" in log.read_text(), "the history never filled"
        assert wait_for(lambda: "publishing on /odom again" in log.read_text(), TIMEOUT)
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
