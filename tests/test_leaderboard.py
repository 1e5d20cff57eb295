"""The leaderboard: normalised scores, summaries, the marl-eval export, one tiny end-to-end run."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments import leaderboard
from uavrl.experiments.board import export, references, runs, scores
from uavrl.experiments.sensitivity import READINGS, reading_task

from uavrl.tasks.registry import get_task


def test_normalised_score_is_zero_at_hover_one_at_the_planner():
    assert scores.normalised(0.7, 0.7, 0.9) == 0.0
    assert scores.normalised(0.9, 0.7, 0.9) == 1.0
    assert scores.normalised(0.8, 0.7, 0.9) == pytest.approx(0.5)
    assert math.isnan(scores.normalised(0.8, 0.9, 0.9))


def test_summary_reports_iqm_gap_and_improvement():
    rows = lambda scores: [  # noqa: E731
        {"score": s, "coverage": 0.5 + 0.1 * s, "planner": 0.6} for s in scores
    ]
    out = scores.summarize_task({"mec_hover": rows([0.2, 0.3, 0.4, 0.5]), "x": rows([0.6, 0.7, 0.8, 1.2])})
    x = out["x"]
    assert x["iqm"] == pytest.approx(0.75)  # the middle two of four
    assert x["low"] <= x["iqm"] <= x["high"]
    assert x["optimality_gap"] == pytest.approx((0.4 + 0.3 + 0.2 + 0.0) / 4)
    assert x["poi"] == 1.0  # every x run beats every baseline run
    assert math.isnan(out["mec_hover"]["poi"])


def test_the_stated_command_names_every_option_that_shaped_the_page():
    specs = [get_task("paper-v1"), get_task("urban-voice")]
    cmd = export.page_command(
        specs,
        ["ppo", "mec_hover"],
        3,
        True,
        {"ppo": 100, "dqn": 7},
        ["paper"],
        budget_steps=[1000, 10000],
        agent_params={"ppo": {"learning_rate": 0.001}},
        docs=True,
    )
    assert cmd == (
        "uavrl leaderboard --tasks paper-v1,urban-voice-v1 --agents ppo,mec_hover --layouts 3 "
        "--budget-steps 1000,10000 --agent-episodes dqn=7 --agent-episodes ppo=100 "
        "--agent-param=ppo.learning_rate=0.001 --sensitivity-tasks paper --docs"
    )
    assert export.page_command(specs[:1], ["ppo"], None, False).endswith("--no-sensitivity")
    # --resume, --jobs and the launcher change nothing on the page and are not in its command
    assert "--resume" not in cmd and "--jobs" not in cmd


def test_tuned_agents_are_paired_with_their_untuned_agent_by_layout_and_seed():
    """Pairs by (layout, seed), not by position in the list; runs without a partner are left out."""
    row = lambda layout, seed, score: {"layout": layout, "seed": seed, "score": score}  # noqa: E731
    results = {
        "ppo": [row(1, 0, 0.1), row(2, 0, 0.5), row(3, 0, 0.2), row(9, 0, 0.0)],
        "ppo_tuned": [row(3, 0, 0.6), row(1, 0, 0.05), row(2, 0, 0.3)],  # another order
        "mec_hover": [row(1, 0, 0.9)],
    }
    pairs = scores.tuned_pairs(results)
    assert set(pairs) == {"ppo_tuned"}  # mec_hover and ppo are tuned from nothing
    p = pairs["ppo_tuned"]
    assert p["untuned"] == "ppo" and p["n"] == 3 and p["wins"] == 1  # layout 3 (by position: 2)
    assert p["mean"] == pytest.approx(((0.05 - 0.1) + (0.3 - 0.5) + (0.6 - 0.2)) / 3)
    assert p["low"] <= p["mean"] <= p["high"]
    assert scores.tuned_pairs({"ppo_tuned": results["ppo_tuned"]}) == {}  # no untuned run
    # a seed listed twice: one pair per key, each side its runs' mean; no pair with a NaN score
    twice = scores.paired_scores([row(1, 0, 0.1), row(1, 0, 0.9)], [row(1, 0, 0.5), row(1, 0, 0.0)])
    assert twice == ([pytest.approx(0.5)], [pytest.approx(0.25)])
    nan = {"ppo": [row(1, 0, float("nan"))], "ppo_tuned": [row(1, 0, 0.3)]}
    assert scores.tuned_pairs(nan) == {}
    assert scores.untuned_of("dqn_tuned") == "dqn" and scores.untuned_of("planner") is None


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
    monkeypatch.setattr(scores, "untuned_of", lambda a: "mec_hover" if a == "random_walk" else None)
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
    assert "authoritative leaderboard" in md
    from uavrl.experiments.board.page import _measured, measured_headroom

    assert f"| {_measured(measured_headroom().get(tid))} |" in md  # uavrl headroom's verdict, or none
    track = (docs / "leaderboard" / "paper.md").read_text()  # one page per track, and the HTML page
    assert track.startswith("# Leaderboard: the paper track") and tid in track
    assert 'data-track="paper"' in (docs / "leaderboard.html").read_text()
    # the page names the command that gives it, and that command asks for this very run
    import shlex

    from uavrl.experiments.cli import build_parser

    stated = md.split("Generated by `", 1)[1].split("`", 1)[0]
    args = build_parser().parse_args(shlex.split(stated)[1:])
    assert args.tasks == [tid] and args.agents == ["mec_hover", "random_walk"]
    assert args.layouts == 1 and args.no_sensitivity and not args.resume and args.agent_episodes == []
    pair = result["summaries"][tid]["random_walk"]["iqm"] - s["mec_hover"]["iqm"]  # one run each
    assert "## Tuned against untuned" in md
    assert f"| `{tid}` | random_walk | mec_hover | {pair:.2f} | {int(pair > 0)} of 1 |" in md

    def refuse(name: str) -> None:  # what a strict JSON parser does with NaN and Infinity
        raise ValueError(f"not JSON: {name}")

    for name in ("scores.json", "marl_eval.json"):  # strict JSON: undefined numbers are null
        json.loads((docs / "leaderboard" / name).read_text(), parse_constant=refuse)
    stored_scores = json.loads((docs / "leaderboard" / "scores.json").read_text())
    assert stored_scores["summaries"][tid]["mec_hover"]["poi"] is None  # P(mec_hover > itself): undefined
    stored = stored_scores["tuned_vs_untuned"]
    assert stored[tid]["random_walk"]["mean"] == pytest.approx(pair)
    data = json.loads((docs / "leaderboard" / "marl_eval.json").read_text())
    run = data["uavrl"][tid]["mec_hover"]["run_1"]
    assert list(run) == ["step_1", "absolute_metrics"]
    assert isinstance(run["step_1"]["step_count"], int) and len(run["absolute_metrics"]["coverage"]) == 10
    # every run's manifest records the task and its hash
    metas = [json.loads(p.read_text()) for p in (tmp_path / "runs").rglob("manifest.json")]
    assert len(metas) == 2 and all(m["task"]["hash"] == get_task("paper-1level").spec_hash() for m in metas)
    # the planner's cache is reused: a second run plans nothing
    cache = references.load_references(docs)
    assert len(cache) == 1 and np.isfinite(next(iter(cache.values()))["planner"])


def _tiny_dynamic_task(small_urban):
    from uavrl.tasks.registry import TaskSpec

    small = {
        **small_urban.overrides,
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


def test_dynamic_tasks_references_are_rolled_out_in_their_world(small_urban, tmp_path, monkeypatch):
    from uavrl.experiments.runner import eval_seed

    from uavrl.tasks import registry as tasks
    from uavrl.tasks import replan
    from uavrl.world.grid import HOVER

    task = _tiny_dynamic_task(small_urban)
    assert references.is_dynamic(task) and not references.is_dynamic(get_task("paper"))
    layout = task.eval_layouts[0]
    cache: dict = {}
    ref = references.reference(task, layout, cache, restarts=0)
    dyn = references.dynamic_reference(task, layout, 0, ref, cache)
    # each value is the episode played by hand on a fresh simulator of the same layout and seed
    sim = references.single_layout_sim(task, layout, 0)
    sim.reset(seed=eval_seed(0))
    while not sim.done:
        sim.step(np.full(sim.n_uavs, HOVER))
    assert dyn["hover"] == sim.stats.coverage
    for name, kw in (("planner", {}), ("planner_static", {"replan": False, "hold": "hover"})):
        policy = replan.ReplanningPlanner(sim, initial=np.asarray(ref["positions"]), **kw)
        assert dyn[name] == replan.rollout(policy, sim, eval_seed(0)).stats.coverage
    assert dyn["replans"][0] >= 1  # the aftershock at least
    assert references.dynamic_reference(task, layout, 0, ref, cache) is dyn  # cached
    # the page: score 1 is the held reference (the best shipped non-learning policy on the layout),
    # the re-planner and the static plan beside it, no interference-free bound
    monkeypatch.setitem(tasks._TASKS, task.id, task)
    docs = tmp_path / "docs"
    result = leaderboard.run_leaderboard(
        tasks=[task.id], agents=["mec_hover"], out=tmp_path / "runs", docs=docs, layouts=1, sensitivity=False
    )
    s = result["summaries"][task.id]
    assert s["planner"]["iqm"] <= 1.0 and "planner_static" in s and "bound" not in s
    from uavrl.experiments.board.held_reference import layout_values

    values = layout_values(task, layout, 0, references.load_references(docs))
    (agent_row,) = result["results"][task.id]["mec_hover"]
    assert agent_row["planner"] == max(values.values())  # the normaliser: the best of them
    assert agent_row["coverage"] <= agent_row["planner"] + 1e-12
    row = result["results"][task.id]["planner_static"][0]
    assert (
        row["coverage"]
        == references.load_references(docs)[references.dynamic_reference_key(task, layout, 0)][
            "planner_static"
        ]
    )
    assert "planner_static" in (docs / "leaderboard.md").read_text()


def test_a_per_episode_run_trains_on_the_pool_and_is_scored_on_every_layout(tmp_path):
    task = get_task("generalize")
    (spec,) = runs.cell_runs(task, "random_walk", task.eval_layouts[:2], "episodes", (1,))
    assert spec.layout is None and spec.eval_layouts == tuple(task.eval_layouts[:2])
    result = runs.execute(spec, tmp_path)
    assert set(result["n_uavs"]) == {str(L) for L in task.eval_layouts[:2]}
    assert result["train_layouts_seen"] and not set(result["train_layouts_seen"]) & set(task.eval_layouts)
    point = result["points"][0]
    assert point["episodes"] == 1 and point["joint_steps"] >= 1
    assert all(len(v) == task.eval_episodes for v in point["layouts"].values())


def test_a_step_budget_counts_uav_transitions_and_joint_steps(tmp_path):
    """A learner trained to budget points in UAV transitions: every point reached, and the
    transitions are the joint steps times the UAVs (a fixed number on one layout)."""
    task = get_task("paper-1level")
    (spec,) = runs.cell_runs(task, "tabular_coarse", task.eval_layouts[:1], "uav_steps", (500, 3000))
    result = runs.execute(spec, tmp_path)
    n = result["n_uavs"][str(task.eval_layouts[0])]
    battery = task.config().uav.battery_steps
    for point, budget in zip(result["points"], (500, 3000)):
        assert point["uav_steps"] >= budget and point["uav_steps"] == n * point["joint_steps"]
        assert point["uav_steps"] - budget < n * battery  # stopped within one episode of the point
    assert result["absolute"]["point"] in (0, 1)
    assert len(next(iter(result["absolute"]["layouts"].values()))) == 10 * task.eval_episodes


def test_an_unknown_sensitivity_task_is_refused_before_anything_runs(tmp_path):
    from uavrl.core.errors import ConfigError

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
    from uavrl.experiments.board.page import tuning_budgets

    text = tuning_budgets(["ppo", "ppo_tuned", "dqn_tuned", "tabular", "ppo_tuned_generalize"])
    assert "scored on validation layouts [48, 54, 56]" in text  # a first sentence over two lines
    assert "`ppo_tuned`" in text and "`dqn_tuned`" in text and "Budget per trial" in text
    assert "Trials: 30" in text  # dqn_tuned's study, as its shipped file says
    assert "`ppo`" not in text and tuning_budgets(["ppo", "tabular"]) == ""
    warm = tuning_budgets(["ppo_from_centres"])  # built on ppo_tuned: that study, named as such
    assert "`ppo_from_centres` (on task 'paper'" in warm and "the parameters of `ppo_tuned`" in warm
    assert "Trials: 7" in warm


def test_agents_tuned_for_one_task_are_not_in_the_default_agents():
    from uavrl.experiments.leaderboard import _default_agents

    agents = _default_agents()
    assert "ppo_tuned" in agents and "mec_hover" in agents
    assert "ppo_tuned_generalize" not in agents and "ppo_tuned_disaster" not in agents
    assert "ppo_from_centres" in agents and "ppo_from_centres_generalize" not in agents
    assert "ppo_from_centres_voice" not in agents


def test_strict_json_writes_undefined_numbers_as_null_at_any_depth():
    import numpy as np

    from uavrl.core.io import finite_or_none, strict_json

    value = {
        "a": float("nan"),
        "b": [1.0, float("inf"), (2, -float("inf"))],
        "c": np.float64("nan"),
        "d": "NaN",
    }
    value["e"] = np.array([0.5, np.nan])
    assert json.loads(strict_json(value)) == {
        "a": None,
        "b": [1.0, None, [2, None]],
        "c": None,
        "d": "NaN",
        "e": [0.5, None],
    }
    assert finite_or_none(3) == 3 and finite_or_none(True) is True
    assert "NaN" not in strict_json({"x": float("nan")}) and "Infinity" not in strict_json([float("inf")])


def test_the_leaderboard_without_docs_leaves_the_committed_pages_alone(tmp_path, monkeypatch):
    """``uavrl leaderboard`` with no ``--docs`` writes its page to the run directory's report/:
    in a git checkout of docs/ (a copy of the committed cache and page, and the project's
    .gitignore), `git status` stays clean; so does this checkout's (nothing is written beside the
    package), whose .gitignore covers the default run directory."""
    import shutil
    import subprocess

    from uavrl.experiments import plan_cache
    from uavrl.experiments.cli import main

    git = shutil.which("git")
    if git is None:
        pytest.skip("git is not installed")
    repo = tmp_path / "clone"
    (repo / "docs" / "leaderboard").mkdir(parents=True)
    (repo / "docs" / "leaderboard.md").write_text("# Leaderboard\n\nthe committed page\n")
    (repo / "docs" / "leaderboard" / "references.json").write_text("{}")
    env = {"GIT_AUTHOR_NAME": "t", "GIT_AUTHOR_EMAIL": "t@t", "GIT_COMMITTER_NAME": "t"}
    env["GIT_COMMITTER_EMAIL"] = "t@t"
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    for cmd in (["init", "-q"], ["add", "-A"], ["commit", "-qm", "pages"]):
        subprocess.run([git, *cmd], cwd=repo, check=True)
    root = Path(__file__).resolve().parents[1]

    def status_of(where: Path) -> str:
        done = subprocess.run([git, "status", "--porcelain"], cwd=where, capture_output=True, text=True)
        return done.stdout

    checkout = subprocess.run([git, "rev-parse"], cwd=root, capture_output=True).returncode == 0
    before = status_of(root) if checkout else ""
    ignore = root / ".gitignore"
    (repo / ".gitignore").write_text(ignore.read_text() if ignore.is_file() else "/runs/\n")
    subprocess.run([git, "add", ".gitignore"], cwd=repo, check=True)
    subprocess.run([git, "commit", "-qm", "ignore runs"], cwd=repo, check=True)
    monkeypatch.chdir(repo)
    # the clone is the repository: its (empty) committed caches are the ones read without --docs
    monkeypatch.setattr(plan_cache, "COMMITTED_DOCS", repo / "docs")
    argv = ["leaderboard", "--tasks", "paper-1level", "--agents", "mec_hover", "--layouts", "1"]
    assert main([*argv, "--no-sensitivity"]) == 0
    assert status_of(repo) == ""
    if checkout:
        assert status_of(root) == before
        default_page = "runs/leaderboard/report/leaderboard.md"
        assert subprocess.run([git, "check-ignore", "-q", default_page], cwd=root).returncode == 0
    report = repo / "runs" / "leaderboard" / "report"
    assert (report / "leaderboard.md").read_text().startswith("# Leaderboard")
    assert (report / "leaderboard" / "marl_eval.json").is_file()
    assert (repo / "runs" / "leaderboard" / "references.json").is_file()  # the run's own plan cache
    # --docs writes the committed page (and git sees it)
    assert main([*argv, "--no-sensitivity", "--resume", "--docs"]) == 0
    status = subprocess.run([git, "status", "--porcelain"], cwd=repo, capture_output=True, text=True)
    assert "docs/leaderboard.md" in status.stdout


def test_the_help_says_where_the_page_goes(capsys):
    from uavrl.experiments.cli import main

    with pytest.raises(SystemExit):
        main(["leaderboard", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "OUT/report/" in text and "without --docs nothing under docs/ is written" in text


def test_an_empty_or_unusable_out_or_docs_is_refused_before_anything_is_written(
    tmp_path, monkeypatch, capsys
):
    from uavrl.experiments.cli import main

    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    base = ["leaderboard", "--tasks", "paper-1level", "--agents", "mec_hover", "--layouts", "1"]
    for extra in (["--out", ""], ["--docs", ""], ["--out", "afile"], ["--docs", "afile/sub"]):
        try:
            status = main([*base, *extra])
        except SystemExit as exc:  # refused by the parser
            status = exc.code
        assert status == 2, extra
        assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"], extra
    assert "--docs" in capsys.readouterr().err


def test_the_measured_headroom_is_read_from_uavrl_headrooms_file_or_left_out(tmp_path):
    from uavrl.experiments.board.page import _measured, measured_headroom

    path = tmp_path / "headroom.json"
    verdict = {"planner_minus_hover": 0.3, "planner_minus_best_baseline": 0.05, "ranked": False}
    path.write_text(json.dumps({"static": [{"task": "t-v1", "verdict": {**verdict, "fails": ["x"]}}]}))
    assert _measured(measured_headroom(path)["t-v1"]) == "0.300, 0.050 (fails: x)"
    for text in ("{", "[]", '{"static": [1, {"task": "a"}]}'):
        path.write_text(text)
        assert measured_headroom(path) == {}
    assert measured_headroom(tmp_path / "absent.json") == {} and _measured(None) == "not measured"


def test_the_plan_cache_is_saved_only_after_a_reference_is_computed():
    from uavrl.experiments.leaderboard import _when_changed

    saved = []
    cache = {"a": {"planner": 0.5}}
    save = _when_changed(cache, lambda: saved.append(dict(cache)))
    save()  # read back, nothing new
    assert saved == []
    cache["b"] = {"planner": 0.7}  # computed
    save()
    save()
    assert saved == [{"a": {"planner": 0.5}, "b": {"planner": 0.7}}]
    cache["a"] = {"planner": 0.6}  # a stale entry replaced
    save()
    assert len(saved) == 2 and saved[-1]["a"] == {"planner": 0.6}
