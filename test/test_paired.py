"""Paired differences over seeds and their t intervals (lfd_experiment.paired), against a case
computed by hand and against tabulated quantiles of Student's t."""

from __future__ import annotations

import math

import pytest
from lfd_experiment.paired import paired_difference, spread, t_quantile, t_within


@pytest.mark.parametrize(("df", "quantile"), [(1, 12.7062), (2, 4.3027), (3, 3.1824), (4, 2.7764),
                                              (9, 2.2622), (30, 2.0423)])
def test_the_t_quantile_is_the_tabulated_one(df: int, quantile: float) -> None:
    assert t_quantile(0.95, df) == pytest.approx(quantile, abs=1e-4)
    assert t_within(t_quantile(0.95, df), df) == pytest.approx(0.95, abs=1e-12)


def test_a_paired_difference_by_hand() -> None:
    # d = 3, 2, -1, 5, 3: mean 2.4; squares about it 0.36 + 0.16 + 11.56 + 6.76 + 0.36 = 19.2,
    # sd = sqrt(19.2 / 4) = sqrt(4.8); half width t(0.975, 4) sqrt(4.8) / sqrt(5) = 2.7764 * 0.9798
    a = {1: 80.0, 2: 82.0, 3: 75.0, 4: 90.0, 5: 78.0}
    b = {1: 77.0, 2: 80.0, 3: 76.0, 4: 85.0, 5: 75.0}
    d = paired_difference(a, b)
    assert (d.mean, d.n) == (pytest.approx(2.4), 5)
    assert d.sd == pytest.approx(math.sqrt(4.8))
    half = 2.7764451 * math.sqrt(4.8 / 5)
    assert (d.low, d.high) == (pytest.approx(2.4 - half, abs=1e-6), pytest.approx(2.4 + half, abs=1e-6))
    assert d.within_noise  # -0.32 .. 5.12
    # b lowered by 2 on every seed: the same spread, all above 0
    clear = paired_difference(a, {seed: value - 2.0 for seed, value in b.items()})
    assert clear.low == pytest.approx(d.low + 2.0) and not clear.within_noise


def test_only_seeds_both_have_and_finite_values_are_paired() -> None:
    a = {1: 1.0, 2: 2.0, 3: math.nan, 4: 4.0}
    b = {1: 0.0, 2: 0.0, 3: 0.0, 5: 1.0}
    d = paired_difference(a, b)
    assert (d.n, d.mean) == (2, 1.5)
    one = paired_difference({1: 1.0}, {1: 0.0})
    assert one.n == 1 and math.isnan(one.low) and one.within_noise


def test_spread_is_the_mean_and_sample_sd_of_the_finite_values() -> None:
    s = spread({1: 1.0, 2: 2.0, 3: 6.0, 4: math.nan})
    assert (s.mean, s.sd, s.n) == (3.0, pytest.approx(math.sqrt(7.0)), 3)
    assert math.isnan(spread({1: 5.0}).sd) and spread({}).n == 0
