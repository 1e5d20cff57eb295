"""The two-level (layouts, then seeds within each) paired bootstrap and ``learner_results --render``.

The pair bootstrap (:func:`paired_difference`) resamples (layout, seed) pairs as if independent; a
baseline with one value per layout (``planner_static``) makes the pairs of a layout correlated, and
its CI too narrow. These tests check the two-level CI against values computed here independently:
scipy's one-level bootstrap of the layout means (the same generator draws), a point, and the
closed-form width ratio sqrt(seeds) when all the spread is between layouts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps
from uavrl.experiments import learner_results
from uavrl.experiments.stats import N_RESAMPLES, paired_difference, paired_difference_two_level

from uavrl.core.errors import ConfigError

LAYOUTS, SEEDS = 12, 3


def _layout_effect(noise: float, seed: int = 1) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    effect = rng.normal(0.0, 1.0, LAYOUTS)  # one value per layout, shared by its seeds
    x = np.repeat(effect, SEEDS) + rng.normal(0.0, noise, LAYOUTS * SEEDS)
    return x, np.zeros(LAYOUTS * SEEDS), np.repeat(np.arange(LAYOUTS), SEEDS)


def test_equal_seeds_give_scipys_bootstrap_of_the_layout_means() -> None:
    x, y, g = _layout_effect(noise=0.0)
    got = paired_difference_two_level(x, y, g, seed=3)
    means = x.reshape(LAYOUTS, SEEDS).mean(axis=1)
    ref = sps.bootstrap(
        (means,), np.mean, n_resamples=N_RESAMPLES, method="percentile", random_state=np.random.default_rng(3)
    ).confidence_interval
    assert got["low"] == pytest.approx(ref.low, abs=1e-12)
    assert got["high"] == pytest.approx(ref.high, abs=1e-12)
    assert got["mean"] == pytest.approx(means.mean(), abs=1e-15)
    assert (got["n"], got["layouts"], got["wins"]) == (36, 12, int((x > 0).sum()))


def test_equal_seeds_match_a_hand_written_layout_bootstrap() -> None:
    # the per-layout bootstrap written out: the layouts drawn first from the same generator
    x, y, g = _layout_effect(noise=0.0, seed=5)
    means = x.reshape(LAYOUTS, SEEDS).mean(axis=1)
    drawn = np.random.default_rng(0).integers(0, LAYOUTS, (N_RESAMPLES, LAYOUTS))
    low, high = np.percentile(means[drawn].mean(axis=1), [2.5, 97.5])
    got = paired_difference_two_level(x, y, g)
    assert (got["low"], got["high"]) == pytest.approx((low, high), abs=1e-12)


def test_zero_spread_is_a_point() -> None:
    x = np.full(36, 0.25)
    got = paired_difference_two_level(x, np.zeros(36), np.repeat(np.arange(12), 3))
    assert got["mean"] == got["low"] == got["high"] == 0.25


def test_one_layout_has_no_interval_and_groups_must_match() -> None:
    got = paired_difference_two_level([1.0, 2.0, 3.0], [0.0, 0.0, 0.0], [7, 7, 7])
    assert got["mean"] == 2.0 and np.isnan(got["low"]) and np.isnan(got["high"])
    with pytest.raises(ValueError, match="groups"):
        paired_difference_two_level([1.0, 2.0], [0.0, 0.0], [1])


def test_pair_bootstrap_is_narrower_than_two_level_when_layouts_differ() -> None:
    # all the spread between layouts: the pair CI is sqrt(seeds) too narrow (closed form: the
    # pair mean's s.e. is sd/sqrt(L*S), the layout mean's sd/sqrt(L))
    x, y, g = _layout_effect(noise=0.01)
    pair, two = paired_difference(x, y), paired_difference_two_level(x, y, g)
    ratio = (two["high"] - two["low"]) / (pair["high"] - pair["low"])
    assert np.sqrt(SEEDS) * 0.8 < ratio < np.sqrt(SEEDS) * 1.25
    assert pair["mean"] == pytest.approx(two["mean"])


def test_independent_pairs_give_about_the_pair_width() -> None:
    # no layout effect: the two levels add only the seed resampling, the width stays that of the pairs
    rng = np.random.default_rng(2)
    x, y, g = rng.normal(0, 1, 36), np.zeros(36), np.repeat(np.arange(12), 3)
    pair, two = paired_difference(x, y), paired_difference_two_level(x, y, g)
    ratio = (two["high"] - two["low"]) / (pair["high"] - pair["low"])
    assert 0.8 < ratio < 1.6


def test_unequal_layouts_draw_only_their_own_seeds() -> None:
    # layout 0 has one pair (1.0), layout 1 two (3.0, 5.0): every resampled layout mean is one of
    # its own values' means, so the statistic lies within [1, 5] and the point is (1 + 4) / 2
    got = paired_difference_two_level([1.0, 3.0, 5.0], [0.0, 0.0, 0.0], [0, 1, 1])
    assert got["mean"] == 2.5 and 1.0 <= got["low"] <= got["high"] <= 5.0


PAGE = Path(__file__).resolve().parents[1] / "docs/learners/mobile-v1-ppo_batch_centre_dynamic"


def test_render_rewrites_the_stored_page_with_both_cis(tmp_path: Path) -> None:
    out, md = tmp_path / "r.json", tmp_path / "r.md"
    learner_results.main(["--render", str(PAGE.with_suffix(".json")), "--out", str(out), "--md", str(md)])
    stored, again = json.loads(PAGE.with_suffix(".json").read_text()), json.loads(out.read_text())
    assert again["runs"] == stored["runs"] and again["command"] == stored["command"]
    s = again["summary"]
    assert (
        s["paired_two_level"]["low"]
        < s["paired"]["low"]
        < s["paired"]["high"]
        < s["paired_two_level"]["high"]
    )
    # the two-level CI is the seed-averaged one here: planner_static has one value per layout
    assert s["paired_two_level"]["layouts"] == 12 and s["paired_two_level"]["n"] == 36
    text = [ln for ln in md.read_text().splitlines() if not ln.startswith("Re-rendered from its JSON")]
    kept = [ln for ln in PAGE.with_suffix(".md").read_text().splitlines() if not ln.startswith("Re-rendered")]
    assert text == kept  # the committed page is this command's output (its two-level lines included)


def test_render_refuses_study_options_and_a_foreign_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"nothing": 1}')
    with pytest.raises(ConfigError, match="--render"):
        learner_results.main(["--render", str(bad), "--out", str(tmp_path / "o.json")])
    with pytest.raises(ConfigError, match="--episodes"):
        learner_results.main(["--render", str(bad), "--out", str(tmp_path / "o.json"), "--episodes", "5"])
    assert not (tmp_path / "o.json").exists()
