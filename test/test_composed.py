"""`composed`: several nodes in one process, as the experiment runs them. The simulator, the
teacher and the learner each keep their own name and the parameters of their own section and
-p node:name:=value, and together run an episode in lockstep, the teacher driving. The critic
with the recorder: the critic answers, the recorder records, and Ctrl-C ends the process cleanly
with the bag finished. A command line naming no node, an unknown one, one twice, or the critic
with the learner is refused before anything starts; a node that cannot start ends the process
with its reason. (The whole protocol through both, against headless: test_experiment_graph.)"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml
from lfd_experiment.graph import executable_path, node_process
from lfd_learner.nodes import EVENT_QOS
from lfd_learner.parameter_file import installed_config
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from ros_helpers import call_service, spinning_node, wait_for
from rosbags.highlevel import AnyReader
from std_msgs.msg import String

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import ListEpisodes, Reset

TIMEOUT = 60.0
COMPOSED = str(executable_path("lfd_experiment", "composed"))


def test_three_nodes_in_one_process_run_an_episode_with_their_own_parameters(tmp_path: Path) -> None:
    arguments = ["simulator", "teacher", "learner", "--ros-args", "--params-file",
                 str(installed_config("lfd.yaml")), "-p", "simulator:clock_mode:=lockstep",
                 "-p", "learner:kappa:=0.2", "-p", f"learner:memory_file:={tmp_path / 'memory.npz'}",
                 "-p", "teacher:use_sim_time:=true", "-p", "learner:use_sim_time:=true"]
    process = node_process("lfd_experiment", "composed", arguments=arguments, log_dir=tmp_path).start()
    try:
        with spinning_node("composed_test") as node:
            ends: list[EpisodeEvent] = []
            node.create_subscription(EpisodeEvent, "lfd/episode",
                                     lambda m: ends.append(m) if m.event == EpisodeEvent.END else None,
                                     EVENT_QOS)

            def parameters(name: str, *names: str) -> list[object]:
                answer = call_service(node.create_client(GetParameters, f"/{name}/get_parameters"),
                                      GetParameters.Request(names=list(names)), TIMEOUT)
                return [parameter_value_to_python(v) for v in answer.values]

            assert parameters("simulator", "clock_mode") == ["lockstep"]
            assert parameters("learner", "kappa", "use_sim_time") == [0.2, True]
            assert parameters("teacher", "use_sim_time") == [True]
            reset = call_service(node.create_client(Reset, "/simulator/reset"),
                                 Reset.Request(phase="teacher", set="test", index=0), TIMEOUT)
            assert reset.success, reset.message
            end = wait_for(lambda: next((e for e in ends if e.episode_id == reset.episode_id), None), TIMEOUT)
            assert end is not None, process.log_path.read_text()
            assert end.outcome != EpisodeEvent.OUTCOME_ABORTED and end.steps > 1
        process.check_running()
    finally:
        code = process.stop()
    assert code == 0, process.log_path.read_text()


def test_the_critic_and_the_recorder_in_one_process_answer_record_and_finish_the_bag(tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    process = node_process("lfd_experiment", "composed", log_dir=tmp_path,
                           arguments=["critic", "recorder", "--ros-args", "-p", f"recorder:output:={bag}",
                                      "-p", f"critic:episode_dir:={tmp_path / 'episodes'}",
                                      "-p", f"critic:critique_log:={tmp_path / 'critiques.jsonl'}"]).start()
    try:
        with spinning_node("composed_test") as node:
            answer = call_service(node.create_client(ListEpisodes, "/critic/list_episodes"),
                                  ListEpisodes.Request(), TIMEOUT)
            assert list(answer.episodes) == []
            publisher = node.create_publisher(String, "composed_test", 10)
            assert wait_for(lambda: "recording /composed_test" in process.log_path.read_text(), TIMEOUT), \
                process.log_path.read_text()
            assert wait_for(lambda: publisher.get_subscription_count() > 0, TIMEOUT)
            for k in range(5):
                publisher.publish(String(data=f"m{k}"))
            assert wait_for(lambda: flushed(bag, "/composed_test") == 5, TIMEOUT), \
                process.log_path.read_text()
        process.check_running()
    finally:
        code = process.stop()
    assert code == 0, process.log_path.read_text()
    with AnyReader([bag]) as reader:  # the bag finished, read by rosbags
        assert [reader.deserialize(data, connection.msgtype).data for connection, _, data in reader.messages()
                if connection.topic == "/composed_test"] == [f"m{k}" for k in range(5)]


def flushed(bag: Path, topic: str) -> int:
    """How many messages on topic the recorder has flushed, by its metadata.yaml."""
    if not (bag / "metadata.yaml").exists():
        return 0
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    return sum(t["message_count"] for t in info["topics_with_message_count"]
               if t["topic_metadata"]["name"] == topic)


@pytest.mark.parametrize(("names", "problem"), [
    ([], "no node named"),
    (["simulator", "scene"], "unknown node 'scene'"),
    (["learner", "learner"], "a node named twice"),
    (["learner", "critic"],
     "the critic and the learner cannot share a process (the critic waits for its answers)"),
])
def test_a_command_line_without_nodes_it_can_serve_is_refused(names: list[str], problem: str) -> None:
    result = subprocess.run([COMPOSED, *names, "--ros-args", "-p", "kappa:=0.2"], capture_output=True,
                            text=True, timeout=TIMEOUT)
    assert result.returncode == 2
    assert result.stderr == (f"composed: error: {problem}; name each once, of simulator, teacher, learner, "
                             "critic, recorder\n")


def test_a_node_that_cannot_start_ends_the_process_with_its_reason() -> None:
    result = subprocess.run([COMPOSED, "simulator", "learner", "--ros-args", "-p", "learner:kappa:=-1.0"],
                            capture_output=True, text=True, timeout=TIMEOUT)
    assert result.returncode == 1
    assert result.stderr.startswith("composed: error: ") and "kappa" in result.stderr, result.stderr
