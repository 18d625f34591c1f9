"""Figures over seeds: mean and standard deviation, and paired differences with a 95 % Student t
interval.

Every configuration of a study runs on the same seeds (the same condition sets and round
orders), so two configurations are compared seed by seed: d_s = a_s - b_s, and the interval is
mean(d) +- t(0.975, n - 1) sd(d) / sqrt(n), with sd the sample standard deviation (n - 1). The t
interval, not a bootstrap: with 5 seeds a bootstrap of the mean is too narrow. A difference is
"within noise" when its interval holds 0. Seeds where a figure is not a number (e.g. a length
with no condition where all succeeded) are left out of it, and n says how many remained.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class Spread:
    """Mean and sample standard deviation (nan below 2 values) over n values."""

    mean: float
    sd: float
    n: int


@dataclass(frozen=True)
class Difference:
    """A paired difference a - b over n seeds, with its 95 % t interval [low, high]."""

    mean: float
    sd: float
    n: int
    low: float
    high: float

    @property
    def within_noise(self) -> bool:
        """The interval holds 0 (or there are too few seeds for one)."""
        return not (self.low > 0.0 or self.high < 0.0)


def spread(values: Mapping[int, float]) -> Spread:
    """Mean and sd of the finite values (by seed)."""
    finite = [v for v in values.values() if math.isfinite(v)]
    n = len(finite)
    if n == 0:
        return Spread(math.nan, math.nan, 0)
    mean = math.fsum(finite) / n
    sd = math.sqrt(math.fsum((v - mean) ** 2 for v in finite) / (n - 1)) if n > 1 else math.nan
    return Spread(mean, sd, n)


def t_within(t: float, df: int) -> float:
    """P(|T| < t) for Student's t with df degrees of freedom (Abramowitz and Stegun 26.7.3-4,
    exact for integer df)."""
    theta = math.atan(t / math.sqrt(df))
    c2, term = math.cos(theta) ** 2, 1.0
    if df == 1:
        return 2.0 / math.pi * theta
    if df % 2 == 1:
        total = 0.0
        for k in range(1, (df - 1) // 2 + 1):  # 1, (2/3) c^2, (2*4)/(3*5) c^4, ...
            total += term
            term *= c2 * (2 * k) / (2 * k + 1)
        return 2.0 / math.pi * (theta + math.sin(theta) * math.cos(theta) * total)
    total = 0.0
    for k in range(1, df // 2 + 1):  # 1, (1/2) c^2, (1*3)/(2*4) c^4, ...
        total += term
        term *= c2 * (2 * k - 1) / (2 * k)
    return math.sin(theta) * total


def t_quantile(confidence: float, df: int) -> float:
    """t such that P(|T| < t) = confidence (by bisection on t_within)."""
    if df < 1 or not 0.0 < confidence < 1.0:
        raise ValueError(f"need df >= 1 and a confidence in (0, 1), got {df} and {confidence}")
    low, high = 0.0, 1.0
    while t_within(high, df) < confidence:
        high *= 2.0
    for _ in range(200):
        middle = 0.5 * (low + high)
        if t_within(middle, df) < confidence:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


def paired_difference(a: Mapping[int, float], b: Mapping[int, float],
                      confidence: float = 0.95) -> Difference:
    """a - b over the seeds where both are finite, with its t interval (nan below 2 seeds)."""
    differences = {seed: a[seed] - b[seed] for seed in sorted(a.keys() & b.keys())
                   if math.isfinite(a[seed]) and math.isfinite(b[seed])}
    s = spread(differences)
    if s.n < 2:
        return Difference(s.mean, s.sd, s.n, math.nan, math.nan)
    half = t_quantile(confidence, s.n - 1) * s.sd / math.sqrt(s.n)
    return Difference(s.mean, s.sd, s.n, s.mean - half, s.mean + half)
