"""`composed`: the simulator, the teacher and the learner in one process, as the experiment runs
them. Each keeps its own name and the parameters of its own section and -p node:name:=value;
together they run an episode in lockstep, the teacher driving; Ctrl-C ends the process cleanly.
A command line naming no node, an unknown one, one twice, or one the process cannot serve is
refused before anything starts; a node that cannot start ends the process with its reason.
(The whole protocol through it, against headless: test_experiment_graph.)"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from lfd_experiment.graph import executable_path, node_process
from lfd_learner.nodes import EVENT_QOS
from lfd_learner.parameter_file import installed_config
from rcl_interfaces.srv import GetParameters
from rclpy.parameter import parameter_value_to_python
from ros_helpers import call_service, spinning_node, wait_for

from lfd_msgs.msg import EpisodeEvent
from lfd_msgs.srv import Reset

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


@pytest.mark.parametrize(("names", "problem"), [
    ([], "no node named"),
    (["simulator", "critic"], "unknown node 'critic'"),
    (["learner", "learner"], "a node named twice"),
])
def test_a_command_line_without_a_node_it_can_serve_is_refused(names: list[str], problem: str) -> None:
    result = subprocess.run([COMPOSED, *names, "--ros-args", "-p", "kappa:=0.2"], capture_output=True,
                            text=True, timeout=TIMEOUT)
    assert result.returncode == 2
    assert result.stderr == f"composed: error: {problem}; name each once, of simulator, teacher, learner\n"


def test_a_node_that_cannot_start_ends_the_process_with_its_reason() -> None:
    result = subprocess.run([COMPOSED, "simulator", "learner", "--ros-args", "-p", "learner:kappa:=-1.0"],
                            capture_output=True, text=True, timeout=TIMEOUT)
    assert result.returncode == 1
    assert result.stderr.startswith("composed: error: ") and "kappa" in result.stderr, result.stderr
