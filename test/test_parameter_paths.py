"""Paths in parameters, the same from any working directory (lfd_learner/parameter_file.py):
where a node's parameter came from on its command line, as rcl merges them, and how a relative
path is resolved against that."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from lfd_learner.parameter_file import (
    ParameterFileError,
    installed_config,
    node_parameters,
    parameter_sources,
    resolve_path,
    ros_arguments,
)

REPO = Path(__file__).resolve().parents[1]


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_ros_arguments_are_those_after_ros_args() -> None:
    argv = ["learner", "--ros-args", "-p", "a:=1", "--", "other", "--ros-args", "-r", "x:=y"]
    assert ros_arguments(argv) == ["-p", "a:=1", "-r", "x:=y"]


def test_sources_follow_rcls_precedence(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a").mkdir()
    first = write(tmp_path / "a" / "first.yaml", """
/**:
  ros__parameters: {shared: 1, given_later: 1}
learner:
  ros__parameters: {memory_file: m.npz, own: 1}
simulator:
  ros__parameters: {initial_conditions: sets.csv}
""")
    second = write(tmp_path / "second.yaml", """
/**:
  ros__parameters: {given_later: 2, memory_file: ignored.npz}
/ns/learner:
  ros__parameters: {own: 2}
""")
    argv = ["learner", "--ros-args", "--params-file", "a/first.yaml", "-p", "memory_file:=wild.npz",
            "--params-file", str(second), "-p", "learner:lookup:=joint", "-p", "other:kappa:=1.0"]
    sources = parameter_sources(argv, "learner")
    assert sources == {"shared": first, "given_later": second, "own": first, "lookup": None,
                       "memory_file": first}  # a node's own entry beats -p name:=value (a /** one)
    in_ns = parameter_sources(argv, "learner", "/ns")  # /learner and learner: are another node
    assert in_ns == {"shared": first, "given_later": second, "own": second, "memory_file": second}


@pytest.mark.parametrize("argv", [["learner"], ["learner", "--ros-args"], ["learner", "--ros-args", "-p"]])
def test_a_command_line_that_sets_nothing_has_no_sources(argv: list[str]) -> None:
    assert parameter_sources(argv, "learner") == {}


def test_a_relative_path_resolves_against_its_source(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    parameters = tmp_path / "config" / "lfd.yaml"
    assert resolve_path("sets.csv", parameters) == tmp_path / "config" / "sets.csv"
    assert resolve_path("../m.npz", parameters) == tmp_path / "config" / ".." / "m.npz"
    assert resolve_path("m.npz", None) == tmp_path / "m.npz"  # given with -p: the working directory
    assert resolve_path("/abs/m.npz", parameters) == Path("/abs/m.npz")
    assert resolve_path("~/.ros/m.npz", parameters) == Path(os.path.expanduser("~/.ros/m.npz"))


def test_the_graphs_file_names_its_sets_relative_to_itself(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # anywhere but the repository
    for config in (REPO / "config" / "lfd.yaml", installed_config("lfd.yaml")):
        simulator = node_parameters(config, "simulator")
        assert resolve_path(simulator["initial_conditions"], config).is_file()
        for node in ("page", "scene"):
            assert resolve_path(node_parameters(config, node)["world_parameters"], config).is_file()


def test_an_unreadable_parameter_file_is_named(tmp_path: Path) -> None:
    with pytest.raises(ParameterFileError, match="missing.yaml: cannot read"):
        parameter_sources(["x", "--ros-args", "--params-file", str(tmp_path / "missing.yaml")], "x")
