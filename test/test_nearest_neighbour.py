"""Exact 1-NN under the scaled distance (Eq. 2 and 9): the KD-tree search gives the brute-force
answer, ties included, and the policy built on it acts per lookup group."""

from __future__ import annotations

import numpy as np
import pytest
from lfd_learner.command import Command
from lfd_learner.memory import LOOKUPS, OMEGA, LookupGroup, Memory, Trajectory, V
from lfd_learner.nearest_neighbour import ScaledNearestNeighbour, brute_force_nearest, scaled_distances
from lfd_learner.policy import NearestNeighbourPolicy


def random_m(rng: np.random.Generator, n: int) -> np.ndarray:
    """m >= 1 as critiques leave it: most near 1, some raised a lot."""
    m = 1.0 + rng.exponential(0.5, n)
    large = rng.random(n) < 0.05
    m[large] = rng.uniform(10.0, 1e4, large.sum())
    return m


def assert_matches_brute_force(points: np.ndarray, m: np.ndarray, queries: np.ndarray) -> None:
    index = ScaledNearestNeighbour(points)
    m_list = m.tolist()
    for z in queries:
        assert index.query(z, m_list) == brute_force_nearest(z, points, m), f"query {z.tolist()}"


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 17, 100, 1000, 10_000])
def test_equals_brute_force_on_random_memories(n: int) -> None:
    rng = np.random.default_rng(n)
    for dims in (3, 6):
        points = rng.normal(size=(n, dims))
        queries = np.vstack([rng.normal(size=(30, dims)), 3.0 * rng.normal(size=(5, dims)),
                             points[rng.integers(0, n, 5)]])  # far away, and on datapoints
        assert_matches_brute_force(points, random_m(rng, n), queries)


def test_exactly_equal_distances_go_to_the_lowest_index() -> None:
    rng = np.random.default_rng(1)
    # The same point many times, with the same m: every one of them is at the same D.
    points = np.repeat(rng.normal(size=(1, 3)), 50, axis=0)
    index = ScaledNearestNeighbour(points)
    assert index.query(rng.normal(size=3), [2.0] * 50)[0] == 0
    m = [3.0] * 10 + [1.5] * 40
    assert index.query(rng.normal(size=3), m)[0] == 10  # the first of those with the least m


def test_points_symmetric_about_the_query_tie_to_the_lowest_index() -> None:
    z = np.array([0.25, -0.5, 1.0])
    offsets = np.array([[0.5, 0.0, 0.0], [0.0, 0.25, 0.0], [0.0, 0.0, 0.125]])
    far = z + 3.0
    points = np.vstack([far, z + offsets[2], z - offsets[2], far, z - offsets[2]])
    index = ScaledNearestNeighbour(points)
    assert index.query(z, [1.0] * 5) == brute_force_nearest(z, points, np.ones(5))
    assert index.query(z, [1.0] * 5)[0] == 1
    assert index.query(z, [1.0, 2.0, 1.0, 1.0, 1.0])[0] == 2
    # Each offset is a power of two: +-offset give the same squared distance to the last bit.
    m = np.array([1.0, 4.0, 4.0, 1.0, 4.0])
    for axis in range(3):
        symmetric = np.vstack([far, z + offsets[axis], z - offsets[axis]])
        assert ScaledNearestNeighbour(symmetric).query(z, [1.0, 1.0, 1.0])[0] == 1
        assert ScaledNearestNeighbour(symmetric).query(z, m[:3].tolist())[0] == 1


def test_quantized_coordinates_with_many_ties() -> None:
    rng = np.random.default_rng(2)
    for n in (10, 300, 5000):
        points = rng.integers(-3, 4, size=(n, 3)).astype(float) * 0.5
        m = rng.choice([1.0, 2.0, 4.0], n)
        queries = rng.integers(-8, 9, size=(60, 3)).astype(float) * 0.25
        assert_matches_brute_force(points, m, queries)


def test_k_grows_when_the_plain_nearest_points_are_all_scaled_away() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(size=(10_000, 3))
    z = np.zeros(3)
    plain = scaled_distances(z, points, np.ones(len(points)))
    order = np.argsort(plain, kind="stable")
    m = np.ones(len(points))
    m[order[:500]] = 1e6  # the 500 nearest by plain distance look very far
    index, distance = ScaledNearestNeighbour(points).query(z, m.tolist())
    assert (index, distance) == brute_force_nearest(z, points, m)
    assert np.flatnonzero(order == index)[0] >= 500  # found far beyond the first k


def test_every_point_raised_still_gives_the_exact_answer() -> None:
    rng = np.random.default_rng(4)
    points = rng.normal(size=(2000, 3))
    m = rng.uniform(1e3, 1e5, len(points))
    assert_matches_brute_force(points, m, rng.normal(size=(20, 3)))


