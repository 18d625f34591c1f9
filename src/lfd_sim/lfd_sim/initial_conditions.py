"""The three sets of initial conditions (paper section 5.4): I_train from a grid, I_critiq and
I_test sampled continuously, all disjoint and pruned for feasibility.

Ranges: ball position x, y in [0, 5] m, ball velocity components in [-2.5, 0] m/s (so the ball
starts moving towards the robot), ball speed below the world's limit; the robot at the origin,
facing +x, at rest.

Feasibility (a necessary condition only, as the paper's "simple checks"): the ball does not
start within the interception distance, and a robot driving straight at top speed, accelerating
from rest at the limit and never turning, could reach within the interception distance of
where the ball will be at some step before the ball leaves the bounds or the time runs out.

I_train: the grid points (cell centres) that pass, then as many as the set's size taken from
them with the seed. The sets are generated once and stored in config/initial_conditions.csv;
`python -m lfd_sim.initial_conditions --help` regenerates them.
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, fields
from pathlib import Path

import numpy as np
from lfd_learner.atomic_file import write_atomically
from lfd_learner.parameter_file import node_parameters

from lfd_sim.dynamics import BallState, step_ball
from lfd_sim.errors import LfdSimError
from lfd_sim.world import InitialCondition, World, WorldConfig

SET_NAMES = ("train", "critiq", "test")
SIZES = {"train": 127, "critiq": 120, "test": 100}
POSITION_RANGE = (0.0, 5.0)
VELOCITY_RANGE = (-2.5, 0.0)
_COLUMNS = tuple(field.name for field in fields(InitialCondition))


class InitialConditionsError(LfdSimError, ValueError):
    """A stored set that cannot be read, or a request for a condition that does not exist."""


def reach(t: float, config: WorldConfig) -> float:
    """How far a robot starting at rest can drive straight in time t."""
    v_max, a_max = config.limits.v_max, config.limits.v_dot_max
    t_accel = v_max / a_max
    return 0.5 * a_max * t * t if t < t_accel else v_max * (t - 0.5 * t_accel)


def is_feasible(initial: InitialCondition, config: WorldConfig) -> bool:
    """The checks in the module docstring."""
    try:
        World(config).check(initial)
    except ValueError:
        return False
    ball = BallState(initial.ball_x, initial.ball_y, initial.ball_vx, initial.ball_vy)
    for k in range(config.max_steps + 1):
        if not config.bounds.contains(ball.x, ball.y):
            return False
        gap = math.hypot(ball.x - initial.robot_x, ball.y - initial.robot_y) - config.success_distance
        if k == 0 and gap <= 0.0:
            return False
        if gap <= reach(k * config.dt, config):
            return True
        ball = step_ball(ball, config.alpha, config.dt)
    return False


def _condition(values: Sequence[float], set_name: str, index: int) -> InitialCondition:
    x, y, vx, vy = (float(value) for value in values)
    return InitialCondition(x, y, vx, vy, set=set_name, index=index)


def generate(config: WorldConfig, seed: int, grid_points: int = 4,
             sizes: dict[str, int] | None = None) -> dict[str, list[InitialCondition]]:
    """I_train, I_critiq and I_test for this world, reproducibly from the seed."""
    sizes = sizes or SIZES
    rng = np.random.default_rng(seed)
    low, high = POSITION_RANGE
    positions = low + (np.arange(grid_points) + 0.5) * (high - low) / grid_points
    low, high = VELOCITY_RANGE
    velocities = low + (np.arange(grid_points) + 0.5) * (high - low) / grid_points
    grid = [values for values in itertools.product(positions, positions, velocities, velocities)
            if is_feasible(_condition(values, "train", 0), config)]
    if len(grid) < sizes["train"]:
        raise InitialConditionsError(
            f"only {len(grid)} feasible grid points for {sizes['train']} training conditions: "
            "use more grid points")
    chosen = np.sort(rng.choice(len(grid), sizes["train"], replace=False))
    sets = {"train": [_condition(grid[i], "train", n) for n, i in enumerate(chosen)]}
    taken = {tuple(grid[i]) for i in chosen}
    for name in ("critiq", "test"):
        conditions: list[InitialCondition] = []
        while len(conditions) < sizes[name]:
            values = (*rng.uniform(*POSITION_RANGE, 2), *rng.uniform(*VELOCITY_RANGE, 2))
            candidate = _condition(values, name, len(conditions))
            if tuple(values) not in taken and is_feasible(candidate, config):
                taken.add(tuple(values))
                conditions.append(candidate)
        sets[name] = conditions
    return sets


def to_csv(sets: dict[str, list[InitialCondition]], comment: str) -> str:
    buffer = io.StringIO()
    for line in comment.splitlines():
        buffer.write(f"# {line}\n")
    writer = csv.DictWriter(buffer, _COLUMNS, lineterminator="\n")
    writer.writeheader()
    for name in SET_NAMES:
        for condition in sets[name]:
            writer.writerow({key: repr(value) if isinstance(value, float) else value
                             for key, value in asdict(condition).items()})
    return buffer.getvalue()


def load(path: Path) -> dict[str, list[InitialCondition]]:
    """The stored sets, by name.

    Raises:
        InitialConditionsError: the file is missing or malformed.
    """
    try:
        # (line number in the file, line) of the lines that are not comments, so that errors
        # name the file's own line numbers.
        lines = [(number, line) for number, line in enumerate(Path(path).read_text().splitlines(), 1)
                 if not line.startswith("#")]
    except OSError as error:
        raise InitialConditionsError(f"{path}: cannot read initial conditions: {error}") from None
    sets: dict[str, list[InitialCondition]] = {name: [] for name in SET_NAMES}
    reader = csv.DictReader(line for _, line in lines)
    if tuple(reader.fieldnames or ()) != _COLUMNS:
        raise InitialConditionsError(f"{path}: columns {reader.fieldnames}, expected {list(_COLUMNS)}")
    for row in reader:
        where = f"{path}: line {lines[reader.line_num - 1][0]}"
        if None in row or None in row.values():  # more or fewer fields than columns
            raise InitialConditionsError(f"{where}: expected {len(_COLUMNS)} fields")
        try:
            condition = InitialCondition(
                **{key: float(row[key]) for key in _COLUMNS if key not in ("set", "index")},
                set=row["set"], index=int(row["index"]))
        except ValueError as error:
            raise InitialConditionsError(f"{where}: {error}") from None
        if condition.set not in sets or condition.index != len(sets[condition.set]):
            raise InitialConditionsError(
                f"{where}: unexpected set/index {condition.set}/{condition.index}")
        sets[condition.set].append(condition)
    return sets


def lookup(sets: dict[str, list[InitialCondition]], set_name: str, index: int) -> InitialCondition:
    """One stored condition.

    Raises:
        InitialConditionsError: no such set or index.
    """
    if set_name not in sets:
        raise InitialConditionsError(f"unknown set {set_name!r}; sets are {', '.join(sets)}")
    conditions = sets[set_name]
    if not 0 <= index < len(conditions):
        raise InitialConditionsError(
            f"set {set_name!r} has {len(conditions)} conditions; index {index} does not exist")
    return conditions[index]


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--parameters", type=Path, default=Path("config/lfd.yaml"),
                        help="parameter file with the simulator's world parameters")
    parser.add_argument("--seed", type=int, default=2007)
    parser.add_argument("--grid-points", type=int, default=4, help="grid points per dimension")
    parser.add_argument("--output", type=Path, default=Path("config/initial_conditions.csv"))
    args = parser.parse_args(argv)
    config = WorldConfig.from_parameters(node_parameters(args.parameters, "simulator"))
    sets = generate(config, args.seed, args.grid_points)
    command = ("python -m lfd_sim.initial_conditions "
               f"--parameters {args.parameters} --seed {args.seed} --grid-points {args.grid_points}")
    comment = (f"Initial conditions I_train, I_critiq, I_test (paper section 5.4); see "
               f"lfd_sim/initial_conditions.py.\nGenerated by: {command}")
    text = to_csv(sets, comment)
    write_atomically(args.output, text)
    print(f"{args.output}: " + ", ".join(f"{name} {len(sets[name])}" for name in SET_NAMES))


if __name__ == "__main__":
    main()
