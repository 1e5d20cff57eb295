"""The leaderboard's two-level IQM CI (`experiments.stats.iqm_ci_two_level`, `scores.layout_iqm_ci`).

Checked against values computed here independently: scipy's bootstrap of the layout values when
every seed of a layout scores the same, a closed-form two-layout case, a bootstrap written out with
loops for two tasks of unequal layouts and seeds, and the width the run bootstrap loses when all the
spread is between layouts."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats as sps
from uavrl.experiments.board import scores
from uavrl.experiments.stats import N_RESAMPLES, iqm, iqm_ci, iqm_ci_two_level


def test_equal_seeds_give_scipys_bootstrap_of_the_layout_iqm() -> None:
    # 8 layouts x 4 identical seeds: the IQM of a resample's 32 runs trims 8 from each end, i.e. 2
    # whole layouts, so it is the IQM of the 8 drawn layout values; the layouts are drawn first
    vals = np.array([0.31, 0.55, 0.42, 0.77, 0.12, 0.64, 0.48, 0.9])
    x, g = np.repeat(vals, 4), np.repeat(np.arange(8), 4)
    point, low, high = iqm_ci_two_level([x], [g], seed=2)
    ref = sps.bootstrap(
        (vals,),
        lambda v, axis: sps.trim_mean(v, 0.25, axis=axis),
        n_resamples=N_RESAMPLES,
        method="percentile",
        random_state=np.random.default_rng(2),
    ).confidence_interval
    assert (low, high) == pytest.approx((ref.low, ref.high), abs=1e-12)
    assert point == pytest.approx(sps.trim_mean(vals, 0.25), abs=1e-12)


def test_two_layouts_of_one_run_give_the_closed_form_interval() -> None:
    # the IQM of two values is their mean: a resample is a, (a+b)/2 or b (1/4, 1/2, 1/4)
    point, low, high = iqm_ci_two_level([[0.2, 0.6]], [[1, 2]])
    assert (point, low, high) == pytest.approx((0.4, 0.2, 0.6), abs=1e-12)


def test_two_tasks_of_unequal_layouts_match_a_bootstrap_written_with_loops() -> None:
    a = np.array([0.1, 0.3, 0.2, 0.8, 0.7])  # layouts 5, 5, 6, 7, 7 (seeds 2, 1, 2)
    ga = np.array([5, 5, 6, 7, 7])
    b = np.array([0.4, 0.45, 0.9, 0.95, 0.5, 0.55])  # layouts 1, 1, 2, 2, 3, 3 (2 seeds each)
    gb = np.array([1, 1, 2, 2, 3, 3])
    point, low, high = iqm_ci_two_level([a, b], [ga, gb], seed=7)

    rng = np.random.default_rng(7)
    stat = np.zeros(N_RESAMPLES)
    draws = []
    for x, g in ((a, ga), (b, gb)):
        keys = list(dict.fromkeys(g.tolist()))
        per = [x[g == k] for k in keys]
        most = max(len(p) for p in per)
        drawn = rng.integers(0, len(per), (N_RESAMPLES, len(per)))
        n = np.array([[len(per[j]) for j in row] for row in drawn])
        picks = rng.integers(0, n[..., None], (N_RESAMPLES, len(per), most))
        draws.append((per, drawn, picks))
    for i in range(N_RESAMPLES):
        runs = []
        for per, drawn, picks in draws:
            for j, layout in enumerate(drawn[i]):
                for k in range(len(per[layout])):  # as many runs as the layout has
                    runs.append(per[layout][picks[i, j, k]])
        stat[i] = sps.trim_mean(runs, 0.25)
    assert (low, high) == pytest.approx(tuple(np.percentile(stat, [2.5, 97.5])), abs=1e-12)
    assert point == pytest.approx(iqm(np.concatenate([a, b])), abs=1e-15)


def test_the_run_bootstrap_is_too_narrow_when_the_spread_is_between_layouts() -> None:
    # 12 layouts x 3 identical seeds: 36 runs but 12 independent values; the run bootstrap's CI is
    # about sqrt(3) narrower than the layouts' (closed form for a mean; checked within 30%)
    vals = np.random.default_rng(0).uniform(0.2, 0.9, 12)
    x, g = np.repeat(vals, 3), np.repeat(np.arange(12), 3)
    _, lo2, hi2 = iqm_ci_two_level([x], [g])
    _, lo1, hi1 = iqm_ci([x])
    assert (hi2 - lo2) / (hi1 - lo1) == pytest.approx(np.sqrt(3), rel=0.3)


def test_degenerate_cells_are_nan_or_a_point() -> None:
    assert np.isnan(iqm_ci_two_level([[0.5]], [[1]])[1])
    assert iqm_ci_two_level([[0.5, 0.5, 0.5]], [[1, 2, 2]]) == (0.5, 0.5, 0.5)
    assert np.isnan(iqm_ci_two_level([[np.nan]], [[1]])[0])
    with pytest.raises(ValueError, match="groups"):
        iqm_ci_two_level([[0.1, 0.2]], [[1]])


def test_the_leaderboards_cell_ci_resamples_layouts_and_keeps_the_run_ci_beside() -> None:
    rows = [
        {"layout": L, "seed": s, "score": v, "coverage": v, "planner": 1.0, "hover": 0.0}
        for L, v in zip(range(10), np.linspace(0.1, 0.9, 10))
        for s in range(3)
    ]
    got = scores.summarize_task({"mec_hover": rows})["mec_hover"]
    x = np.array([r["score"] for r in rows])
    g = [r["layout"] for r in rows]
    assert (got["iqm"], got["low"], got["high"]) == iqm_ci_two_level([x], [g])
    assert (got["low_runs"], got["high_runs"]) == iqm_ci([x])[1:]
    assert got["high"] - got["low"] > got["high_runs"] - got["low_runs"]


def test_a_normalised_studys_line_shows_the_two_level_ci_only_where_it_was_stored() -> None:
    from uavrl.experiments.learner_results import normalised_lines

    final = {"iqm": 0.6, "low": 0.55, "high": 0.65, "mean": 0.6, "n": 36}
    norm = {"final": final, "circle": {"iqm": 0.5, "mean": 0.5}, "curve": []}
    old = normalised_lines(norm)[1]
    assert old == (
        "Normalised score (0 = the UAVs hovering where deployed, 1 = the reference planner, per "
        "(layout, seed)): final IQM 0.600 [95% CI 0.550, 0.650], mean 0.600 over 36 pairs; the circle "
        "centres IQM 0.500, mean 0.500."
    )  # a study stored before the two-level CI renders as it did
    new = normalised_lines({**norm, "final": {**final, "low_two_level": 0.5, "high_two_level": 0.7}})[1]
    assert "two-level, layouts then their seeds: [0.500, 0.700]" in new


def test_normalise_stores_the_two_level_ci_of_its_pairs_grouped_by_layout(monkeypatch) -> None:
    from uavrl.experiments import learner_results as lr

    from uavrl.tasks.registry import get_task

    planner = {1: 0.8, 2: 0.9}
    hover = {(1, 0): 0.4, (2, 0): 0.5, (1, 1): 0.3, (2, 1): 0.5}
    monkeypatch.setattr(lr, "reference", lambda task, layout, cache: {"planner": planner[layout]})
    monkeypatch.setattr(lr, "hover_coverage", lambda task, layout, seed: hover[(layout, seed)])

    def run(seed, values):
        point = {"episodes": 5, "uav_transitions": 100, "train_seconds": 2.0, "layouts": values}
        return {"seed": seed, "curve": [point], "agent": values, "circle": values}

    runs = [run(0, {"1": 0.6, "2": 0.9}), run(1, {"1": 0.3, "2": 0.6})]
    final = lr.normalise(get_task("paper-voice-v1"), runs, {})["final"]
    by_hand = [0.5, 1.0, 0.0, 0.25]  # (layout 1, seed 0), (2, 0), (1, 1), (2, 1)
    _, low, high = iqm_ci_two_level([by_hand], [[1, 2, 1, 2]])
    assert (final["low_two_level"], final["high_two_level"]) == (low, high)
    assert (final["low"], final["high"]) == iqm_ci([by_hand])[1:]
