"""The memory M = G(TR): datapoints, trajectory ids, m per group, lookup groups and Sigma."""

from __future__ import annotations

import numpy as np
import pytest
from lfd_learner.memory import (
    ACTION_NAMES,
    APPROVED,
    DEMONSTRATION,
    LOOKUPS,
    OMEGA,
    OPERATOR,
    Memory,
    Trajectory,
    V,
)
from lfd_learner.observations import OBSERVATION_NAMES


def trajectory(k: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    return Trajectory(rng.normal(size=(k, 6)), rng.normal(size=(k, 2)))


def test_groups_are_the_papers_two_lookups_and_the_joint_option() -> None:
    omega, v = LOOKUPS["grouped"]
    assert [OBSERVATION_NAMES[i] for i in omega.observation_dims] == ["phi", "phi_dot", "theta_dot"]
    assert [ACTION_NAMES[i] for i in omega.action_dims] == ["delta_omega_cmd"]
    assert [OBSERVATION_NAMES[i] for i in v.observation_dims] == ["d", "d_dot", "dr_dot"]
    assert [ACTION_NAMES[i] for i in v.action_dims] == ["delta_v_cmd"]
    (joint,) = LOOKUPS["joint"]
    assert joint.observation_dims == tuple(range(6))
    assert joint.action_dims == (OMEGA, V)


@pytest.mark.parametrize(("lookup", "groups"), [("grouped", 2), ("joint", 1)])
def test_one_datapoint_per_step_with_m_one_per_group(lookup: str, groups: int) -> None:
    first, second = trajectory(3, 1), trajectory(2, 2)
    memory = Memory.from_demonstrations([(7, first), (9, second)], lookup)
    assert len(memory) == 5
    np.testing.assert_array_equal(memory.observations, np.vstack([first.observations, second.observations]))
    np.testing.assert_array_equal(memory.actions, np.vstack([first.actions, second.actions]))
    assert memory.trajectory.tolist() == [7, 7, 7, 9, 9]
    assert memory.step.tolist() == [0, 1, 2, 0, 1]
    np.testing.assert_array_equal(memory.m, np.ones((5, groups)))
    assert memory.revision == 0
    assert len(memory.groups) == groups


def test_memory_is_read_only_and_independent_of_its_sources() -> None:
    source = trajectory(3, 1)
    memory = Memory.from_demonstrations([(1, source)])
    source.observations[0, 0] = 99.0
    assert memory.observations[0, 0] != 99.0
    for array in (memory.observations, memory.actions, memory.trajectory, memory.step, memory.m):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0


def test_sigma_is_the_range_of_each_dimension_and_one_for_a_constant_one() -> None:
    observations = np.array([[0.0, -1.0, 2.0, 5.0, 0.0, 1.0],
                             [1.0, 3.0, 2.0, 0.0, 0.5, 1.0],
                             [0.5, 1.0, 2.0, 1.0, 0.25, 1.0]])
    memory = Memory.from_demonstrations([(1, Trajectory(observations, np.zeros((3, 2))))])
    np.testing.assert_array_equal(memory.scale, [1.0, 4.0, 1.0, 5.0, 0.5, 1.0])
    np.testing.assert_array_equal(memory.normalized(np.array([1.0, 4.0, 3.0, 10.0, 1.0, 2.0])),
                                  [1.0, 1.0, 3.0, 2.0, 2.0, 2.0])


def test_normalised_squared_distance_is_eq_9_with_sigma_the_squared_ranges() -> None:
    memory = Memory.from_demonstrations([(1, trajectory(20, 4))])
    sigma = np.diag(np.ptp(memory.observations, axis=0) ** 2)
    o, o_i = np.random.default_rng(5).normal(size=6), memory.observations[3]
    eq_9 = (o - o_i) @ np.linalg.inv(sigma) @ (o - o_i)
    difference = memory.normalized(o) - memory.normalized(o_i)
    assert difference @ difference == pytest.approx(eq_9, rel=1e-12)


def test_an_empty_memory_has_unit_scale() -> None:
    memory = Memory.empty("joint")
    assert len(memory) == 0
    assert memory.m.shape == (0, 1)
    np.testing.assert_array_equal(memory.scale, np.ones(6))


def test_with_m_counts_the_critique_and_keeps_the_datapoints() -> None:
    memory = Memory.from_demonstrations([(1, trajectory(4, 1))])
    m = memory.m.copy()
    m[2, 1] = 3.5
    updated = memory.with_m(m)
    assert updated.revision == 1
    assert updated.m[2, 1] == 3.5 and memory.m[2, 1] == 1.0
    # The very same arrays: a policy over the updated memory keeps its KD-trees.
    assert updated.observations is memory.observations


def test_with_demonstration_appends_with_m_one_and_keeps_earlier_m() -> None:
    memory = Memory.from_demonstrations([(1, trajectory(2, 1))])
    memory = memory.with_m(np.full((2, 2), 2.0))
    grown = memory.with_demonstration(4, trajectory(3, 2))
    assert grown.trajectory.tolist() == [1, 1, 4, 4, 4]
    assert grown.step.tolist() == [0, 1, 0, 1, 2]
    np.testing.assert_array_equal(grown.m, [[2, 2], [2, 2], [1, 1], [1, 1], [1, 1]])
    assert grown.revision == 1


@pytest.mark.parametrize(("change", "message"), [
    ({"lookup": "nearest"}, "unknown lookup"),
    ({"observations": np.zeros((2, 5))}, "observations has shape"),
    ({"actions": np.zeros((3, 2))}, "actions has shape"),
    ({"trajectory": np.zeros(1)}, "trajectory has shape"),
    ({"m": np.ones((2, 1))}, "m has shape"),
    ({"m": np.array([[1.0, 0.5], [1.0, 1.0]])}, ">= 1"),
    ({"m": np.array([[1.0, np.inf], [1.0, 1.0]])}, ">= 1"),
    ({"observations": np.full((2, 6), np.nan)}, "finite"),
    ({"revision": -1}, "revision"),
])
def test_inconsistent_memories_are_refused(change: dict, message: str) -> None:
    fields = {"lookup": "grouped", "observations": np.zeros((2, 6)), "actions": np.zeros((2, 2)),
              "trajectory": np.ones(2), "step": np.arange(2), "m": np.ones((2, 2))}
    fields.update(change)
    with pytest.raises(ValueError, match=message):
        Memory(**fields)


def test_trajectories_must_pair_each_observation_with_an_action() -> None:
    with pytest.raises(ValueError, match=r"\(k, 6\)"):
        Trajectory(np.zeros((3, 5)), np.zeros((3, 2)))
    with pytest.raises(ValueError, match=r"\(3, 2\)"):
        Trajectory(np.zeros((3, 6)), np.zeros((2, 2)))


def test_without_drops_the_datapoints_of_the_origins_and_keeps_the_rest_as_they_were() -> None:
    memory = Memory.from_demonstrations([(1, trajectory(2, 1))])
    memory = memory.with_demonstration(5, trajectory(3, 2), APPROVED)
    memory = memory.with_demonstration(6, trajectory(1, 3), OPERATOR)
    memory = memory.with_update(m=np.arange(12.0).reshape(6, 2) + 1, advice=np.eye(6, memory.advice.shape[1]))
    kept = memory.without([APPROVED])
    assert kept.trajectory.tolist() == [1, 1, 6] and kept.origin.tolist() == [DEMONSTRATION] * 2 + [OPERATOR]
    rows = [0, 1, 5]
    for name in ("observations", "actions", "commands", "step", "m", "advice"):
        np.testing.assert_array_equal(getattr(kept, name), getattr(memory, name)[rows], err_msg=name)
    assert kept.revision == memory.revision
    assert len(memory.without([APPROVED, OPERATOR])) == 2 and len(memory.without([])) == 6
