"""The leaderboard: normalised scores, summaries, the marl-eval export, one tiny end-to-end run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from uavrl.experiments import leaderboard
from uavrl.experiments.sensitivity import READINGS, reading_task

from uavrl.tasks import get_task


def test_normalised_score_is_zero_at_hover_one_at_the_planner():
    assert leaderboard.normalised(0.7, 0.7, 0.9) == 0.0
    assert leaderboard.normalised(0.9, 0.7, 0.9) == 1.0
    assert leaderboard.normalised(0.8, 0.7, 0.9) == pytest.approx(0.5)
    assert math.isnan(leaderboard.normalised(0.8, 0.9, 0.9))


def test_summary_reports_iqm_gap_and_improvement():
    rows = lambda scores: [  # noqa: E731
        {"score": s, "coverage": 0.5 + 0.1 * s, "planner": 0.6} for s in scores
    ]
    out = leaderboard.summarize_task(
        {"mec_hover": rows([0.2, 0.3, 0.4, 0.5]), "x": rows([0.6, 0.7, 0.8, 1.2])}
    )
    x = out["x"]
    assert x["iqm"] == pytest.approx(0.75)  # the middle two of four
    assert x["low"] <= x["iqm"] <= x["high"]
    assert x["optimality_gap"] == pytest.approx((0.4 + 0.3 + 0.2 + 0.0) / 4)
    assert x["poi"] == 1.0  # every x run beats every baseline run
    assert math.isnan(out["mec_hover"]["poi"])


def test_tuned_agents_are_paired_with_their_untuned_agent_by_layout_and_seed():
    """Pairs by (layout, seed), not by position in the list; runs without a partner are left out."""
    row = lambda layout, seed, score: {"layout": layout, "seed": seed, "score": score}  # noqa: E731
    results = {
        "ppo": [row(1, 0, 0.1), row(2, 0, 0.5), row(3, 0, 0.2), row(9, 0, 0.0)],
        "ppo_tuned": [row(3, 0, 0.6), row(1, 0, 0.05), row(2, 0, 0.3)],  # another order
        "mec_hover": [row(1, 0, 0.9)],
    }
    pairs = leaderboard.tuned_pairs(results)
    assert set(pairs) == {"ppo_tuned"}  # mec_hover and ppo are tuned from nothing
    p = pairs["ppo_tuned"]
    assert p["untuned"] == "ppo" and p["n"] == 3 and p["wins"] == 1  # layout 3 (by position: 2)
    assert p["mean"] == pytest.approx(((0.05 - 0.1) + (0.3 - 0.5) + (0.6 - 0.2)) / 3)
    assert p["low"] <= p["mean"] <= p["high"]
    assert leaderboard.tuned_pairs({"ppo_tuned": results["ppo_tuned"]}) == {}  # no untuned run
    # a seed listed twice: one pair per key, each side its runs' mean; no pair with a NaN score
    twice = leaderboard.paired_scores([row(1, 0, 0.1), row(1, 0, 0.9)], [row(1, 0, 0.5), row(1, 0, 0.0)])
    assert twice == ([pytest.approx(0.5)], [pytest.approx(0.25)])
    nan = {"ppo": [row(1, 0, float("nan"))], "ppo_tuned": [row(1, 0, 0.3)]}
    assert leaderboard.tuned_pairs(nan) == {}
    assert leaderboard.untuned_of("dqn_tuned") == "dqn" and leaderboard.untuned_of("planner") is None


def test_readings_change_the_task_and_skip_its_own():
    paper = get_task("paper")
    assert reading_task(paper, "P_LoS degrees") is None
    radians = reading_task(paper, "P_LoS radians")
    assert radians.config().channel.los_angle_unit == "radians"
    assert radians.spec_hash() != paper.spec_hash()
    assert reading_task(get_task("paper-1500"), "range 1500 m") is None
    assert all(reading_task(paper, r) is None or reading_task(paper, r) != paper for r in READINGS)


def test_a_tiny_leaderboard_writes_the_page_and_the_marl_eval_json(tmp_path, monkeypatch):
    docs = tmp_path / "docs"
    # read random_walk as tuned from mec_hover: the page then carries the paired table
    monkeypatch.setattr(leaderboard, "untuned_of", lambda a: "mec_hover" if a == "random_walk" else None)
    result = leaderboard.run_leaderboard(
        tasks=["paper-1level"],
        agents=["mec_hover", "random_walk"],
        out=tmp_path / "runs",
        docs=docs,
        layouts=1,
        sensitivity=False,
    )
    tid = get_task("paper-1level").id
    s = result["summaries"][tid]
    assert s["planner"]["iqm"] == 1.0
    assert s["mec_hover"]["coverage_iqm"] <= s["planner"]["coverage_iqm"]
    assert s["bound"]["coverage_iqm"] >= s["planner"]["coverage_iqm"]
    md = (docs / "leaderboard.md").read_text()
    assert tid in md and "mec_hover" in md and get_task("paper-1level").spec_hash() in md
    pair = result["summaries"][tid]["random_walk"]["iqm"] - s["mec_hover"]["iqm"]  # one run each
    assert "## Tuned against untuned" in md
    assert f"| `{tid}` | random_walk | mec_hover | {pair:.2f} | {int(pair > 0)} of 1 |" in md
    stored = json.loads((docs / "leaderboard" / "scores.json").read_text())["tuned_vs_untuned"]
    assert stored[tid]["random_walk"]["mean"] == pytest.approx(pair)
    data = json.loads((docs / "leaderboard" / "marl_eval.json").read_text())
    run = data["uavrl"][tid]["mec_hover"]["run_0"]
    assert set(run) == {"step_0", "absolute_metrics"}
    assert isinstance(run["step_0"]["step_count"], int) and len(run["absolute_metrics"]["coverage"]) >= 1
    # every run directory records the task and its hash
    status = [json.loads(p.read_text()) for p in (tmp_path / "runs").rglob("run.json")]
    assert status and all(st["task_hash"] == get_task("paper-1level").spec_hash() for st in status)
    # a finished run is recognised as the same run only for its own task and budget
    run_dir = next((tmp_path / "runs").rglob("run.json")).parent
    assert leaderboard.same_run(run_dir, get_task("paper-1level"), 1)
    assert not leaderboard.same_run(run_dir, get_task("paper"), 1)
    assert not leaderboard.same_run(run_dir, get_task("paper-1level"), 2)
    # the planner's cache is reused: a second run plans nothing
    cache = leaderboard.load_references(docs)
    assert len(cache) == 1 and np.isfinite(next(iter(cache.values()))["planner"])


def _tiny_dynamic_task():
    from uavrl.tasks import TaskSpec

    small = {
        "tbs.cell_size_m": 1200.0,
        "tbs.coverage_m": 700.0,
        "users.n_users": 60,
        "uav.coverage_m": 500.0,
        "uav.grid_cell_m": 100.0,
        "uav.altitude_max_m": 300.0,
        "channel.rate_threshold_bps": 8000.0,
        "uav.battery_steps": 40,
        "mobility.user_model": "random_waypoint",
        "users.on_grid": False,
        "world.step_duration_s": 30.0,
        "aftershock.aftershock_mode": "schedule",
        "aftershock.schedule_s": [300.0],
        "aftershock.schedule_tbs": [1],
    }
    return TaskSpec("tiny-dynamic", 1, "a small world that walks and shakes", preset="urban", overrides=small)


def test_dynamic_tasks_references_are_rolled_out_in_their_world(tmp_path, monkeypatch):
    from uavrl.experiments.runner import eval_seed

    from uavrl import replan, tasks
    from uavrl.grid import HOVER

    task = _tiny_dynamic_task()
    assert leaderboard.is_dynamic(task) and not leaderboard.is_dynamic(get_task("paper"))
    layout = task.eval_layouts[0]
    cache: dict = {}
    ref = leaderboard.reference(task, layout, cache, restarts=0)
    dyn = leaderboard.dynamic_reference(task, layout, 0, ref, cache)
    # each value is the episode played by hand on a fresh simulator of the same layout and seed
    sim = leaderboard.single_layout_sim(task, layout, 0)
    sim.reset(seed=eval_seed(0))
    while not sim.done:
        sim.step(np.full(sim.n_uavs, HOVER))
    assert dyn["hover"] == sim.stats.coverage
    for name, kw in (("planner", {}), ("planner_static", {"replan": False, "hold": "hover"})):
        policy = replan.ReplanningPlanner(sim, initial=np.asarray(ref["positions"]), **kw)
        assert dyn[name] == replan.rollout(policy, sim, eval_seed(0)).stats.coverage
    assert dyn["replans"][0] >= 1  # the aftershock at least
    assert leaderboard.dynamic_reference(task, layout, 0, ref, cache) is dyn  # cached
    # the page: re-planning planner at 1, the static plan beside it, no interference-free bound
    monkeypatch.setitem(tasks._TASKS, task.id, task)
    docs = tmp_path / "docs"
    result = leaderboard.run_leaderboard(
        tasks=[task.id], agents=["mec_hover"], out=tmp_path / "runs", docs=docs, layouts=1, sensitivity=False
    )
    s = result["summaries"][task.id]
    assert s["planner"]["iqm"] == 1.0 and "planner_static" in s and "bound" not in s
    row = result["results"][task.id]["planner_static"][0]
    assert (
        row["coverage"]
        == leaderboard.load_references(docs)[leaderboard.dynamic_reference_key(task, layout, 0)][
            "planner_static"
        ]
    )
    assert "planner_static" in (docs / "leaderboard.md").read_text()


def test_a_finished_per_episode_run_is_read_back_only_when_it_is_the_same_run(tmp_path):
    task = get_task("generalize")
    run_dir = tmp_path / task.id / "mec_hover" / "seed0"
    run_dir.mkdir(parents=True)
    meta = {
        **task.metadata(),
        "agent": "mec_hover",
        "seed": 0,
        "train_episodes": 1,
        "wall_time_s": 4.0,
        "results": {"1000": {"coverage": [0.5], "steps": [300]}, "1001": {"coverage": [0.7], "steps": [300]}},
    }
    (run_dir / "run.json").write_text(json.dumps(meta))
    got = leaderboard.finished_per_episode_run(run_dir, task, "mec_hover", 0, [1000, 1001], 1)
    assert got is not None and got[1001]["coverage"] == [0.7] and got[1000]["wall_time_s"] == 2.0
    # another agent, seed, budget, a layout it lacks, another task: trained again
    assert leaderboard.finished_per_episode_run(run_dir, task, "greedy", 0, [1000], 1) is None
    assert leaderboard.finished_per_episode_run(run_dir, task, "mec_hover", 1, [1000], 1) is None
    assert leaderboard.finished_per_episode_run(run_dir, task, "mec_hover", 0, [1000], 2) is None
    assert leaderboard.finished_per_episode_run(run_dir, task, "mec_hover", 0, [1000, 1002], 1) is None
    assert leaderboard.finished_per_episode_run(run_dir, get_task("paper"), "mec_hover", 0, [1000], 1) is None
    for broken in ("{", json.dumps({**meta, "results": {"1000": {"coverage": ["x"], "steps": []}}})):
        (run_dir / "run.json").write_text(broken)
        assert leaderboard.finished_per_episode_run(run_dir, task, "mec_hover", 0, [1000], 1) is None


def test_an_unknown_sensitivity_task_is_refused_before_anything_runs(tmp_path):
    from uavrl.errors import ConfigError

    with pytest.raises(ConfigError, match="--sensitivity-tasks = 'nosuch'"):
        leaderboard.run_leaderboard(
            tasks=["paper-1level"],
            agents=["mec_hover"],
            out=tmp_path / "runs",
            docs=tmp_path / "docs",
            layouts=1,
            sensitivity_tasks=["nosuch"],
        )
    assert not (tmp_path / "runs").exists() and not (tmp_path / "docs").exists()


def test_the_page_states_each_tuned_agents_study_budget():
    from uavrl.experiments.leaderboard import tuning_budgets

    text = tuning_budgets(["ppo", "ppo_tuned", "dqn_tuned", "tabular", "ppo_tuned_generalize"])
    assert "scored on validation layouts [48, 54, 56]" in text  # a first sentence over two lines
    assert "`ppo_tuned`" in text and "`dqn_tuned`" in text and "Budget per trial" in text
    assert "Trials: 30" in text  # dqn_tuned's study, as its shipped file says
    assert "`ppo`" not in text and tuning_budgets(["ppo", "tabular"]) == ""


def test_agents_tuned_for_one_task_are_not_in_the_default_agents():
    from uavrl.experiments.leaderboard import _default_agents

    agents = _default_agents()
    assert "ppo_tuned" in agents and "mec_hover" in agents
    assert "ppo_tuned_generalize" not in agents and "ppo_tuned_disaster" not in agents
