"""How fast lfd_bag records: prints figures, asserts nothing.

1. BagWriter's raw write throughput (nav_msgs/Odometry, in process), per chunk compression.
2. The rate of nav_msgs/Odometry the recorder node keeps losslessly: a publisher in another
   process (this script in `publish` mode) sends numbered, pre-serialized messages at a fixed
   rate for a few seconds (reliable, KEEP_LAST 1000); the recorder (the installed executable)
   records them; the bag is read back and counted. A rate is lossless if every repeat got every
   message, in order.

Run from the workspace root after `source install/setup.bash`:

    python bench/bench_recorder.py [--rates 1000 2000 5000 10000] [--seconds 3] [--repeats 3]

It uses ROS_DOMAIN_ID (default 110) and localhost-only discovery.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy
from lfd_bag.bag_reader import read_messages
from lfd_bag.bag_writer import BagWriter, Compression
from lfd_bag.schema import QosProfile
from lfd_experiment.graph import node_process, ros_arguments
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message

TOPIC = "/bench/odom"
WRITER_MESSAGES = 50_000


def numbered_odometry(count: int) -> list[bytes]:
    """`count` serialized Odometry messages, message i with header.stamp.sec = i."""
    messages = []
    for number in range(count):
        odometry = Odometry()
        odometry.header.stamp.sec = number
        odometry.header.frame_id = "odom"
        odometry.pose.pose.position.x = float(number)
        messages.append(serialize_message(odometry))
    return messages


def bench_writer(repeats: int) -> None:
    data = numbered_odometry(1)[0]
    print(f"BagWriter raw write, {WRITER_MESSAGES} Odometry of {len(data)} B, median of {repeats}:")
    for compression in Compression:
        rates = []
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as directory:
                start = time.perf_counter()
                with BagWriter(Path(directory) / "bag", compression=compression) as writer:
                    writer.add_topic(TOPIC, "nav_msgs/msg/Odometry", [QosProfile()])
                    for number in range(WRITER_MESSAGES):
                        writer.write(TOPIC, data, number, number)
                rates.append(WRITER_MESSAGES / (time.perf_counter() - start))
        rate = statistics.median(rates)
        print(f"  {compression.value:5s} {rate:9.0f} msg/s  {rate * len(data) / 1e6:6.1f} MB/s")


def publish(rate: float, seconds: float) -> None:
    """The publisher process: wait for a subscriber, then send rate * seconds messages."""
    messages = numbered_odometry(int(rate * seconds))
    rclpy.init()
    node = rclpy.create_node("bench_publisher")
    publisher = node.create_publisher(Odometry, TOPIC, QoSProfile(depth=1000))
    deadline = time.monotonic() + 20
    while publisher.get_subscription_count() == 0:
        if time.monotonic() > deadline:
            raise SystemExit(f"no subscriber on {TOPIC} after 20 s: is the recorder running?")
        time.sleep(0.01)
    time.sleep(0.5)  # let the reliable match complete on both sides
    start = time.perf_counter()
    for number, data in enumerate(messages):
        # Paced in bursts: sleeping per message would cap the rate far below 10 kHz.
        while number >= (time.perf_counter() - start) * rate:
            time.sleep(0.0002)
        publisher.publish(data)
    elapsed = time.perf_counter() - start
    publisher.wait_for_all_acked(Duration(seconds=5))
    print(f"sent {len(messages)} {elapsed:.3f}", flush=True)
    node.destroy_node()
    rclpy.shutdown()


def record_once(rate: float, seconds: float, log_dir: Path) -> tuple[int, int, bool, float]:
    """(sent, recorded, recorded in order, achieved send rate) for one run."""
    bag = log_dir / "bag"
    shutil.rmtree(bag, ignore_errors=True)
    recorder = node_process(
        "lfd_bag",
        "recorder",
        arguments=ros_arguments(parameters={"output": str(bag), "topics": [TOPIC]}),
        log_dir=log_dir,
    ).start()
    try:
        sender = subprocess.run(
            [sys.executable, __file__, "publish", "--rate", str(rate), "--seconds", str(seconds)],
            capture_output=True,
            text=True,
            timeout=seconds + 60,
            check=True,
        )
        time.sleep(0.5)  # the recorder takes what is still queued
    finally:
        recorder.stop()
    _, sent, elapsed = sender.stdout.split()
    numbers = [message.message.header.stamp.sec for message in read_messages(bag, [TOPIC])]
    return int(sent), len(numbers), numbers == sorted(numbers), int(sent) / float(elapsed)


def bench_recorder(rates: list[float], seconds: float, repeats: int) -> None:
    print(f"recorder, Odometry from another process, {seconds} s per run, median of {repeats}:")
    lossless = []
    with tempfile.TemporaryDirectory() as directory:
        for rate in rates:
            runs = [record_once(rate, seconds, Path(directory)) for _ in range(repeats)]
            fraction = statistics.median(recorded / sent for sent, recorded, _, _ in runs)
            send_rate = statistics.median(achieved for _, _, _, achieved in runs)
            complete = all(recorded == sent and ordered for sent, recorded, ordered, _ in runs)
            if complete:
                lossless.append(rate)
            counts = ", ".join(f"{recorded}/{sent}" for sent, recorded, _, _ in runs)
            print(
                f"  {rate:7.0f} Hz (sent at {send_rate:7.0f} Hz): recorded/sent {fraction:.4f} "
                f"[{counts}]{'  lossless' if complete else ''}"
            )
    print(f"highest lossless rate: {f'{max(lossless):.0f} Hz' if lossless else 'none'}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", nargs="?", choices=["bench", "publish"], default="bench")
    parser.add_argument("--rates", type=float, nargs="+", default=[1000, 2000, 5000, 10000])
    parser.add_argument("--rate", type=float, help="publish mode: messages per second")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--repeats", type=int, default=3)
    options = parser.parse_args()
    os.environ.setdefault("ROS_DOMAIN_ID", "110")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if options.mode == "publish":
        publish(options.rate, options.seconds)
        return
    bench_writer(options.repeats)
    bench_recorder(options.rates, options.seconds, options.repeats)


if __name__ == "__main__":
    main()
