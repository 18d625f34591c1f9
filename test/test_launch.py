"""launch/lfd.launch.py (lfd_experiment's share) without launch, which is not on PyPI: its node
list against the packages' installed executables and config/lfd.yaml, its overrides against the
parameters there, and its arguments. The file imports launch only inside
generate_launch_description, so it is read here as installed."""

from __future__ import annotations

import runpy
from pathlib import Path
from typing import Any

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory
from lfd_experiment.graph import executable_path
from lfd_learner.parameter_file import installed_config, node_parameters

LAUNCH_FILE = Path(get_package_share_directory("lfd_experiment")) / "launch" / "lfd.launch.py"


@pytest.fixture(scope="module")
def launch() -> dict[str, Any]:
    compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), "exec")
    return runpy.run_path(str(LAUNCH_FILE))


def test_every_node_is_an_installed_executable_with_a_section_of_the_parameter_file(
        launch: dict[str, Any]) -> None:
    document_nodes = {"simulator", "teacher", "learner", "critic", "page", "scene", "recorder"}
    assert set(launch["NODES"]) == document_nodes
    sections = set(yaml.safe_load(installed_config("lfd.yaml").read_text()))
    for name, (package, executable) in launch["NODES"].items():
        assert executable_path(package, executable).is_file()
        assert name in sections or name == "recorder", f"no section {name} in lfd.yaml"  # its defaults


@pytest.mark.parametrize("clock_mode", ["realtime", "lockstep"])
def test_overrides_are_parameters_of_the_file(launch: dict[str, Any], clock_mode: str,
                                              tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    for name in launch["NODES"]:
        overrides = launch["overrides"](name, clock_mode, "memory.npz")
        known = set(node_parameters(installed_config("lfd.yaml"), name)) | {"use_sim_time"}
        assert set(overrides) <= known, name
    assert launch["overrides"]("simulator", clock_mode, "")["clock_mode"] == clock_mode
    assert launch["overrides"]("critic", clock_mode, "") == (
        {"use_sim_time": True} if clock_mode == "lockstep" else {})
    # In a file of launch_ros's own (in /tmp): absolute, from where ros2 launch runs.
    memory_file = launch["overrides"]("learner", clock_mode, "memory.npz")["memory_file"]
    assert memory_file == str(tmp_path / "memory.npz")
    assert "memory_file" not in launch["overrides"]("learner", clock_mode, "")


def test_arguments(launch: dict[str, Any]) -> None:
    assert set(launch["ARGUMENTS"]) == {"params_file", "clock_mode", "memory_file", "nodes"}
    default_nodes = launch["ARGUMENTS"]["nodes"][0]
    assert launch["chosen_nodes"](default_nodes) == ["simulator", "teacher", "learner", "critic"]
    assert launch["chosen_nodes"]("critic, simulator") == ["simulator", "critic"]
    with pytest.raises(ValueError, match="unknown nodes planner"):
        launch["chosen_nodes"]("simulator,planner")
    with pytest.raises(ValueError, match="clock_mode must be realtime or lockstep"):
        launch["overrides"]("simulator", "fast", "")
