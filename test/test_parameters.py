"""lfd_learner/parameters.py on a node of this process (no DDS traffic: a node's own
set_parameters runs the same checks and callbacks as `ros2 param set` through its service)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import rclpy
from lfd_learner.parameters import Applier, ParameterError, declare
from rclpy.node import Node
from rclpy.parameter import Parameter


@pytest.fixture
def node() -> Iterator[Node]:
    context = rclpy.Context()
    rclpy.init(args=["--ros-args", "-p", "given:=3"], context=context)
    node = Node("parameters_test", context=context)
    yield node
    node.destroy_node()
    rclpy.shutdown(context=context)


def test_a_parameter_without_apply_is_read_only(node: Node) -> None:
    assert declare(node, "given", 1.0, "a number", above=0.0) == 3.0  # the command line's int
    descriptor = node.describe_parameter("given")
    assert descriptor.read_only and descriptor.description == "a number"
    assert descriptor.additional_constraints == "> 0"
    result = node.set_parameters([Parameter("given", value=4.0)])[0]
    assert not result.successful and result.reason == "Trying to set a read-only parameter: given."
    assert node.get_parameter("given").value == 3.0


def test_a_run_time_parameter_is_checked_as_declared_then_applied(node: Node) -> None:
    applied: list[float] = []
    declare(node, "rate", 2.0, "a rate", above=0.0, at_most=10.0, apply=applied.append)
    assert not node.describe_parameter("rate").read_only
    assert node.set_parameters([Parameter("rate", value=5.0)])[0].successful
    for bad, reason in ((0.0, "parameter rate: must be > 0 and <= 10, got 0.0"),
                        (11.0, "Parameter rate out of range")):  # rclpy's, from the descriptor
        result = node.set_parameters([Parameter("rate", value=bad)])[0]
        assert not result.successful and result.reason.startswith(reason), result.reason
    assert applied == [5.0] and node.get_parameter("rate").value == 5.0


def test_an_applier_that_refuses_keeps_the_old_value_of_every_parameter_of_the_set(node: Node) -> None:
    state = {"a": 1, "b": 1}

    def setter(name: str, refuse: int | None = None) -> Applier:
        def apply(value: int) -> str | None:
            if value == refuse:
                return f"{value} does not fit"
            state[name] = value
            return None
        return apply

    declare(node, "a", 1, "a count", at_least=0, apply=setter("a"))
    declare(node, "b", 1, "a count", at_least=0, apply=setter("b", refuse=7))
    result = node.set_parameters_atomically([Parameter("a", value=2), Parameter("b", value=7)])
    assert not result.successful and result.reason == "parameter b: 7 does not fit"
    assert state == {"a": 1, "b": 1}  # a was applied, then given its old value back
    assert (node.get_parameter("a").value, node.get_parameter("b").value) == (1, 1)
    assert node.set_parameters_atomically([Parameter("a", value=2), Parameter("b", value=3)]).successful
    assert state == {"a": 2, "b": 3}


def test_a_bad_value_at_start_is_refused_in_one_line(node: Node) -> None:
    with pytest.raises(ParameterError, match=r"^parameter given: must be <= 2, got 3$"):
        declare(node, "given", 1, "a count", at_most=2)
