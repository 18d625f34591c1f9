"""Eq. 3 against a worked example, and refused critiques that leave M exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest
from lfd_learner.critique_update import Change, CritiquedStep, CritiqueError, critique_update
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.memory_file import memory_bytes

# Three datapoints; the ranges are 2 in the omega group's dimensions and 4 in the v group's,
# so in normalised coordinates p0 = 0, p1 = 0.5 and p2 = 1 in every dimension.
POINTS = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                   [1.0, 1.0, 1.0, 2.0, 2.0, 2.0],
                   [2.0, 2.0, 2.0, 4.0, 4.0, 4.0]])


def example_memory(lookup: str = "grouped") -> Memory:
    return Memory.from_demonstrations([(1, Trajectory(POINTS, np.zeros((3, 2))))], lookup)


A = np.array([1.2, 0.0, 0.0, 0.0, 0.0, 0.0])  # omega part 0.6 from p0; v part 0 (= p0's)
B = np.array([2.2, 2.0, 2.0, 4.4, 4.0, 4.0])  # omega part 0.1 from p2 in one dimension


def test_worked_example() -> None:
    steps = [
        CritiquedStep(A, (0, 2), 0.0),
        CritiquedStep(A, (0, 2), 0.0),  # the same datapoints again: raised again, by less
        CritiquedStep(POINTS[1], (1, 1), 0.0),  # on the datapoint: D = 0, raised by the cap
        CritiquedStep(A, (0, 2), 1.0),  # good: nothing
        CritiquedStep(B, (2, 0), 0.5),  # graded: half the raise
    ]
    memory = example_memory()
    updated, changes = critique_update(memory, steps, kappa=0.1, cap=1.0)

    # Step 0, omega group, datapoint 0: plain distance 0.6^2 = 0.36, D = 1 * 0.36,
    # raise 0.1 / 0.36 (below the cap).
    m0_omega = 1.0 + 0.1 / 0.36
    # Step 0, v group, datapoint 2: A's v part is 0, p2's is (1, 1, 1): plain 3, D = 3.
    m2_v = 1.0 + 0.1 / 3.0
    # Step 1 repeats both with the m step 0 left: D = m * plain.
    m0_omega += 0.1 / (m0_omega * 0.36)
    m2_v += 0.1 / (m2_v * 3.0)
    # Step 2: D = 0 in both groups: the cap, 1.
    m1_omega = m1_v = 2.0
    # Step 4, g = 0.5: omega datapoint 2 at plain 0.1^2 = 0.01, 0.1 / 0.01 = 10 capped to 1,
    # times 1 - g; v datapoint 0 at plain 1.1^2 + 1 + 1 = 3.21, raise 0.1 / 3.21 times 1 - g.
    m2_omega = 1.0 + 0.5 * 1.0
    m0_v = 1.0 + 0.5 * 0.1 / 3.21

    expected = np.array([[m0_omega, m0_v], [m1_omega, m1_v], [m2_omega, m2_v]])
    np.testing.assert_allclose(updated.m, expected, rtol=1e-12)
    assert updated.revision == memory.revision + 1
    assert [(c.datapoint, c.group, c.m_before) for c in changes] == [
        (0, 0, 1.0), (0, 1, 1.0), (1, 0, 1.0), (1, 1, 1.0), (2, 0, 1.0), (2, 1, 1.0)]
    assert [c.m_after for c in changes] == updated.m.reshape(-1).tolist()
    np.testing.assert_array_equal(memory.m, np.ones((3, 2)))  # the old memory is untouched
    assert updated.observations is memory.observations


def test_joint_lookup_uses_all_six_dimensions() -> None:
    memory = example_memory("joint")
    updated, changes = critique_update(memory, [CritiquedStep(B, (2,), 0.0)], kappa=0.1, cap=1.0)
    # B - p2 normalised: 0.1 in dimension 0 and 0.1 in dimension 3: plain 0.02, D = 0.02,
    # raise 0.1 / 0.02 = 5 capped to 1.
    assert updated.m[:, 0].tolist() == [1.0, 1.0, 2.0]
    assert changes == [Change(2, 0, 1.0, 2.0)]
    far = np.array([-2.0, 0.0, 0.0, -4.0, 0.0, 0.0])  # 1 from p0 in dimensions 0 and 3: D = 2
    updated, _ = critique_update(memory, [CritiquedStep(far, (0,), 0.0)], kappa=0.1, cap=1.0)
    assert updated.m[0, 0] == pytest.approx(1.05)


def test_kappa_and_cap_are_parameters() -> None:
    memory = example_memory()
    updated, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)], kappa=0.03, cap=0.05)
    # omega: 0.03 / 0.36 = 0.0833 capped to 0.05; v: 0.03 / 3 = 0.01 under the cap.
    assert updated.m[0, 0] == pytest.approx(1.05)
    assert updated.m[2, 1] == pytest.approx(1.01)


def test_good_steps_change_nothing_but_count_as_a_critique() -> None:
    memory = example_memory()
    updated, changes = critique_update(memory, [CritiquedStep(A, (0, 2), 1.0)] * 3)
    assert changes == []
    np.testing.assert_array_equal(updated.m, memory.m)
    assert updated.revision == 1


def test_steps_are_applied_in_order_each_on_the_m_left_by_the_last() -> None:
    memory = example_memory()
    once, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)])
    twice, _ = critique_update(once, [CritiquedStep(A, (0, 2), 0.0)])
    together, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)] * 2)
    np.testing.assert_array_equal(together.m, twice.m)


VALID = CritiquedStep(A, (0, 2), 0.0)


@pytest.mark.parametrize(("steps", "parameters", "message"), [
    ([VALID, CritiquedStep(A, (0, 2), 2.0)], {}, "label g"),
    ([VALID, CritiquedStep(A, (0, 2), -0.5)], {}, "label g"),
    ([VALID, CritiquedStep(A, (0, 2), float("nan"))], {}, "label g"),
    ([VALID, CritiquedStep(A, (0,), 0.0)], {}, "1 datapoints for a memory with 2 lookup groups"),
    ([VALID, CritiquedStep(A, (0, 1, 2), 0.0)], {}, "3 datapoints"),
    ([VALID, CritiquedStep(A, (0, 3), 0.0)], {}, "outside a memory of 3"),
    ([VALID, CritiquedStep(A, (-1, 0), 0.0)], {}, "outside"),
    ([VALID, CritiquedStep(A[:5], (0, 0), 0.0)], {}, "6 finite values"),
    ([VALID, CritiquedStep(np.full(6, np.inf), (0, 0), 0.0)], {}, "6 finite values"),
    ([], {}, "no steps"),
    ([VALID], {"kappa": 0.0}, "kappa"),
    ([VALID], {"cap": float("nan")}, "cap"),
])
def test_a_refused_critique_leaves_the_memory_as_it_was(
        steps: list[CritiquedStep], parameters: dict, message: str) -> None:
    """Even when steps before the bad one were valid: nothing is applied. (Over the learner's
    service, with its memory file, in test_learner_node.py.)"""
    memory, _ = critique_update(example_memory(), [VALID])  # not all m = 1, revision 1
    before = memory_bytes(memory)
    with pytest.raises(CritiqueError, match=message):
        critique_update(memory, steps, **parameters)
    assert memory_bytes(memory) == before
