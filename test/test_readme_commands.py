"""The README's node command lines, run as a person would, from a directory other than the
repository: each node starts (the simulator finds its condition sets relative to the parameter
file) and has every value the line sets with -p, read back through its parameter service; and
so does each node started with no arguments at all (`ros2 run lfd_sim simulator`), on its
defaults.
Each of its parameters is described, and either applied at run time (RUN_TIME: a set of it is
taken) or read-only (a set is refused with the reason), as its descriptor says.

`ros2 run <package> <executable>` is run as the executable ros2 run finds, an
`install/<package>/lib/<package>/<executable>` line as it is; `$config` is the installed
config/lfd.yaml, as `$(ros2 pkg prefix --share lfd_learner)/config/lfd.yaml` gives it. The
player's line needs a bag of the person's and is left out; the page gets a free port."""

from __future__ import annotations

import contextlib
import os
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import yaml
from lfd_experiment.graph import executable_path, node_process
from lfd_learner.parameter_file import installed_config
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from ros_helpers import call_service, free_port, spinning_node

REPO = Path(__file__).resolve().parents[1]
TIMEOUT = 60.0  # s: generous, for a machine shared with other test sessions
RUN_TIME = {"simulator": {"cmd_timeout"}, "teacher": {"enabled", "k_phi", "k_phi_dot", "phi_drive", "d_slow"},
            "learner": {"enabled", "kappa", "cap"}, "critic": {"learner_timeout", "decision_wait"}}
EXECUTABLES = {"simulator": "lfd_sim", "teacher": "lfd_sim", "learner": "lfd_learner", "critic": "lfd_critic",
               "page": "lfd_critic", "scene": "lfd_critic", "recorder": "lfd_bag"}


def readme_commands() -> list[list[str]]:
    """Every node command line of the README's bash blocks, as arguments."""
    text = (REPO / "README.md").read_text()
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line.replace("$config", str(installed_config("lfd.yaml"))), comments=True)
            if words[:2] == ["ros2", "run"] and words[2:3] != ["teleop_twist_keyboard"]:
                commands.append([str(executable_path(words[2], words[3])), *words[4:]])
            elif words and words[0].startswith("install/") and "/lib/" in words[0]:
                commands.append([str(REPO / words[0]), *words[1:]])
            elif words and words[0] in EXECUTABLES and "--ros-args" in words:
                commands.append([str(executable_path(EXECUTABLES[words[0]], words[0])), *words[1:]])
    return commands


def set_values(command: list[str]) -> dict[str, object]:
    """name: value of each -p (node:name:=value or name:=value), as rcl reads the value (YAML)."""
    values = {}
    for flag, argument in zip(command, command[1:], strict=False):
        if flag == "-p":
            name, value = argument.split(":=", 1)
            values[name.rpartition(":")[2]] = yaml.safe_load(value)
    return values


def test_the_readme_has_the_node_command_lines() -> None:
    names = [Path(command[0]).name for command in readme_commands()]
    assert {"simulator", "teacher", "learner", "critic", "recorder", "page", "scene"} <= set(names)


def check_parameters(node: Node, name: str) -> None:
    """Every parameter of the node is described; those of RUN_TIME take a set (of the value they
    have), the others are read-only and refuse it; use_sim_time is rclpy's own."""
    def call(service: Any, request: Any) -> Any:
        suffix = {ListParameters: "list_parameters", DescribeParameters: "describe_parameters",
                  GetParameters: "get_parameters", SetParameters: "set_parameters"}[service]
        return call_service(node.create_client(service, f"/{name}/{suffix}"), request, TIMEOUT)

    run_time = RUN_TIME.get(name, set())
    names = [n for n in call(ListParameters, ListParameters.Request()).result.names if n != "use_sim_time"]
    descriptors = call(DescribeParameters, DescribeParameters.Request(names=names)).descriptors
    assert [d.name for d in descriptors if not d.description] == []
    assert {d.name for d in descriptors if not d.read_only} == run_time
    values = call(GetParameters, GetParameters.Request(names=names)).values
    request = SetParameters.Request(parameters=[ParameterMsg(name=n, value=v)
                                                for n, v in zip(names, values, strict=True)])
    results = call(SetParameters, request).results
    refused = {n: r.reason for n, r in zip(names, results, strict=True) if not r.successful}
    assert refused == {n: f"Trying to set a read-only parameter: {n}." for n in names if n not in run_time}


def bare_commands() -> list[list[str]]:
    """Each node's executable alone, as `ros2 run <package> <executable>` runs it."""
    return [[str(executable_path(package, name))] for name, package in EXECUTABLES.items()]


@pytest.mark.parametrize("command", readme_commands() + bare_commands(),
                         ids=lambda c: " ".join(Path(w).name for w in c))
def test_a_readme_command_line_sets_what_it_says_from_anywhere(command: list[str], tmp_path: Path) -> None:
    name = Path(command[0]).name
    extra = ["-p", f"page:port:={free_port()}"] if name == "page" else []
    values = set_values(command)
    env = {**os.environ, "HOME": str(tmp_path)}  # the files nodes keep in ~ go to the test's own
    with contextlib.chdir(tmp_path):
        process = node_process(EXECUTABLES[name], name, arguments=[*command[1:], *extra], env=env,
                               log_dir=tmp_path, name=f"{name}_readme")
        process.command = [*command, *extra]
        process.start()
    try:
        with spinning_node("readme_test") as node:
            request = GetParameters.Request(names=[*values, "use_sim_time"])
            answer = call_service(node.create_client(GetParameters, f"/{name}/get_parameters"), request,
                                  TIMEOUT)
            check_parameters(node, name)
            process.check_running()
        got = dict(zip(request.names, (parameter_value_to_python(v) for v in answer.values), strict=True))
        assert {key: got[key] for key in values} == values, process.log_path.read_text()
        if name == "recorder" and "output" in values:  # a relative output: in the working directory
            assert (tmp_path / values["output"]).is_dir()
    finally:
        process.stop()
