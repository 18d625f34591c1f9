"""The teacher node: the rule-based demonstrator of teacher.py driving the base.

A ControllerNode (lfd_learner/controller_node.py: inputs, episodes, safety) whose policy is the
teacher's rules. It drives in the phases in drive_phases (train: demonstrations the learner
records; teacher: the teacher's own evaluation). Any other source of commands on cmd_vel, such
as a person with a teleop, can demonstrate instead of it.

It stands in for such a person: with limit_commands false it sends the command its rules want
and leaves the Table 1 limits to the base (the simulator applies them, so the robot moves exactly
as with limited commands), and the learner records what was wanted.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

from lfd_learner.command import Command
from lfd_learner.controller import Step
from lfd_learner.controller_node import ControllerNode
from lfd_learner.nodes import spin
from lfd_learner.parameters import Applier, declare

from lfd_sim.teacher import TeacherPolicy, TeacherRules

_RULES: dict[str, tuple[str, dict[str, Any]]] = {  # lfd_sim/teacher.py
    "k_phi": ("rad/s of turn per rad of ball bearing", {"at_least": 0.0}),
    "k_phi_dot": ("s: rad/s of turn per rad/s of bearing drift", {"at_least": 0.0}),
    "phi_drive": ("rad: beyond this bearing, turn in place", {"above": 0.0}),
    "d_slow": ("m: slow down within this distance of the ball", {"above": 0.0}),
}


class TeacherNode(ControllerNode):
    def __init__(self) -> None:
        super().__init__("teacher", drive_phases=["train", "teacher"], record_phases=[])
        defaults = TeacherRules()
        parameters = {name: declare(self, name, getattr(defaults, name), description, **bound,
                                    apply=self._rule(name))
                      for name, (description, bound) in _RULES.items()}
        self.policy = TeacherPolicy(TeacherRules.from_parameters(parameters), self.limits, self.dt)
        self.controller.policy = self.policy
        self.sends_limited = declare(self, "limit_commands", False, "send commands within Table 1 "
                                     "(true) or the command the rules want, for the base to limit")

    def _rule(self, name: str) -> Applier:
        """Applies a gain or threshold of the rules, from the next step on."""
        def apply(value: float) -> None:
            self.policy.rules = replace(self.policy.rules, **{name: value})
        return apply

    def command_of(self, step: Step) -> Command:
        return step.command if self.sends_limited else step.wanted


def main(args: list[str] | None = None) -> None:
    spin(TeacherNode, args)


if __name__ == "__main__":
    main()
