"""Named configurations of the critique study: methods and teacher profiles, each a set of
overrides of the parameter file (config/lfd.yaml), kept as data in config/.

    config/methods.yaml    NAME: {about: text, overrides: {section: {parameter: value}}}
                           a feedback rule, critic or learner options (any section but the
                           world's: /**, simulator and oracle are the same for every method)
    config/teachers.yaml   NAME: {about: text, rules: {parameter: value}}
                           the teacher's rules (section teacher)

A configuration is a method with a teacher profile (`paper/default`). Every parameter it sets
must exist in the parameter file, with the file's type (an integer where the file has a float
is taken as that float), and a method and a profile may not both set the same one: a mistake
is refused here, before any run starts, with a one-line reason. Parameters the run sets itself
(its files) cannot be set.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from lfd_learner.parameter_file import ParameterFileError, node_parameters

from lfd_experiment.errors import LfdExperimentError

WORLD_SECTIONS = ("/**", "simulator", "oracle")  # the task itself: the same for every method
RUN_PARAMETERS = ("memory_file", "critique_log", "episode_dir", "initial_conditions", "use_sim_time",
                  "output")


class ConfigurationError(LfdExperimentError, ValueError):
    """A method or teacher profile that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Named:
    """A method or a teacher profile."""

    name: str
    about: str
    overrides: Mapping[str, Mapping[str, Any]]  # section -> parameter -> value


@dataclass(frozen=True)
class Configuration:
    """A method with a teacher profile, and what they change in the parameter file."""

    method: str
    teacher: str
    overrides: Mapping[str, Mapping[str, Any]]

    @property
    def key(self) -> str:
        return f"{self.method}/{self.teacher}"


def load_named(path: Path, kind: str) -> dict[str, Named]:
    """The methods (kind "method") or teacher profiles (kind "teacher") of a file.

    Raises:
        ConfigurationError: the file cannot be read or an entry is malformed.
    """
    try:
        document = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigurationError(f"{path}: cannot read the {kind}s: {error}") from None
    if not isinstance(document, dict) or not document:
        raise ConfigurationError(f"{path}: expected a mapping of {kind} names to entries")
    field = "overrides" if kind == "method" else "rules"
    named = {}
    for name, entry in document.items():
        where = f"{path}: {kind} {name!r}"
        if not isinstance(entry, dict) or set(entry) != {"about", field}:
            raise ConfigurationError(f"{where}: expected exactly the keys about and {field}")
        values = entry[field] or {}
        if kind == "teacher":
            values = {"teacher": values}
        if not isinstance(values, dict) or not all(isinstance(v, dict) for v in values.values()):
            raise ConfigurationError(f"{where}: {field} must map names to values")
        named[str(name)] = Named(str(name), str(entry["about"]).strip(), values)
    return named


def pick(named: Mapping[str, Named], names: list[str], kind: str, path: Path) -> list[Named]:
    """The entries of these names, in this order.

    Raises:
        ConfigurationError: a name is unknown or repeated.
    """
    for name in names:
        if name not in named:
            raise ConfigurationError(f"unknown {kind} {name!r}: {path} has {', '.join(named)}")
        if names.count(name) > 1:
            raise ConfigurationError(f"{kind} {name!r} is given twice")
    return [named[name] for name in names]


def _checked(base: Path, entry: Named, kind: str) -> dict[str, dict[str, Any]]:
    sections = yaml.safe_load(Path(base).read_text())
    checked: dict[str, dict[str, Any]] = {}
    for section, values in entry.overrides.items():
        where = f"{kind} {entry.name!r}"
        if section in WORLD_SECTIONS:
            raise ConfigurationError(f"{where} sets section {section!r}: the world and the robot are "
                                     "the same for every configuration")
        if section not in sections:
            raise ConfigurationError(f"{where} sets section {section!r}, which {base} does not have")
        known = node_parameters(base, section)
        checked[section] = {}
        for name, value in values.items():
            if name not in known:
                raise ConfigurationError(f"{where} sets {section}.{name}, a parameter {base} does not have")
            if name in RUN_PARAMETERS:
                raise ConfigurationError(f"{where} sets {section}.{name}, which each run sets itself")
            checked[section][name] = _typed(value, known[name], f"{where}: {section}.{name}")
    return checked


def _typed(value: Any, like: Any, where: str) -> Any:
    """value with the type of the file's value (an int where it has a float becomes a float)."""
    if isinstance(like, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if type(value) is not type(like):
        raise ConfigurationError(f"{where} is {value!r}, of type {type(value).__name__}; the "
                                 f"parameter's is {type(like).__name__}")
    return value


def configuration(base: Path, method: Named, teacher: Named) -> Configuration:
    """A method with a teacher profile, checked against the parameter file.

    Raises:
        ConfigurationError: see the module docstring.
    """
    try:
        overrides = _checked(base, method, "method")
        for section, values in _checked(base, teacher, "teacher profile").items():
            twice = sorted(set(values) & set(overrides.get(section, {})))
            if twice:
                raise ConfigurationError(f"method {method.name!r} and teacher profile {teacher.name!r} "
                                         f"both set {section}.{twice[0]}")
            overrides.setdefault(section, {}).update(values)
    except (OSError, yaml.YAMLError, ParameterFileError) as error:
        raise ConfigurationError(f"{base}: {error}") from None
    return Configuration(method.name, teacher.name, overrides)
