"""A node's services answer a client discovered late (config/fastdds.xml, nodes.init()).

rmw_fastrtps sends a response once the server has matched the client's response reader, and
waits for that match for its response writer's max_blocking_time: 100 ms by default, and then
the answer is dropped. A busy machine can discover a new client's reader later than that (two
README command tests lost their get_parameters answers so in CI). The nodes' profile makes the
wait 2 s. It is seen here with a client whose reader can never match (it asks for transient
local answers, the service offers volatile ones): the node's executor waits for it for the
profile's time, and a good client's call waits behind it."""

from __future__ import annotations

import contextlib
import os
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import rclpy
from lfd_experiment.graph import node_process
from lfd_learner.nodes import init
from lfd_learner.parameter_file import installed_config
from rcl_interfaces.srv import GetParameters
from rclpy.qos import DurabilityPolicy, QoSProfile
from ros_helpers import call_service, free_port, spinning_node

TIMEOUT = 60.0  # s: generous, for a machine shared with other test sessions
PROFILE = "FASTRTPS_DEFAULT_PROFILES_FILE"


# s: how long the installed profile's service writers wait (Fast DDS: sec and nanosec)
_WAIT = ET.parse(installed_config("fastdds.xml")).find(
    ".//{*}data_writer[@profile_name='service']/{*}qos/{*}reliability/{*}max_blocking_time")
WAIT = float(_WAIT.findtext("{*}sec", "0")) + float(_WAIT.findtext("{*}nanosec", "0")) * 1e-9
# One node of each main(): spin() (simulator, learner) and the two with their own loops.
NODES = {"simulator": "lfd_sim", "learner": "lfd_learner", "recorder": "lfd_bag", "page": "lfd_critic"}
DROPPED = "client will not receive response"  # rmw_fastrtps, logged by rclpy


@pytest.mark.parametrize("name", NODES)
def test_an_answer_waits_for_a_client_whose_reader_is_not_matched_yet(name: str, tmp_path: Path) -> None:
    arguments = ["--ros-args", "--params-file", str(installed_config("lfd.yaml"))]
    if name == "page":
        arguments += ["-p", f"page:port:={free_port()}"]
    env = {key: value for key, value in os.environ.items() if key != PROFILE}
    with contextlib.chdir(tmp_path):  # the recorder's bag goes to the test's directory
        process = node_process(NODES[name], name, arguments=arguments, env=env, log_dir=tmp_path,
                               name=f"{name}_answers").start()
    try:
        with spinning_node("answers_test") as node:
            service = f"/{name}/get_parameters"
            request = GetParameters.Request(names=["use_sim_time"])
            good = node.create_client(GetParameters, service)
            call_service(good, request, TIMEOUT)  # the node is up and knows this client
            unmatched = QoSProfile(depth=10, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            never = node.create_client(GetParameters, service, qos_profile=unmatched)
            answered = threading.Event()
            never.call_async(request).add_done_callback(lambda _: answered.set())
            # The node takes that call once it has discovered the new client, which can be after
            # a good call sent now: good calls go one after the other until the node has dropped
            # the answer, and one of them waited behind it.
            waits = []
            deadline = time.monotonic() + TIMEOUT
            while DROPPED not in process.log_path.read_text():
                assert time.monotonic() < deadline, f"{name} never dropped the unmatched caller's answer"
                sent = time.monotonic()
                call_service(good, request, TIMEOUT)
                waits.append(time.monotonic() - sent)
            process.check_running()
        assert not answered.is_set()
        assert max(waits, default=0.0) >= 0.75 * WAIT, \
            f"answered within {max(waits, default=0.0):.2f} s: {name} waits as Fast DDS's default"
    finally:
        process.stop()


def test_a_profile_of_the_persons_own_is_kept(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv(PROFILE, "")  # so that the test's change is undone after it
    monkeypatch.delenv(PROFILE)
    context = rclpy.Context()
    init(context=context)
    rclpy.shutdown(context=context)
    assert os.environ[PROFILE] == str(installed_config("fastdds.xml"))
    own = tmp_path / "own.xml"
    monkeypatch.setenv(PROFILE, str(own))
    context = rclpy.Context()
    init(context=context)
    rclpy.shutdown(context=context)
    assert os.environ[PROFILE] == str(own)
