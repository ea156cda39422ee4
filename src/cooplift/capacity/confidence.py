"""Exact binomial confidence bounds on a pass probability (Clopper and Pearson, 1934).

``k`` passes in ``n`` independent draws with one unknown pass probability
``P``: the one-sided lower bound at confidence ``c`` is the ``P_L`` for which
seeing ``k`` or more passes has probability ``1 - c``,
``sum_{j >= k} C(n, j) P_L^j (1 - P_L)^(n - j) = 1 - c``, that is the
``1 - c`` quantile of the Beta(k, n - k + 1) distribution (``0`` when
``k = 0``).  The upper bound mirrors it: the ``c`` quantile of
Beta(k + 1, n - k) (``1`` when ``k = n``).  Each bound alone covers ``P``
with probability at least ``c`` whatever ``P`` is ("exact": conservative,
never below ``c``); the two together form a two-sided interval of level
``2 c - 1``.  See docs/dlcc.md, "A capacity with a confidence bound".
"""

from __future__ import annotations

import math

from cooplift.errors import ConfigError

__all__ = ["lower_bound", "min_draws", "passes_needed", "upper_bound"]


def _check(passes: int, draws: int, confidence: float) -> None:
    if not (isinstance(draws, int) and draws >= 1):
        raise ConfigError("draws", "an integer >= 1", draws)
    if not (isinstance(passes, int) and 0 <= passes <= draws):
        raise ConfigError("passes", f"an integer in [0, {draws}]", passes)
    if not (math.isfinite(confidence) and 0.0 < confidence < 1.0):
        raise ConfigError("confidence", "a number in (0, 1)", confidence)


def lower_bound(passes: int, draws: int, confidence: float) -> float:
    """One-sided Clopper-Pearson lower bound on the pass probability.

    Parameters
    ----------
    passes, draws
        ``k`` passes among ``n`` independent draws.
    confidence
        ``c`` in (0, 1): ``P >= lower_bound`` holds with probability ``>= c``.

    Returns
    -------
    float
        ``Beta(k, n - k + 1)`` quantile at ``1 - c``; 0 for ``k = 0``.
    """
    _check(passes, draws, confidence)
    if passes == 0:
        return 0.0
    from scipy.stats import beta

    return float(beta.ppf(1.0 - confidence, passes, draws - passes + 1))


def upper_bound(passes: int, draws: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper bound: ``Beta(k + 1, n - k)`` quantile at ``c``; 1 for
    ``k = n``."""
    _check(passes, draws, confidence)
    if passes == draws:
        return 1.0
    from scipy.stats import beta

    return float(beta.ppf(confidence, passes + 1, draws - passes))


def passes_needed(draws: int, confidence: float, required: float) -> int | None:
    """The fewest passes ``k`` of ``draws`` with ``lower_bound(k, draws, c) >= required``.

    ``None`` when even ``draws`` passes of ``draws`` do not reach it (then no
    mass can be accepted; see :func:`min_draws`).  The bound increases with
    ``k``, so the verdict on a mass is ``passes >= passes_needed``.
    """
    if not (math.isfinite(required) and 0.0 < required < 1.0):
        raise ConfigError("pass_probability", "a number in (0, 1)", required)
    if lower_bound(draws, draws, confidence) < required:
        return None
    lo, hi = 0, draws  # lower_bound(hi) >= required > lower_bound(lo) (lower_bound(0) = 0)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if lower_bound(mid, draws, confidence) >= required:
            hi = mid
        else:
            lo = mid
    return hi


def min_draws(confidence: float, required: float) -> int:
    """The fewest draws with which all passing reaches ``required``: ``(1 - c)^(1/n) >= p``.

    With ``n`` passes of ``n`` the lower bound is ``(1 - c)^(1/n)``, so
    ``n >= ln(1 - c) / ln(p)``.
    """
    if not (math.isfinite(confidence) and 0.0 < confidence < 1.0):
        raise ConfigError("confidence", "a number in (0, 1)", confidence)
    if not (math.isfinite(required) and 0.0 < required < 1.0):
        raise ConfigError("pass_probability", "a number in (0, 1)", required)
    n = max(1, math.ceil(math.log(1.0 - confidence) / math.log(required) - 1e-12))
    while (1.0 - confidence) ** (1.0 / n) < required:  # guard the rounding above
        n += 1
    return n
