"""Tuning the batched PPO the way the standard track trains it, the study page, and the
leaderboard's normalised score in ``learner_results``."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from uavrl.agents import registry

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.tasks.registry import get_task, standard_split

optuna = pytest.importorskip("optuna")


def small_sim(steps: int = 12) -> Simulator:
    cfg = preset("paper").with_overrides({"uav.battery_steps": steps, "users.n_users": 160})
    return Simulator(cfg, 0, record_trajectory=False)


def test_every_sampled_batched_ppo_point_is_one_the_agent_accepts():
    from uavrl.experiments.tune import SEARCH_SPACES, FirstTrial, search_space

    space = SEARCH_SPACES["ppo_batch"]
    checks = registry.get("ppo_batch").param_checks
    assert search_space("mappo_batch") is space  # a shipped configuration of ppo_batch
    assert "critic" not in space(FirstTrial())  # so mappo_batch's central critic stays
    for seed in range(20):
        params = space(optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=seed)).ask())
        assert set(params) <= set(checks)
        registry.make_direct("ppo_batch", small_sim(), params, 0)  # its own checks pass


def test_mappo_batch_is_tuned_with_its_central_critic_kept():
    from uavrl.experiments.tune import tuned_agent

    entry, params = tuned_agent("mappo_batch", [])
    assert "critic" not in params  # not searched, not overridden: the configuration's own
    assert registry.get(entry.name).defaults["critic"] == "central"


def test_the_standard_split_is_tuned_on_its_pool_less_the_scored_layouts():
    """paper-voice-v1 (per-layout) with --split standard: trained on the standard pool, a new
    layout every episode, scored on its last 3 layouts; no evaluation layout is seen."""
    from uavrl.experiments.tune import VALIDATION_LAYOUTS, training_target

    task = get_task("paper-voice-v1")
    split = standard_split(task)
    train = [int(k) for k in split.train_pool]
    _, _, scored, pool = training_target("paper-voice-v1", "paper", None, "standard")
    assert scored == train[-VALIDATION_LAYOUTS:] and pool == train[:-VALIDATION_LAYOUTS]
    assert not set(pool + scored) & {int(k) for k in split.eval_layouts}
    assert training_target("paper-voice-v1", "paper", None)[3] is None  # the task's split: per layout
    with pytest.raises(ConfigError, match="--split"):
        training_target(None, "paper", None, "standard")


def test_the_study_page_lists_every_trial_best_first_with_its_budget():
    from uavrl.experiments.tune import study_page

    study = optuna.create_study(direction="maximize", sampler=optuna.samplers.RandomSampler(seed=0))
    values = iter([0.2, 0.7, 0.5])

    def objective(trial):
        trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True)
        trial.report(0.1, 5)
        return next(values)

    study.optimize(objective, n_trials=3)
    budget = {
        "agent": "mappo_batch",
        "target": "paper-voice-v1",
        "kind": "the standard split of task",
        "layouts": [7, 8, 9],
        "pool": [0, 1, 2],
        "seeds": [0],
        "episodes": 10,
        "eval_episodes": 1,
        "rungs": 2,
        "startup_trials": 1,
        "sampler_seed": 0,
    }
    page = study_page(budget, study, ["uavrl tune --agent mappo_batch"], "study")
    rows = [line for line in page.splitlines() if line.startswith("| ") and "complete" in line]
    assert [row.split(" | ")[2] for row in rows] == ["0.700", "0.500", "0.200"]  # best first
    assert "validation layouts [7, 8, 9]" in page and "- `uavrl tune --agent mappo_batch`" in page
    assert "Best trial 1 (0.700)" in page


def test_normalised_scores_are_the_leaderboards_per_layout_and_seed(monkeypatch):
    """(metric - hover) / (planner - hover) per (layout, seed), by hand; its IQM and mean."""
    from uavrl.experiments import learner_results as lr

    planner = {1: 0.8, 2: 0.9}
    hover = {(1, 0): 0.4, (2, 0): 0.5, (1, 1): 0.3, (2, 1): 0.5}
    monkeypatch.setattr(lr, "reference", lambda task, layout, cache: {"planner": planner[layout]})
    monkeypatch.setattr(lr, "hover_coverage", lambda task, layout, seed: hover[(layout, seed)])

    def run(seed, values, circle):
        point = {"episodes": 5, "uav_transitions": 100, "train_seconds": 2.0, "layouts": values}
        return {"seed": seed, "curve": [point], "agent": values, "circle": circle}

    runs = [
        run(0, {"1": 0.6, "2": 0.9}, {"1": 0.7, "2": 0.7}),
        run(1, {"1": 0.3, "2": 0.6}, {"1": 0.7, "2": 0.7}),
    ]
    norm = lr.normalise(get_task("paper-voice-v1"), runs, {})
    by_hand = [(0.6 - 0.4) / 0.4, (0.9 - 0.5) / 0.4, 0.0, (0.6 - 0.5) / 0.4]  # 0.5, 1.0, 0.0, 0.25
    assert norm["final"]["mean"] == pytest.approx(np.mean(by_hand))
    assert norm["final"]["iqm"] == pytest.approx(np.mean([0.25, 0.5]))  # the middle half of 4
    assert norm["curve"][0]["mean"] == pytest.approx(np.mean(by_hand))
    circle = [(0.7 - 0.4) / 0.4, (0.7 - 0.5) / 0.4, (0.7 - 0.3) / 0.5, (0.7 - 0.5) / 0.4]
    assert norm["circle"]["mean"] == pytest.approx(np.mean(circle))
    assert not math.isnan(norm["final"]["low"])


def test_normalise_refuses_a_dynamic_task_in_one_line(tmp_path, capsys):
    from uavrl.experiments import learner_results as lr

    with pytest.raises(ConfigError, match="--normalise") as err:
        lr.main(["--task", "mobile-v1", "--normalise", "--episodes", "1", "--out", str(tmp_path / "x.json")])
    assert "\n" not in str(err.value) and not (tmp_path / "x.json").exists()


def test_learner_results_refuses_a_file_as_the_save_folder_before_training(tmp_path):
    from uavrl.experiments import learner_results as lr

    taken = tmp_path / "taken"
    taken.write_text("kept")
    with pytest.raises(ConfigError, match="--save") as err:
        lr.main(["--task", "paper-voice-v1", "--save", str(taken), "--out", str(tmp_path / "x.json")])
    assert "\n" not in str(err.value) and taken.read_text() == "kept" and not (tmp_path / "x.json").exists()


def test_placement_offsets_are_distances_from_the_areas_centres():
    """A UAV put 3 cells east and 4 north of its area's centre cell is 5 cells (100 m at 20 m
    cells) from it, less the centre's own rounding to the grid; the circle centres are within
    half a cell's diagonal of offset 0."""
    from uavrl.experiments.placement_offsets import offsets

    from uavrl.tasks.planner import circle_centres

    sim = small_sim()
    cell = sim.grid.cell_m
    centres = circle_centres(sim)
    metres, relative = offsets(sim, centres)
    assert metres.max() <= cell * np.sqrt(2) / 2 + 1e-9
    moved = centres.copy()
    moved[0, :2] += [3, 4]
    m, r = offsets(sim, moved)
    exact = np.linalg.norm(moved[0, :2] * cell - sim.deployment.area_xy_m[0])
    assert m[0] == pytest.approx(exact) and abs(m[0] - 5 * cell) <= cell * np.sqrt(2) / 2 + 1e-9
    assert r[0] == pytest.approx(exact / sim.deployment.area_radius_m[0])


