"""What a Learner runs with, read from a node's parameters in one place.

The learner node (from its declared parameters), the headless graph and the offline tools (from
the learner's section of a parameter file, with `/**`) all build their Learner from
LearnerSettings.from_parameters, so that the same parameters give the same learner. A new
option of the learner is a field here, its parameter in PARAMETERS' mapping and config/lfd.yaml.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields

from lfd_learner.command import Limits, control_period
from lfd_learner.controller import POSITION_LIMIT
from lfd_learner.memory import LOOKUPS, OMEGA, LookupGroup, V
from lfd_learner.observations import OBSERVATION_NAMES
from lfd_learner.policy import ACTIONS, GroupModel, PolicyOptions

OPERATOR_UPDATES = ("credit", "execute")
_PAPER_INPUTS = {"omega": ("phi", "phi_dot", "theta_dot"), "v": ("d", "d_dot", "dr_dot")}


@dataclass(frozen=True)
class LearnerSettings:
    limits: Limits  # Table 1
    dt: float  # s, the control period: 1 / control_rate
    lookup: str = "grouped"  # LOOKUPS
    kappa: float = 0.1  # Eq. 3: m += min(cap, kappa / D)
    cap: float = 1.0
    traces_kept: int = 500  # executions whose decision traces are kept for critique
    drive_phases: tuple[str, ...] = ("critique", "test")
    record_phases: tuple[str, ...] = ("train",)
    from_first_command: bool = True  # parameter demonstration_from_first_command
    position_limit: float = POSITION_LIMIT  # m: positions beyond are refused (controller.py)
    # Options beyond the paper (policy.py); the defaults are the paper's learner.
    actions: str = "delta"  # ACTIONS
    omega_inputs: tuple[str, ...] = _PAPER_INPUTS["omega"]  # grouped lookup: the omega group's
    omega_model: str = "nearest"
    omega_neighbours: int = 1
    v_inputs: tuple[str, ...] = _PAPER_INPUTS["v"]
    v_model: str = "nearest"
    v_neighbours: int = 1
    operator_update: str = "credit"  # OPERATOR_UPDATES: how a critique's operator is taken

    def __post_init__(self) -> None:
        if self.lookup not in LOOKUPS:
            raise ValueError(f"unknown lookup {self.lookup!r}; known: {', '.join(LOOKUPS)}")
        if self.actions not in ACTIONS:
            raise ValueError(f"unknown actions {self.actions!r}; known: {', '.join(ACTIONS)}")
        if self.operator_update not in OPERATOR_UPDATES:
            raise ValueError(f"unknown operator_update {self.operator_update!r}; known: "
                             f"{', '.join(OPERATOR_UPDATES)}")
        for name in ("omega", "v"):
            inputs = getattr(self, f"{name}_inputs")
            unknown = [i for i in inputs if i not in OBSERVATION_NAMES]
            if not inputs or unknown or len(set(inputs)) != len(inputs):
                raise ValueError(f"{name}_inputs must be distinct observations of "
                                 f"{', '.join(OBSERVATION_NAMES)}, got {list(inputs)}")
        if self.lookup == "joint" and self.policy_options().groups is not None:
            raise ValueError("the joint lookup takes the paper's inputs and 1-NN: leave the "
                             "omega_* and v_* options at their defaults")
        self.policy_options()  # checks the models
        for name in ("kappa", "cap"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if self.traces_kept < 1:
            raise ValueError(f"traces_kept must be >= 1, got {self.traces_kept!r}")
        if not self.position_limit > 0.0:
            raise ValueError(f"position_limit must be > 0, got {self.position_limit!r}")

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, object]) -> LearnerSettings:
        """The settings of a learner node with these parameters (names as in config/lfd.yaml).

        Raises:
            KeyError: a parameter is missing (parameter_names lists them).
            ValueError: a parameter is out of range or of the wrong type.
        """
        missing = [name for name in cls.parameter_names() if name not in parameters]
        if missing:
            raise KeyError(f"the learner's parameters lack {', '.join(missing)}")
        p = parameters
        return cls(
            limits=Limits.from_parameters(p),
            dt=control_period(p["control_rate"]),  # type: ignore[arg-type]
            lookup=str(p["lookup"]),
            kappa=_number(p, "kappa"),
            cap=_number(p, "cap"),
            traces_kept=int(_number(p, "traces_kept")),
            drive_phases=_strings(p, "drive_phases"),
            record_phases=_strings(p, "record_phases"),
            from_first_command=bool(p["demonstration_from_first_command"]),
            # A parameter file older than position_limit (a run's) lacks it: the default.
            position_limit=_number({"position_limit": POSITION_LIMIT, **p}, "position_limit"),
            actions=str(p["actions"]),
            omega_inputs=_strings(p, "omega_inputs"),
            omega_model=str(p["omega_model"]),
            omega_neighbours=int(_number(p, "omega_neighbours")),
            v_inputs=_strings(p, "v_inputs"),
            v_model=str(p["v_model"]),
            v_neighbours=int(_number(p, "v_neighbours")),
            operator_update=str(p["operator_update"]),
        )

    @staticmethod
    def parameter_names() -> tuple[str, ...]:
        """The parameters from_parameters reads."""
        return ("control_rate", *(f.name for f in fields(Limits)), "lookup", "kappa", "cap",
                "traces_kept", "drive_phases", "record_phases", "demonstration_from_first_command",
                "actions", "omega_inputs", "omega_model", "omega_neighbours", "v_inputs", "v_model",
                "v_neighbours", "operator_update")

    def policy_options(self) -> PolicyOptions:
        """The policy's options (None groups: the paper's, nothing to override)."""
        models = tuple(
            GroupModel(LookupGroup(name, _dims(getattr(self, f"{name}_inputs")), (action,)),
                       getattr(self, f"{name}_model"), getattr(self, f"{name}_neighbours"))
            for name, action in (("omega", OMEGA), ("v", V)))
        paper = all(m.model == "nearest" and m.group.observation_dims == g.observation_dims
                    for m, g in zip(models, LOOKUPS["grouped"], strict=True))
        return PolicyOptions(None if paper else models, self.actions, self.dt)

    @property
    def groups(self) -> tuple[LookupGroup, ...]:
        """The lookup groups the policy uses, with their inputs."""
        groups = self.policy_options().groups
        return LOOKUPS[self.lookup] if groups is None else tuple(m.group for m in groups)

    @property
    def dt_ns(self) -> int:
        return round(self.dt * 1e9)


def _dims(names: Sequence[str]) -> tuple[int, ...]:
    return tuple(OBSERVATION_NAMES.index(name) for name in names)


def _number(parameters: Mapping[str, object], name: str) -> float:
    value = parameters[name]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return float(value)


def _strings(parameters: Mapping[str, object], name: str) -> tuple[str, ...]:
    value = parameters[name]
    if not isinstance(value, Sequence) or isinstance(value, str) or \
            not all(isinstance(item, str) for item in value):
        raise ValueError(f"{name} must be a list of strings, got {value!r}")
    return tuple(value)
