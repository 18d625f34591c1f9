"""Declaring a node's parameters: each with its type, its range or choices and a description,
which go into its ParameterDescriptor (what `ros2 param describe` shows), and a value checked
once, at declaration, with a one-line reason (ParameterError) for anything out of place.

    rate = declare(node, "control_rate", 25.0, "control steps per second (Hz)", above=0.0)

The type is the default's (bool, int, float, str, a list of str), or given (type_, for an
empty list). Where a float is declared an integer is taken too, as a person writes
`control_rate: 25`: rcl types `25` as an integer, which a double parameter refuses
(InvalidParameterTypeException). So each parameter is first declared with dynamic typing, to
read what the command line and parameter files give, checked, and declared again with its type
and descriptor holding the checked value. Floats must be finite.

Once the node runs, each parameter is treated as ros2_control's nodes treat theirs: declared
with apply, it is applied at run time, and a value set (`ros2 param set`, a set_parameters
call) is checked as at start, then given to apply, which takes it or says why not; either
refusal is the set's answer, with its reason, and the old value stays. Declared without apply,
it is read-only: its descriptor says so (`ros2 param describe`) and rclpy refuses a set with
"Trying to set a read-only parameter". use_sim_time stays rclpy's own.

    declare(node, "kappa", 0.1, "Eq. 3: ...", above=0.0, apply=node.apply_kappa)
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from lfd_learner.command import Limits
from lfd_learner.errors import LfdLearnerError
from lfd_learner.parameter_file import parameter_sources, resolve_path

_INT64 = (-(2**63), 2**63 - 1)
_LIMIT_UNITS = {"v_max": "m/s", "omega_max": "rad/s", "v_dot_max": "m/s^2", "omega_dot_max": "rad/s^2"}


Applier = Callable[[Any], "str | None"]
"""Applies a parameter's new value (checked against its declaration), or returns why it cannot."""

_RunTime = dict[str, tuple[Callable[[Any], Any], Applier]]  # name: (the check of declare, apply)
_RUN_TIME = "_lfd_run_time_parameters"  # the node's attribute that holds its _RunTime


class ParameterError(LfdLearnerError, ValueError):
    """A parameter's value is of the wrong type or out of its range; says which and why."""


def declare(node: Node, name: str, default: Any, description: str, *,
            type_: Parameter.Type | None = None, at_least: float | None = None,
            above: float | None = None, at_most: float | None = None,
            choices: Sequence[str] = (), apply: Applier | None = None) -> Any:
    """Declare the parameter on node and return its checked value (an int given for a float
    parameter as a float, an array as a list): applied at run time by apply, or read-only
    without it (module docstring).

    Raises:
        ParameterError: the value given is of another type, out of range or not a choice.
    """
    type_ = type_ or Parameter.Type.from_parameter_value(default)
    given = node.declare_parameter(name, default, ParameterDescriptor(dynamic_typing=True)).value

    def check(value: Any) -> Any:
        return _checked(name, type_, value, at_least, above, at_most, choices)

    value = check(given)
    descriptor = ParameterDescriptor(name=name, type=type_.value, description=description,
                                     additional_constraints=_constraints(at_least, above, at_most,
                                                                         choices),
                                     read_only=apply is None)
    low = above if above is not None else at_least
    if type_ is Parameter.Type.DOUBLE and (low is not None or at_most is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if low is None else float(low),
            to_value=math.inf if at_most is None else float(at_most))]
    elif type_ is Parameter.Type.INTEGER and (low is not None or at_most is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=_INT64[0] if low is None else math.ceil(low),
            to_value=_INT64[1] if at_most is None else math.floor(at_most), step=1)]
    node.undeclare_parameter(name)
    node.declare_parameter(name, value, descriptor, ignore_override=True)
    if apply is not None:
        _run_time(node)[name] = (check, apply)
    return value


def _run_time(node: Node) -> _RunTime:
    """The node's run-time parameters; the first one adds the callback that checks and applies
    every set of them."""
    parameters: _RunTime | None = getattr(node, _RUN_TIME, None)
    if parameters is None:
        parameters = {}
        setattr(node, _RUN_TIME, parameters)

        def on_set(changes: list[Parameter]) -> SetParametersResult:
            changes = [change for change in changes if change.name in parameters]
            try:  # all checked before any is applied
                values = [parameters[change.name][0](change.value) for change in changes]
            except ParameterError as error:
                return SetParametersResult(successful=False, reason=str(error))
            applied: list[str] = []
            for change, value in zip(changes, values, strict=True):
                if reason := parameters[change.name][1](value):
                    for name in applied:  # an atomic set of several: back to the old values
                        parameters[name][1](node.get_parameter(name).value)
                    return SetParametersResult(successful=False, reason=f"parameter {change.name}: {reason}")
                applied.append(change.name)
            return SetParametersResult(successful=True)

        node.add_on_set_parameters_callback(on_set)
    return parameters


def path_parameter(node: Node, name: str) -> Path:
    """The file a declared parameter names, the same from any working directory
    (parameter_file.resolve_path): relative to the parameter file on the node's command line
    that gave it, or, given with -p, to the working directory; a default is taken as it is."""
    value = node.get_parameter(name).value
    sources = parameter_sources(sys.argv, node.get_name(), node.get_namespace())
    return resolve_path(value, sources.get(name))


def declare_shared(node: Node) -> tuple[float, Limits, bool]:
    """The parameters of config/lfd.yaml's `/**` section that every node of the graph declares:
    control_rate, the Table 1 limits and stamped_cmd."""
    rate = declare(node, "control_rate", 25.0, "control steps per second (Hz)", above=0.0)
    limits = Limits.from_parameters({
        f.name: declare(node, f.name, f.default, f"Table 1 limit ({_LIMIT_UNITS[f.name]})",
                        above=0.0) for f in fields(Limits)})
    stamped = declare(node, "stamped_cmd", False,
                      "geometry_msgs/TwistStamped on cmd_vel instead of Twist")
    return rate, limits, stamped


def _checked(name: str, type_: Parameter.Type, value: Any, at_least: float | None,
             above: float | None, at_most: float | None, choices: Sequence[str]) -> Any:
    given = value

    def refuse(why: str) -> ParameterError:
        return ParameterError(f"parameter {name}: {why}, got {given!r}")

    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if type_ is Parameter.Type.DOUBLE:
        if not number:
            raise refuse("must be a number")
        value = float(value)
        if not math.isfinite(value):
            raise refuse("must be finite")
    elif type_ is Parameter.Type.INTEGER:
        if not number or (isinstance(value, float) and not value.is_integer()):
            raise refuse("must be an integer")
        value = int(value)
    elif type_ is Parameter.Type.STRING_ARRAY:
        if not (isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value)):
            raise refuse("must be a list of strings")
        value = list(value)
    elif Parameter.Type.from_parameter_value(value) is not type_:
        raise refuse(f"must be a {type_.name.lower()}")
    if (at_least is not None and value < at_least) or (above is not None and value <= above) \
            or (at_most is not None and value > at_most):
        raise refuse(f"must be {_constraints(at_least, above, at_most, ())}")
    if choices and value not in choices:
        raise refuse(f"must be one of {', '.join(choices)}")
    return value


def _constraints(at_least: float | None, above: float | None, at_most: float | None,
                 choices: Sequence[str]) -> str:
    parts = [f">= {at_least:g}" if at_least is not None else "",
             f"> {above:g}" if above is not None else "",
             f"<= {at_most:g}" if at_most is not None else "",
             f"one of {', '.join(choices)}" if choices else ""]
    return " and ".join(part for part in parts if part)
