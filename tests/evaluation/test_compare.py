"""Paired per-scene comparisons: point cases, interval behaviour, determinism, CSV errors."""

from __future__ import annotations

import numpy as np
import pytest

from wote.core.types import ValidationError
from wote.evaluation.compare import (
    paired_difference,
    pooled_difference,
    read_scene_scores,
    scene_bootstrap,
)


def scores(values) -> dict[str, float]:
    return {f"s{i:03d}": float(v) for i, v in enumerate(values)}


def test_constant_difference_is_its_own_interval():
    b = scores(np.linspace(0, 0.8, 20))
    a = {t: v + 0.1 for t, v in b.items()}
    d = paired_difference(a, b, names=("wote", "model_free"))
    assert d.mean == pytest.approx(0.1) and d.low == pytest.approx(0.1) == d.high
    assert (d.wins, d.losses, d.num_scenes, d.a, d.b) == (20, 0, 20, "wote", "model_free")


def test_interval_brackets_the_mean_and_separates_a_real_gap_from_noise():
    rng = np.random.default_rng(1)
    b = rng.uniform(0, 1, 400)
    noise = scores(b + rng.normal(0, 0.2, 400))
    shifted = scores(b + 0.1 + rng.normal(0, 0.2, 400))
    base = scores(b)
    null, gap = paired_difference(noise, base), paired_difference(shifted, base)
    assert null.low < 0 < null.high  # no shift: the interval holds 0
    assert 0.05 < gap.low < gap.mean < gap.high < 0.15  # a 0.1 shift: it does not
    assert gap.high - gap.low < 0.06  # ~ 4 standard errors of 0.2 / sqrt(400)


def test_same_seed_same_interval_and_only_common_tokens_count():
    rng = np.random.default_rng(2)
    a, b = scores(rng.uniform(0, 1, 50)), scores(rng.uniform(0, 1, 60))
    first, again = paired_difference(a, b, seed=3), paired_difference(a, b, seed=3)
    assert first == again and first.num_scenes == 50
    with pytest.raises(ValueError, match="1 common scenes"):
        paired_difference({"x": 1.0}, {"x": 0.0, "y": 1.0})


def test_describe_reads_as_percentage_points():
    d = paired_difference(scores([1.0, 0.5, 0.0]), scores([0.5, 0.5, 0.5]), names=("a", "b"))
    text = d.describe()
    assert text.startswith("a - b: +0.0 PDMS (95% CI") and "1 wins, 1 losses of 3 scenes" in text


def test_read_scene_scores_names_file_and_problem(tmp_path):
    good = tmp_path / "scores.csv"
    good.write_text("token,proposal,pdms\nt1,0,0.5\nt2,0,1.0\n")
    assert read_scene_scores(good) == {"t1": 0.5, "t2": 1.0}
    missing = tmp_path / "missing.csv"
    missing.write_text("token,nc\nt1,1.0\n")
    with pytest.raises(ValidationError, match="missing.csv.*'pdms'"):
        read_scene_scores(missing)
    twice = tmp_path / "twice.csv"
    twice.write_text("token,pdms\nt1,0.5\nt1,0.7\n")
    with pytest.raises(ValidationError, match="twice.csv.*'t1' has several rows"):
        read_scene_scores(twice)


def test_pooled_difference_keeps_the_runs_apart():
    first = (scores([1.0, 0.5]), scores([0.5, 0.5]))  # the same tokens in both runs
    second = (scores([0.0, 1.0]), scores([1.0, 1.0]))
    pooled = pooled_difference([first, second], ("a", "b"))
    assert pooled.num_scenes == 4 and pooled.mean == pytest.approx((0.5 + 0 - 1 + 0) / 4)
    assert (pooled.wins, pooled.losses) == (1, 1)


def test_scene_bootstrap_of_a_pooled_ratio():
    # per-scene (hits, pixels) of two classes; the second class is in no scene
    counts = np.array([[[1.0, 2.0], [0, 0]], [[3.0, 4.0], [0, 0]], [[0.0, 4.0], [0, 0]]])

    def ratio(c: np.ndarray) -> np.ndarray:
        sums = c.sum(axis=0)
        with np.errstate(invalid="ignore"):
            return sums[:, 0] / sums[:, 1]

    point, low, high = scene_bootstrap(ratio, counts, resamples=500, seed=1)
    assert point[0] == 0.4 and np.isnan(point[1])  # pooled 4 / 10, not the mean of ratios
    assert 0.0 <= low[0] < 0.4 < high[0] <= 0.75  # a resample of one scene gives 0 or 0.75
    assert np.isnan(low[1]) and np.isnan(high[1])
    again = scene_bootstrap(ratio, counts, resamples=500, seed=1)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(again, (point, low, high)))
