"""Eq. 3 against a worked example, and refused critiques that leave M exactly as it was."""

from __future__ import annotations

import numpy as np
import pytest
from lfd_learner.critique_update import AdviceChange, Change, CritiquedStep, CritiqueError, critique_update
from lfd_learner.memory import Memory, Trajectory
from lfd_learner.memory_file import memory_bytes
from lfd_learner.operators import LEAD, SPEED, Advice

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
    updated, changes, _ = critique_update(memory, steps, kappa=0.1, cap=1.0)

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
    updated, changes, _ = critique_update(memory, [CritiquedStep(B, (2,), 0.0)], kappa=0.1, cap=1.0)
    # B - p2 normalised: 0.1 in dimension 0 and 0.1 in dimension 3: plain 0.02, D = 0.02,
    # raise 0.1 / 0.02 = 5 capped to 1.
    assert updated.m[:, 0].tolist() == [1.0, 1.0, 2.0]
    assert changes == [Change(2, 0, 1.0, 2.0)]
    far = np.array([-2.0, 0.0, 0.0, -4.0, 0.0, 0.0])  # 1 from p0 in dimensions 0 and 3: D = 2
    updated, _, _ = critique_update(memory, [CritiquedStep(far, (0,), 0.0)], kappa=0.1, cap=1.0)
    assert updated.m[0, 0] == pytest.approx(1.05)


def test_kappa_and_cap_are_parameters() -> None:
    memory = example_memory()
    updated, _, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)], kappa=0.03, cap=0.05)
    # omega: 0.03 / 0.36 = 0.0833 capped to 0.05; v: 0.03 / 3 = 0.01 under the cap.
    assert updated.m[0, 0] == pytest.approx(1.05)
    assert updated.m[2, 1] == pytest.approx(1.01)


def test_good_steps_change_nothing_but_count_as_a_critique() -> None:
    memory = example_memory()
    updated, changes, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 1.0)] * 3)
    assert changes == []
    np.testing.assert_array_equal(updated.m, memory.m)
    assert updated.revision == 1


def test_steps_are_applied_in_order_each_on_the_m_left_by_the_last() -> None:
    memory = example_memory()
    once, _, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)])
    twice, _, _ = critique_update(once, [CritiquedStep(A, (0, 2), 0.0)])
    together, _, _ = critique_update(memory, [CritiquedStep(A, (0, 2), 0.0)] * 2)
    np.testing.assert_array_equal(together.m, twice.m)


VALID = CritiquedStep(A, (0, 2), 0.0)


@pytest.mark.parametrize(("steps", "parameters", "message"), [
    ([VALID, CritiquedStep(A, (0, 2), 2.0)], {}, "label g"),
    ([VALID, CritiquedStep(A, (0, 2), -0.5)], {}, "label g"),
    ([VALID, CritiquedStep(A, (0, 2), float("nan"))], {}, "label g"),
    ([VALID, CritiquedStep(A, (0,), 0.0)], {},
     r"1 datapoints in groups of \(1, 1\) for a memory with 2 lookup groups"),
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
    memory, _, _ = critique_update(example_memory(), [VALID])  # not all m = 1, revision 1
    before = memory_bytes(memory)
    with pytest.raises(CritiqueError, match=message):
        critique_update(memory, steps, **parameters)
    assert memory_bytes(memory) == before


def test_a_group_that_used_several_datapoints_raises_each_by_its_own_distance() -> None:
    """A local linear group used datapoints 0 and 1 at the step (neighbours (2, 1)): each is
    raised by Eq. 3 with its own D; the v group's one datapoint as before."""
    updated, changes, _ = critique_update(example_memory(), [CritiquedStep(A, (0, 1, 2), 0.0, (2, 1))])
    # omega part of A: (0.6, 0, 0); p0 at 0.36, p1 = (0.5, 0.5, 0.5) at 0.01 + 0.25 + 0.25
    np.testing.assert_allclose(updated.m[:, 0], [1.0 + 0.1 / 0.36, 1.0 + 0.1 / 0.51, 1.0], rtol=1e-12)
    np.testing.assert_allclose(updated.m[:, 1], [1.0, 1.0, 1.0 + 0.1 / 3.0], rtol=1e-12)
    assert len(changes) == 3


def test_an_operator_is_credited_to_the_datapoints_used_in_its_group_and_replaces_older_advice() -> None:
    """lead_more corrects the turn rate: the omega group's datapoints used at bad steps get its
    signed strength (set, not added); their m and the v group are left alone (the step is
    corrected, not pushed away)."""
    memory = example_memory()
    steps = [CritiquedStep(A, (0, 1, 2), 0.0, (2, 1), Advice.of("lead_more", 2.0)),
             CritiquedStep(B, (2, 0), 0.0, (), Advice.of("lead_more", 1.0))]
    updated, changes, advised = critique_update(memory, steps)
    np.testing.assert_array_equal(updated.advice[:, LEAD], [2.0, 2.0, 1.0])
    np.testing.assert_array_equal(updated.m, memory.m)
    assert changes == []
    assert advised == [AdviceChange(0, LEAD, 0.0, 2.0), AdviceChange(1, LEAD, 0.0, 2.0),
                       AdviceChange(2, LEAD, 0.0, 1.0)]
    again, _, _ = critique_update(updated, [CritiquedStep(A, (0, 2), 0.0, (), Advice.of("lead_less", 0.5))])
    np.testing.assert_array_equal(again.advice[:, LEAD], [-0.5, 2.0, 1.0])  # replaced, not summed
    slower, _, _ = critique_update(updated, [CritiquedStep(A, (0, 2), 0.0, (), Advice.of("slower", 0.3))])
    np.testing.assert_array_equal(slower.advice[:, SPEED], [0.0, 0.0, -0.3])  # the v group's datapoint
    np.testing.assert_array_equal(slower.advice[:, LEAD], updated.advice[:, LEAD])


def test_an_operator_on_a_good_step_or_a_wrong_count_of_datapoints_is_refused() -> None:
    memory = example_memory()
    before = memory_bytes(memory)
    for steps in ([CritiquedStep(A, (0, 2), 1.0, (), Advice.of("lead_more", 1.0))],
                  [CritiquedStep(A, (0, 1, 2), 0.0, (1, 1))],
                  [CritiquedStep(A, (0, 1, 2), 0.0, (3, 0))]):
        with pytest.raises(CritiqueError):
            critique_update(memory, steps)
    assert memory_bytes(memory) == before
