"""The dynamic probe's fixed placements: the circle centres moved towards the nearest crashed TBS."""

import json

import numpy as np
import pytest
from uavrl.experiments.dynamic_probe import shifted_targets, summary_lines

from uavrl.tasks.registry import get_task, standard_split


def test_shifted_targets_moves_each_centre_towards_its_nearest_crashed_tbs_at_the_lowest_level():
    # nodes of 20 m: (10, 10) is (200, 200) m; its nearest TBS (1200, 200) m is 1000 m away in x,
    # a quarter of the way is (450, 200) m = node (22.5 -> 22 by round-half-even, 10)
    targets = np.array([[10, 10, 7], [100, 100, 3]])
    tbs = np.array([[1200.0, 200.0], [2000.0, 3000.0]])
    out = shifted_targets(targets, tbs, 20.0, 0.25)
    # the second: (2000, 2000) m, nearest (2000, 3000) m (1000 m; the other 1970 m);
    # a quarter of the way: (2000, 2250) m = node (100, 112.5 -> 112)
    assert out.tolist() == [[22, 10, 0], [100, 112, 0]]


def test_shifted_targets_at_fraction_zero_keeps_the_nodes_and_drops_to_the_lowest_level():
    targets = np.array([[5, 6, 4]])
    out = shifted_targets(targets, np.array([[0.0, 0.0]]), 20.0, 0.0)
    assert out.tolist() == [[5, 6, 0]]


def test_shifted_targets_at_fraction_one_lands_on_the_tbs_node():
    out = shifted_targets(np.array([[0, 0, 2]]), np.array([[400.0, 600.0]]), 20.0, 1.0)
    assert out.tolist() == [[20, 30, 0]]


def test_summary_lines_report_each_policys_mean_difference_and_wins_against_planner_static():
    from uavrl.tasks.registry import get_task

    rows = [
        {
            "metric": {"planner_static": 0.5, "circle": 0.6},
            "coverage": {"planner_static": [0.4], "circle": [0.2]},
            "drift": [{"shift_m": 100.0, "closed": 0.5}],
        },
        {
            "metric": {"planner_static": 0.7, "circle": 0.6},
            "coverage": {"planner_static": [0.6], "circle": [0.4]},
            "drift": [{"shift_m": 300.0, "closed": 0.1}],
        },
    ]
    record = {"layouts": [2, 3], "seed": 0, "agent": None, "params": [], "episodes": 0, "rows": rows}
    text = "\n".join(summary_lines(get_task("mobile-v1"), record, "cmd"))
    # circle: mean (0.6 + 0.6) / 2 = 0.600; minus planner_static (0.6 - 0.5 + 0.6 - 0.7) / 2 = +0.000;
    # ahead on 1 of 2; its coverage (0.2 + 0.4) / 2 = 0.300. Its CIs: two layouts' differences
    # +0.1 and -0.1, each resample's mean -0.1, 0 or +0.1 with probability 1/4, 1/2, 1/4, so both
    # 95% percentile intervals are [min, max] = [-0.1, +0.1]; planner_static's differences are all 0
    assert "| circle | 0.600 | +0.000 | [-0.100, +0.100] | [-0.100, +0.100] | 1 of 2 | 0.300 |" in text
    assert (
        "| planner_static | 0.600 | +0.000 | [+0.000, +0.000] | [+0.000, +0.000] | 0 of 2 | 0.500 |" in text
    )
    # the walk: (100 + 300) / 2 = 200 m, (0.5 + 0.1) / 2 = 0.30 closed
    assert "moved 200 m" in text and "closing 0.30" in text


def test_start_targets_at_end_follows_each_start_ue_by_index_when_targets_are_added_and_removed():
    from uavrl.experiments.dynamic_probe import start_targets_at_end

    # the start's targets are UEs 4, 9, 2; at the end UE 9 left the set (a repair) and an
    # aftershock appended UEs 7 and 1, so the end's set is 4, 2, 7, 1 at these positions
    users0 = np.array([4, 9, 2])
    users1 = np.array([4, 2, 7, 1])
    xy1 = np.array([[40.0, 0.0], [20.0, 0.0], [70.0, 0.0], [10.0, 0.0]])
    kept, xy = start_targets_at_end(users0, users1, xy1)
    assert kept.tolist() == [True, False, True]
    assert xy.tolist() == [[40.0, 0.0], [20.0, 0.0]]


def test_drift_runs_where_an_aftershock_adds_targets():
    # aftershock-v2's TBSs fail at 60 s and 240 s, so the end's target set is larger than the
    # start's (the probe indexed the end's positions with the start's mask and failed)
    from uavrl.experiments.board.references import single_layout_sim
    from uavrl.experiments.dynamic_probe import drift
    from uavrl.experiments.runner import eval_seed

    task = get_task("aftershock-v2")
    layout = standard_split(task).train_pool[0]
    sim = single_layout_sim(task, layout, 0)
    sim.reset(seed=eval_seed(0))
    n0 = len(sim.deployment.target_users)
    rows = drift(sim, eval_seed(0))
    assert len(sim.deployment.target_users) > n0  # the aftershocks added targets
    assert rows and all(np.isfinite(r["shift_m"]) and r["shift_m"] >= 0 for r in rows)
    assert all(np.isfinite(r["closed"]) for r in rows)


def test_a_paper_track_task_is_probed_on_its_held_out_training_pool(tmp_path, monkeypatch):
    """A probe is a study, not a ranking: like learner_results it takes a task of either track
    (mobile-v1 is on the paper track) and plays the first layouts of its held-out training pool."""
    from uavrl.experiments import dynamic_probe

    from uavrl.tasks.registry import held_out_split

    task = get_task("mobile-v1")
    assert task.track == "paper"
    seen = []

    def fake_probe(task, layout, seed, shifts, cache, agent, freeze):
        seen.append(layout)
        return {
            "layout": layout,
            "metric": {"planner_static": 0.5},
            "coverage": {"planner_static": [0.5] * 5},
            "drift": [],
        }

    monkeypatch.setattr(dynamic_probe, "probe_layout", fake_probe)
    out = tmp_path / "probe.json"
    assert dynamic_probe.main(["--task", "mobile-v1", "--layouts", "2", "--out", str(out)]) == 0
    assert seen == list(held_out_split(task).train_pool[:2])
    assert json.loads(out.read_text())["layouts"] == seen


@pytest.mark.parametrize("text", ["0.2,0.2", "0", "1.5", "x", "0.2,", "nan", "-0.1"])
def test_bad_shifts_are_refused_naming_the_flag_and_the_text(text):
    from uavrl.experiments.dynamic_probe import _shifts

    from uavrl.core.errors import ConfigError

    with pytest.raises(ConfigError) as err:
        _shifts(text)
    assert "--shift" in str(err.value) and repr(text)[1:-1] in str(err.value)


def test_good_shifts_are_read_in_order():
    from uavrl.experiments.dynamic_probe import _shifts

    assert _shifts("0.4,0.2,1") == [0.4, 0.2, 1.0]
