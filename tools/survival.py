"""
Kaplan-Meier estimate of time-to-event data with right censoring (issue 19).

A training run either reaches a curriculum level at some env step (an *event*) or stops at its
budget without reaching it (*censored* there: all we know is that its time is larger). The
Kaplan-Meier product-limit estimate of the survival function S(t) = P(T > t) uses both::

    S(t) = prod over event times t_j <= t of (1 - d_j / n_j)

with d_j the events at t_j and n_j the runs still at risk just before t_j (time >= t_j; a run
censored at t_j counts as at risk there, the usual convention). The median time is the
smallest t with S(t) <= 0.5, and does not exist (None) while more than half the runs are
censored before the curve gets there.
"""

from typing import NamedTuple, Optional, Sequence

import numpy as np


class SurvivalCurve(NamedTuple):
    """The Kaplan-Meier step function: S(t) = survival[k] for times[k] <= t < times[k + 1]."""

    times: np.ndarray
    """Distinct event times, increasing (censoring times alone do not step the curve)."""
    survival: np.ndarray
    """S just after each event time."""
    at_risk: np.ndarray
    """n_j: runs with time >= times[j]."""
    events: np.ndarray
    """d_j: events at times[j]."""


def kaplan_meier(times: Sequence[float], observed: Sequence[bool]) -> SurvivalCurve:
    """
    Return the Kaplan-Meier curve of ``times``; ``observed[i]`` False: run i is censored.

    >>> kaplan_meier([1, 2, 2, 3], [True, True, False, True]).survival.tolist()
    [0.75, 0.5, 0.0]
    """
    t = np.asarray(times, dtype=float)
    d = np.asarray(observed, dtype=bool)
    if t.shape != d.shape or t.ndim != 1:
        raise ValueError('times and observed must be 1-D and of one length')
    if np.any(~np.isfinite(t)):
        raise ValueError('times must be finite (a run that never ended has no time)')
    event_times = np.unique(t[d])
    at_risk = np.array([(t >= s).sum() for s in event_times], dtype=int)
    events = np.array([(d & (t == s)).sum() for s in event_times], dtype=int)
    survival = np.cumprod(1.0 - events / np.maximum(at_risk, 1))
    return SurvivalCurve(event_times, survival, at_risk, events)


def km_median(times: Sequence[float], observed: Sequence[bool]) -> Optional[float]:
    """Return the smallest event time with Kaplan-Meier S(t) <= 0.5, or None if none is."""
    curve = kaplan_meier(times, observed)
    below = np.nonzero(curve.survival <= 0.5 + 1e-12)[0]
    return float(curve.times[below[0]]) if below.size else None


def bootstrap_ratio(slow: tuple[Sequence[float], Sequence[bool]],
                    fast: tuple[Sequence[float], Sequence[bool]], draws: int = 2000,
                    seed: int = 0, quantiles: Sequence[float] = (0.025, 0.975)
                    ) -> tuple[Optional[float], list[float]]:
    """
    Ratio of Kaplan-Meier medians slow / fast and its percentile-bootstrap interval.

    Each draw resamples each arm's runs with replacement; a draw whose slow median does not
    exist counts as an infinite ratio (the slow arm is censored past its budget), one whose
    fast median does not exist is dropped. Returns (the point ratio or None, the quantiles;
    ``inf`` where the interval is open).
    """
    rng = np.random.default_rng(seed)
    slow_t, slow_d = np.asarray(slow[0], float), np.asarray(slow[1], bool)
    fast_t, fast_d = np.asarray(fast[0], float), np.asarray(fast[1], bool)
    point_slow, point_fast = km_median(slow_t, slow_d), km_median(fast_t, fast_d)
    point = None
    if point_slow is not None and point_fast is not None:
        point = point_slow / point_fast
    ratios = []
    for _ in range(draws):
        i = rng.integers(len(slow_t), size=len(slow_t))
        j = rng.integers(len(fast_t), size=len(fast_t))
        top, bottom = km_median(slow_t[i], slow_d[i]), km_median(fast_t[j], fast_d[j])
        if bottom is None:
            continue
        ratios.append(float('inf') if top is None else top / bottom)
    if not ratios:
        return point, [float('inf')] * len(quantiles)
    values = np.sort(np.asarray(ratios))
    # Quantiles by rank, so that an infinite tail stays infinite (np.quantile would give nan).
    picks = [values[min(len(values) - 1, int(np.floor(q * len(values))))] for q in quantiles]
    return point, [float(p) for p in picks]