def test_a_saved_policys_final_placement_is_read_after_its_greedy_episode(tmp_path):
    from uavrl.experiments.placement_offsets import final_placement, main

    sim = small_sim(steps=6)
    agent = registry.make_direct("mec_hover", sim, {}, 0)
    positions, coverage = final_placement(agent, sim)
    assert positions.shape == (sim.n_uavs, 3) and sim.done
    assert coverage == pytest.approx(sim.coverage(sim.set_positions(positions).served))
    with pytest.raises(ConfigError, match="--policy-file"):
        main(["--task", "paper-voice-v1", "--policy", "mappo_batch"])
    with pytest.raises(ConfigError, match="--policy-file"):
        main(
            ["--task", "paper-voice-v1", "--policy", "mappo_batch", "--policy-file", str(tmp_path / "no.pt")]
        )


def test_learner_results_writes_strict_json_when_one_pair_leaves_the_ci_undefined(tmp_path, monkeypatch):
    """One (layout, seed) pair has no bootstrap interval: the file says null, not the bare NaN that
    strict JSON readers refuse."""
    from uavrl.experiments import learner_results as lr

    def run_seed(task, name, params, seed, episodes, eval_every, layouts, *a, **k):
        L = layouts[0]
        point = {"episodes": 1, "uav_transitions": 10, "train_seconds": 0.1, "mean": 0.5}
        point["layouts"] = {str(L): 0.5}
        run = {"seed": seed, "trained_on": None, "curve": [point], "agent": {L: 0.5}}
        return run | {"circle": {L: 0.4}, "baseline": {L: 0.4}}

    monkeypatch.setattr(lr, "run_seed", run_seed)
    out = tmp_path / "r.json"
    argv = ["--task", "paper-voice-v1", "--seeds", "0", "--layouts", "1", "--episodes", "1"]
    lr.main([*argv, "--out", str(out)])

    def refuse(name):
        raise AssertionError(f"non-strict JSON constant {name}")

    record = json.loads(out.read_text(), parse_constant=refuse)
    assert record["runs"][0]["agent"] == {str(record["layouts"][0]): 0.5}
    assert "null" in out.read_text() and "NaN" not in out.read_text()  # the interval, undefined
