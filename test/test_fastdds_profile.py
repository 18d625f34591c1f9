"""The nodes' Fast DDS profile for topics (config/fastdds.xml, "topic"): a reliable writer does
not wake Fast DDS's event thread at every message it sends to a reader in another process.

Each send to such a reader starts the writer's NACK-suppression timer when it is not running;
with Fast DDS's default duration, 0, the timer fires at once, so that the event thread wakes
at every message. The same burst of messages is published with the profile and with the
profile's duration set back to that default, and the event thread's wake-ups counted (its
voluntary context switches, from /proc)."""

from __future__ import annotations

import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

from lfd_learner.parameter_file import installed_config

MESSAGES = 1000
TIMEOUT = 60.0
READER = """
import contextlib, rclpy
from lfd_learner.nodes import STATE_LOCKSTEP_QOS, init
from nav_msgs.msg import Odometry
init()
node = rclpy.create_node("profile_reader")
node.create_subscription(Odometry, "profile_test", lambda _: None, STATE_LOCKSTEP_QOS, raw=True)
with contextlib.suppress(KeyboardInterrupt):
    rclpy.spin(node)
"""
WRITER = f"""
import time
from pathlib import Path
import rclpy
from lfd_learner.nodes import STATE_LOCKSTEP_QOS, init
from nav_msgs.msg import Odometry
init()
node = rclpy.create_node("profile_writer")
publisher = node.create_publisher(Odometry, "profile_test", STATE_LOCKSTEP_QOS)
deadline = time.monotonic() + {TIMEOUT}
while publisher.get_subscription_count() < 1:
    assert time.monotonic() < deadline, "the reader did not appear"
    time.sleep(0.05)
time.sleep(0.5)

def wakeups():
    return sum(int(line.split()[1]) for task in Path("/proc/self/task").iterdir()
               if (task / "comm").read_text().startswith("dds.ev")
               for line in (task / "status").read_text().splitlines()
               if line.startswith("voluntary_ctxt_switches"))

before, msg = wakeups(), Odometry()
for _ in range({MESSAGES}):
    publisher.publish(msg)
    time.sleep(0.0002)  # about a lockstep step's pace
print(wakeups() - before)
"""


def event_thread_wakeups(profile: Path) -> int:
    """The wake-ups of a writer's event thread while it sends MESSAGES to a reader in another
    process, both with this profile."""
    env = {**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(profile)}
    reader = subprocess.Popen([sys.executable, "-c", READER], env=env, start_new_session=True)
    try:
        writer = subprocess.run([sys.executable, "-c", WRITER], env=env, capture_output=True,
                                text=True, timeout=TIMEOUT)
    finally:
        reader.kill()
        reader.wait()
    assert writer.returncode == 0, writer.stderr
    return int(writer.stdout)


def test_a_writer_does_not_wake_the_event_thread_at_every_message(tmp_path: Path) -> None:
    profile = installed_config("fastdds.xml")
    # written back without a namespace prefix, which Fast DDS's parser does not read
    ET.register_namespace("", "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles")
    tree = ET.parse(profile)
    duration = tree.find(".//{*}data_writer[@profile_name='topic']/{*}times/{*}nackSupressionDuration")
    assert duration is not None
    assert (float(duration.findtext("{*}sec", "0")) + float(duration.findtext("{*}nanosec", "0")) * 1e-9
            < 0.005), "must stay below a reader's heartbeatResponseDelay (5 ms): see the profile"
    duration.find("{*}nanosec").text = "0"
    default = tmp_path / "default.xml"
    tree.write(default)
    ours, theirs = event_thread_wakeups(profile), event_thread_wakeups(default)
    assert theirs > MESSAGES / 2, f"Fast DDS's default woke it {theirs} times for {MESSAGES} messages"
    assert ours * 4 < theirs, f"woken {ours} times for {MESSAGES} messages, by default {theirs}"
