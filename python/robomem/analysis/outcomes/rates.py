"""Success rates with their Wilson score interval.

:func:`wilson_interval` bounds a success rate, :func:`success_rate` makes a
:class:`SuccessRate` (the rate, its interval, how it prints). The formula and why this
interval is in ``docs/outcomes.md`` ("Wilson score interval").
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from robomem.errors import UsageError


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise UsageError(f"{name} must be an integer, not {value!r}")
    return int(value)


def wilson_interval(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate (formula in ``docs/outcomes.md``).

    Parameters
    ----------
    successes : int
        ``0 ≤ successes ≤ n``.
    n : int
        Trials, at least 1.
    confidence : float
        In ``(0, 1)``; 0.95 by default.

    Returns
    -------
    (float, float)
        The lower and upper bound, ``0 ≤ low ≤ successes / n ≤ high ≤ 1``.

    Raises
    ------
    UsageError
        ``n < 1``, ``successes`` outside ``[0, n]``, or a confidence outside ``(0, 1)``.

    Examples
    --------
    >>> low, high = wilson_interval(8, 10)
    >>> round(low, 4), round(high, 4)
    (0.4902, 0.9433)
    """
    k = _check_count(successes, "successes")
    n = _check_count(n, "n")
    if n < 1:
        raise UsageError(f"a success rate needs at least one trial, got n = {n}")
    if not 0 <= k <= n:
        raise UsageError(f"successes must be in [0, n = {n}], got {k}")
    if isinstance(confidence, bool) or not (
        isinstance(confidence, float | int) and 0.0 < confidence < 1.0
    ):
        raise UsageError(f"confidence must be a number in (0, 1), not {confidence!r}")
    z = NormalDist().inv_cdf(1.0 - (1.0 - float(confidence)) / 2.0)
    p = k / n
    z2 = z * z
    denominator = 1.0 + z2 / n
    centre = (p + z2 / (2.0 * n)) / denominator
    half = z / denominator * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    low = 0.0 if k == 0 else max(0.0, centre - half)
    high = 1.0 if k == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class SuccessRate:
    """A success rate with its Wilson score interval.

    Attributes
    ----------
    successes, n : int
        Successes among ``n`` episodes (``n ≥ 1``).
    rate : float
        ``successes / n``.
    low, high : float
        The Wilson interval at ``confidence``.
    confidence : float
    """

    successes: int
    n: int
    rate: float
    low: float
    high: float
    confidence: float = 0.95

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values: every attribute."""
        return {
            "successes": self.successes,
            "n": self.n,
            "rate": self.rate,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
        }

    def __str__(self) -> str:
        percent = round(100 * self.confidence)
        return (
            f"{self.successes}/{self.n} = {self.rate:.2f} "
            f"[{self.low:.2f}, {self.high:.2f}] ({percent} %)"
        )


def success_rate(successes: int, n: int, confidence: float = 0.95) -> SuccessRate:
    """The :class:`SuccessRate` of ``successes`` in ``n`` (see :func:`wilson_interval`).

    Examples
    --------
    >>> str(success_rate(8, 10))
    '8/10 = 0.80 [0.49, 0.94] (95 %)'
    """
    low, high = wilson_interval(successes, n, confidence)
    return SuccessRate(int(successes), int(n), int(successes) / int(n), low, high, confidence)
