"""Statistics over seeds with rliable (Agarwal et al., 2021): interquartile mean (IQM) with 95%
stratified-bootstrap confidence intervals, probability of improvement with its interval, and
performance profiles. ``vacerl-aggregate`` reports these beside mean ± std (docs/design.md,
"Statistics").

Scores are ``[runs, tasks]`` arrays of final success rates in [0, 1]. rliable's bootstraps draw
their indices from numpy's global generator (its ``random_state`` argument does not reach them), so
every estimate here seeds that generator with ``seed`` and restores its state afterwards: the same
scores give the same intervals, and the caller's random stream is left as it was.

Examples:
    >>> import numpy as np
    >>> x, y = np.array([[0.9], [1.0], [0.8]]), np.array([[0.1], [0.2], [0.0]])
    >>> iqm_interval(x, reps=200).point
    0.9
    >>> p = improvement(x, y, reps=200)
    >>> p.point, p.verdict
    (1.0, 'better')
    >>> improvement(x[:1], y[:1], reps=200).verdict  # one seed against one: no interval to speak of
    'too few seeds'
"""

from __future__ import annotations

import logging
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator, Mapping

import numpy as np

__all__ = ["Estimate", "iqm_interval", "improvement", "performance_profiles", "DEFAULT_REPS", "MIN_SEEDS"]

#: bootstrap replications of every interval (rliable's own default is 50,000 for IQM, 2,000 for profiles)
DEFAULT_REPS = 2000


def _rliable():
    # rliable logs one INFO line per method; keep the CLI's output to its own lines
    logging.getLogger("absl").setLevel(logging.WARNING)
    # rliable hands arch a random_state, which arch 7 still takes with a FutureWarning
    warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
    from rliable import library, metrics

    return library, metrics


@contextmanager
def _seeded(seed: int) -> Iterator[None]:
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


#: the fewest seeds on each side of a probability of improvement that give it a verdict: with fewer
#: the bootstrap has next to nothing to resample, and one seed against one gives a zero-width interval
MIN_SEEDS = 3


@dataclass(frozen=True)
class Estimate:
    """A point estimate with its 95% confidence interval ``[low, high]``; ``seeds``: the fewer runs
    of the two sides it compares (``None`` for an estimate of one method)."""

    point: float
    low: float
    high: float
    seeds: int | None = None

    @property
    def verdict(self) -> str:
        """For a probability of improvement: ``"better"`` when the interval lies above 0.5,
        ``"worse"`` below it, ``"not separated"`` when it holds 0.5, and ``"too few seeds"`` when a
        side has fewer than :data:`MIN_SEEDS`."""
        if self.seeds is not None and self.seeds < MIN_SEEDS:
            return "too few seeds"
        if self.low > 0.5:
            return "better"
        if self.high < 0.5:
            return "worse"
        return "not separated"


def _check(scores: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(scores, dtype=float)
    if a.ndim != 2 or a.shape[0] < 1 or a.shape[1] < 1:
        raise ValueError(f"{name} must be a [runs, tasks] array with at least one run, got shape {a.shape}")
    return a


def iqm_interval(scores: np.ndarray, reps: int = DEFAULT_REPS, seed: int = 0) -> Estimate:
    """IQM of a ``[runs, tasks]`` score array with its stratified-bootstrap 95% interval
    (``rliable.library.get_interval_estimates`` with ``rliable.metrics.aggregate_iqm``)."""
    library, metrics = _rliable()
    a = _check(scores, "scores")
    with _seeded(seed):
        point, ci = library.get_interval_estimates({"x": a}, lambda s: np.array([metrics.aggregate_iqm(s)]), reps=reps)
    return Estimate(float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0]))


def improvement(x: np.ndarray, y: np.ndarray, reps: int = DEFAULT_REPS, seed: int = 0) -> Estimate:
    """``P(X > Y)`` averaged over tasks (``rliable.metrics.probability_of_improvement``) with its
    95% interval from independent stratified bootstraps of ``x`` and ``y`` (their run counts may
    differ; the tasks must match)."""
    library, metrics = _rliable()
    a, b = _check(x, "x"), _check(y, "y")
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"x and y must score the same tasks, got {a.shape[1]} and {b.shape[1]}")
    with _seeded(seed):
        point, ci = library.get_interval_estimates({"p": [a, b]}, metrics.probability_of_improvement, reps=reps)
    lo, hi = np.asarray(ci["p"]).reshape(2)
    return Estimate(float(point["p"]), float(lo), float(hi), seeds=min(a.shape[0], b.shape[0]))


def performance_profiles(score_dict: Mapping[str, np.ndarray], path: Path, title: str = "",
                         reps: int = DEFAULT_REPS, seed: int = 0) -> None:
    """Draws each method's performance profile (the fraction of runs whose score exceeds ``tau``,
    with 95% bands; ``rliable.library.create_performance_profile``) into a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    library, _ = _rliable()
    from rliable import plot_utils

    tau = np.linspace(0.0, 1.0, 101)
    with _seeded(seed):
        profiles, cis = library.create_performance_profile({k: _check(v, k) for k, v in score_dict.items()}, tau,
                                                           reps=reps)
    fig, ax = plt.subplots(figsize=(5.5, 3.5))
    plot_utils.plot_performance_profiles(profiles, tau, performance_profile_cis=cis, ax=ax,
                                         xlabel=r"success $\tau$", ylabel=r"fraction of runs with success $> \tau$",
                                         labelsize="medium", ticklabelsize="small")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