def test_changing_m_needs_no_new_tree() -> None:
    rng = np.random.default_rng(5)
    points = rng.normal(size=(500, 3))
    index = ScaledNearestNeighbour(points)
    for _ in range(5):
        m = random_m(rng, len(points))
        for z in rng.normal(size=(10, 3)):
            assert index.query(z, m.tolist()) == brute_force_nearest(z, points, m)


def test_an_empty_index_is_refused() -> None:
    with pytest.raises(ValueError, match="non-empty"):
        ScaledNearestNeighbour(np.empty((0, 3)))


def memory(lookup: str, n: int = 200, seed: int = 6) -> Memory:
    rng = np.random.default_rng(seed)
    observations = rng.normal(size=(n, 6)) * [0.5, 0.1, 0.1, 2.0, 0.05, 0.05]
    trajectory = Trajectory(observations, rng.normal(size=(n, 2)) * 0.1)
    base = Memory.from_demonstrations([(1, trajectory)], lookup)
    return base.with_m(np.vstack([random_m(rng, n) for _ in base.groups]).T)


def test_the_grouped_policy_looks_each_group_up_on_its_own() -> None:
    mem = memory("grouped")
    policy = NearestNeighbourPolicy(mem)
    rng = np.random.default_rng(7)
    previous = Command(0.5, -0.25)
    for observation in rng.normal(size=(50, 6)) * [0.5, 0.1, 0.1, 2.0, 0.05, 0.05]:
        action = policy.act(observation, previous)
        z, points = mem.normalized(observation), mem.normalized(mem.observations)
        omega = brute_force_nearest(z[:3], points[:, :3], mem.m[:, 0])
        v = brute_force_nearest(z[3:], points[:, 3:], mem.m[:, 1])
        assert action.datapoints == (omega[0], v[0])
        assert action.distances == (omega[1], v[1])
        assert action.command == Command(previous.v + mem.actions[v[0], V],
                                         previous.omega + mem.actions[omega[0], OMEGA])


def test_the_joint_policy_takes_both_deltas_from_one_datapoint() -> None:
    mem = memory("joint")
    policy = NearestNeighbourPolicy(mem)
    for observation in np.random.default_rng(8).normal(size=(50, 6)):
        action = policy.act(observation, Command(0.0, 0.0))
        j, distance = brute_force_nearest(mem.normalized(observation),
                                          mem.normalized(mem.observations), mem.m[:, 0])
        assert action.datapoints == (j,) and action.distances == (distance,)
        assert action.command == Command(mem.actions[j, V], mem.actions[j, OMEGA])


def test_groups_of_any_dimensions_are_looked_up_on_those(monkeypatch: pytest.MonkeyPatch) -> None:
    interleaved = (LookupGroup("odd", (0, 2, 4), (OMEGA,)), LookupGroup("even", (1, 3, 5), (V,)))
    monkeypatch.setitem(LOOKUPS, "interleaved", interleaved)
    mem = memory("interleaved")
    policy = NearestNeighbourPolicy(mem)
    for observation in np.random.default_rng(9).normal(size=(20, 6)):
        action = policy.act(observation, Command(0.0, 0.0))
        z, points = mem.normalized(observation), mem.normalized(mem.observations)
        assert action.datapoints == tuple(
            brute_force_nearest(z[list(g.observation_dims)], points[:, list(g.observation_dims)],
                                mem.m[:, i])[0] for i, g in enumerate(interleaved))


def test_a_policy_over_a_critiqued_memory_builds_no_tree(monkeypatch: pytest.MonkeyPatch) -> None:
    built = []

    class Counting(ScaledNearestNeighbour):
        def __init__(self, points: np.ndarray) -> None:
            built.append(len(points))
            super().__init__(points)

    monkeypatch.setattr("lfd_learner.policy.ScaledNearestNeighbour", Counting)
    mem = memory("grouped")
    policy = NearestNeighbourPolicy(mem)
    assert built == [200, 200]
    m = mem.m.copy()
    m[:, 0] *= 50.0
    critiqued = policy.with_memory(mem.with_m(m))
    assert built == [200, 200]
    observation = np.zeros(6)
    assert critiqued.act(observation, Command(0.0, 0.0)) == NearestNeighbourPolicy(
        mem.with_m(m)).act(observation, Command(0.0, 0.0))
    # New datapoints change the ranges and the trees: those are rebuilt.
    policy.with_memory(mem.with_demonstration(2, Trajectory(np.ones((1, 6)), np.zeros((1, 2)))))
    assert built == [200, 200, 200, 200, 201, 201]


def test_a_policy_needs_a_memory() -> None:
    with pytest.raises(ValueError, match="empty"):
        NearestNeighbourPolicy(Memory.empty())
