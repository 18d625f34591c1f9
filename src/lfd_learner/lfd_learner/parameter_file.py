"""Reading a node's parameters from a ROS 2 parameter file (the Jazzy YAML format) without ROS,
for code that runs the nodes' modules headless. Same merge rule as rcl: the `/**` section first,
then the sections naming the node (`name`, `/name`).

Paths in parameters (PATH_PARAMETERS) resolve the same from any working directory
(resolve_path): a relative path from a parameter file is relative to that file's directory, one
given with `-p` to the working directory; `~` is expanded. Defaults that name files are
absolute: the repository's config/lfd.yaml and config/initial_conditions.csv are installed in
lfd_learner's share directory (installed_config; `ros2 pkg prefix --share lfd_learner` on a full
install), where every package of the graph finds them.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from pathlib import Path
from typing import Any

import yaml
from ament_index_python.packages import get_package_share_directory

from lfd_learner.errors import LfdLearnerError


class ParameterFileError(LfdLearnerError, ValueError):
    """The file is not a ROS 2 parameter file, or lacks a parameter."""


PATH_PARAMETERS: dict[str, tuple[str, ...]] = {
    "simulator": ("initial_conditions",),
    "learner": ("memory_file",),
    "critic": ("critique_log", "episode_dir"),
    "recorder": ("output",),
    "player": ("bag",),
    "page": ("world_parameters",),
    "scene": ("world_parameters",),
}
"""The parameters that name files, by node (resolve_path)."""


def installed_config(name: str) -> Path:
    """config/<name> as installed in lfd_learner's share directory (lfd.yaml, initial_conditions.csv)."""
    return Path(get_package_share_directory("lfd_learner")) / "config" / name


def node_parameters(path: Path, node_name: str) -> dict[str, Any]:
    """The parameters a node named node_name gets from the file, nested names joined by dots
    (paths as written: resolve_path them against the file)."""
    document = _document(path)
    merged: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        if document.get(key) is not None:
            merged.update(_section(path, document, key))
    return merged


def resolve_path(value: str, source: Path | None) -> Path:
    """A path parameter's file, the same from any working directory: `~` expanded; a relative
    path taken relative to the directory of the parameter file it came from (source), or, given
    on the command line (source None), to the working directory, as a shell path is."""
    path = Path(value).expanduser()
    if path.is_absolute() or source is None:
        return path.absolute()
    return (Path(source).absolute().parent / path).absolute()


def ros_arguments(argv: Sequence[str]) -> list[str]:
    """The ROS arguments of a command line: those after each --ros-args up to the next `--`."""
    arguments: list[str] = []
    inside = False
    for argument in argv:
        if argument == "--ros-args":
            inside = True
        elif argument == "--":
            inside = False
        elif inside:
            arguments.append(argument)
    return arguments


def parameter_sources(argv: Sequence[str], node_name: str, namespace: str = "/") -> dict[str, Path | None]:
    """Where the value of each parameter that a command line sets for a node comes from: the
    parameter file of a --params-file (its absolute path), or None for `-p`. As rcl merges them:
    entries for the node (its fully qualified name, with or without the leading slash; `-p
    node:name:=value`) win over those for every node (`/**`; `-p name:=value`), and later ones
    over earlier ones.

    Raises:
        ParameterFileError: a parameter file cannot be read.
    """
    qualified = f"{namespace.rstrip('/')}/{node_name}"
    names = {qualified, qualified.lstrip("/")}
    everyone: dict[str, Path | None] = {}
    own: dict[str, Path | None] = {}
    arguments = ros_arguments(argv)
    for argument, given in pairwise([*arguments, ""]):
        if argument == "--params-file":
            path = Path(given).absolute()
            document = _document(path)
            for key in document:
                if document[key] is not None and (key == "/**" or key in names):
                    target = everyone if key == "/**" else own
                    target.update(dict.fromkeys(_section(path, document, key), path))
        elif argument in ("-p", "--param") and ":=" in given:
            node, _, name = given.split(":=", 1)[0].rpartition(":")
            if not node:
                everyone[name] = None
            elif node in names:
                own[name] = None
    return {**everyone, **own}


def _document(path: Path) -> dict[str, Any]:
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterFileError(f"{path}: cannot read parameter file: {error}") from None
    if not isinstance(document, dict):
        raise ParameterFileError(f"{path}: not a ROS 2 parameter file")
    return document


def _section(path: Path, document: dict[str, Any], key: str) -> dict[str, Any]:
    section = document[key]
    if not isinstance(section, dict) or "ros__parameters" not in section:
        raise ParameterFileError(f"{path}: section {key!r} has no ros__parameters")
    return _flatten(section["ros__parameters"])


def _flatten(parameters: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for name, value in parameters.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{name}."))
        else:
            flat[f"{prefix}{name}"] = value
    return flat
