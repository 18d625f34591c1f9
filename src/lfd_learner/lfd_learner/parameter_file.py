"""Reading a node's parameters from a ROS 2 parameter file (the Jazzy YAML format) without ROS,
for code that runs the nodes' modules headless. Same merge rule as rcl: the `/**` section first,
then the sections naming the node (`name`, `/name`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from lfd_learner.errors import LfdLearnerError


class ParameterFileError(LfdLearnerError, ValueError):
    """The file is not a ROS 2 parameter file, or lacks a parameter."""


def node_parameters(path: Path, node_name: str) -> dict[str, Any]:
    """The parameters a node named node_name gets from the file, nested names joined by dots."""
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterFileError(f"{path}: cannot read parameter file: {error}") from None
    if not isinstance(document, dict):
        raise ParameterFileError(f"{path}: not a ROS 2 parameter file")
    merged: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = document.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParameterFileError(f"{path}: section {key!r} has no ros__parameters")
        merged.update(_flatten(section["ros__parameters"]))
    return merged


def _flatten(parameters: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for name, value in parameters.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{name}."))
        else:
            flat[f"{prefix}{name}"] = value
    return flat
