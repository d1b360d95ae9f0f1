"""Paired comparison of two agents on the same scenes: is a PDMS gap more than test-set noise?

Open-loop PDMS per scene is bounded and heavy-tailed (many 1.0s, some 0s), and a test split of a few
hundred scenes leaves a mean with a standard error of 2-3 points. Both agents drive the same scenes,
so the comparison is paired: the per-scene difference ``d = a - b`` and a bootstrap confidence
interval of its mean (``scipy.stats.bootstrap``, BCa, seeded). ``wins`` / ``losses`` count scenes
where ``a`` scored higher / lower.

Some statistics are not means of per-scene values: an IoU or a recall pools pixels over the
scenes (a ratio of sums). :func:`scene_bootstrap` resamples scenes and recomputes such a
statistic on each resample (a percentile interval).
"""

from __future__ import annotations

import csv
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from scipy.stats import bootstrap

from wote.core.types import ValidationError


@dataclass(frozen=True)
class PairedDifference:
    """Mean per-scene difference ``a - b`` and its ``level`` bootstrap interval."""

    a: str
    b: str
    metric: str
    mean: float
    low: float
    high: float
    level: float
    wins: int
    losses: int
    num_scenes: int

    def as_dict(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        pct = round(100 * self.level)
        return (
            f"{self.a} - {self.b}: {100 * self.mean:+.1f} {self.metric.upper()} "
            f"({pct}% CI {100 * self.low:+.1f} .. {100 * self.high:+.1f}; "
            f"{self.wins} wins, {self.losses} losses of {self.num_scenes} scenes)"
        )


def paired_difference(
    a: Mapping[str, float],
    b: Mapping[str, float],
    names: tuple[str, str] = ("a", "b"),
    metric: str = "pdms",
    level: float = 0.95,
    num_resamples: int = 10_000,
    seed: int = 0,
) -> PairedDifference:
    """Per-scene scores by token of two agents -> their paired difference (tokens in both)."""
    tokens = sorted(a.keys() & b.keys())
    if len(tokens) < 2:
        raise ValueError(f"paired_difference: {len(tokens)} common scenes, need at least 2")
    d = np.array([a[t] - b[t] for t in tokens], np.float64)  # (M,)
    if np.ptp(d) == 0:  # a constant difference: the interval is the point
        low = high = float(d[0])
    else:
        ci = bootstrap(
            (d,),
            np.mean,
            confidence_level=level,
            n_resamples=num_resamples,
            random_state=np.random.default_rng(seed),
        ).confidence_interval
        low, high = float(ci.low), float(ci.high)
    return PairedDifference(
        names[0],
        names[1],
        metric,
        float(d.mean()),
        low,
        high,
        level,
        int((d > 0).sum()),
        int((d < 0).sum()),
        len(tokens),
    )


def pooled_difference(
    pairs: Sequence[tuple[Mapping[str, float], Mapping[str, float]]],
    names: tuple[str, str] = ("a", "b"),
    **kwargs,
) -> PairedDifference:
    """The paired difference over several runs at once (e.g. training seeds or data seeds): the
    scene pairs of every ``(a, b)`` run in ``pairs`` together, tokens kept apart per run."""
    a = {f"{i}/{t}": v for i, (run, _) in enumerate(pairs) for t, v in run.items()}
    b = {f"{i}/{t}": v for i, (_, run) in enumerate(pairs) for t, v in run.items()}
    return paired_difference(a, b, names, **kwargs)


def read_scene_scores(path: str | Path, metric: str = "pdms") -> dict[str, float]:
    """``scores.csv`` of ``wote eval`` / ``wote score`` -> {token: metric} (one row a scene)."""
    path = Path(path)
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None or {"token", metric} - set(reader.fieldnames):
            raise ValidationError(f"{path}: needs the columns 'token' and {metric!r}")
        scores: dict[str, float] = {}
        for row in reader:
            if row["token"] in scores:
                raise ValidationError(f"{path}: token {row['token']!r} has several rows")
            scores[row["token"]] = float(row[metric])
    return scores


def scene_bootstrap(
    statistic: Callable[[np.ndarray], np.ndarray],
    counts: np.ndarray,
    resamples: int = 10_000,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``statistic`` of per-scene counts ``(N, ...)`` (pooled over the scenes it is given, e.g.
    a ratio of summed pixels) and its ``level`` percentile bootstrap interval over scenes:
    ``(point, low, high)``. Entries the statistic leaves NaN (a class absent) are ignored in
    the percentiles, NaN where every resample has them."""
    idx = np.random.default_rng(seed).integers(0, len(counts), (resamples, len(counts)))
    boot = np.stack([statistic(counts[i]) for i in idx])
    tail = 100 * (1 - level) / 2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN entries
        low, high = np.nanpercentile(boot, [tail, 100 - tail], axis=0)
    return statistic(counts), low, high
