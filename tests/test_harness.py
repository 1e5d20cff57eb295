"""The harness: specs, run directories, TensorBoard tags, statistics, summaries, launchers."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from uavrl.experiments import records
from uavrl.experiments.launch import launch
from uavrl.experiments.runner import run_one
from uavrl.experiments.spec import parse_experiment
from uavrl.experiments.stats import (
    convergence_episode,
    curve_band,
    iqm,
    iqm_ci,
    moving_average,
    paired_difference,
    poi_ci,
    probability_of_improvement,
)
from uavrl.experiments.summary import summarize

from uavrl.core.config import load_yaml
from uavrl.core.errors import ConfigError


def spec_dict(out, agents=("tabular", "random_walk"), seeds=(0, 1), episodes=6, **budget):
    return {
        "name": "t",
        "output": str(out),
        "seeds": list(seeds),
        "budget": {
            "episodes": episodes,
            "eval_episodes": 2,
            "eval_every": 3,
            "checkpoint_every": 3,
            **budget,
        },
        # 60 UEs on a 100 m grid (a tabular Q table of 13k states, not the paper grid's 1.4M): no
        # check here depends on the world's size, and each seed still plays a different world
        "scenarios": [
            {
                "name": "p",
                "overrides": {"uav.battery_steps": 20, "users.n_users": 60, "uav.grid_cell_m": 100.0},
            }
        ],
        "agents": list(agents),
    }


def read_rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


def without_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


# ----------------------------------------------------------------------------- statistics
def test_iqm_is_the_mean_of_the_middle_half():
    assert iqm([1, 2, 3, 4, 5, 6, 7, 100]) == pytest.approx((3 + 4 + 5 + 6) / 4)
    assert iqm([5.0]) == 5.0


def test_iqm_ci_brackets_the_point_and_collapses_on_constant_data():
    rng = np.random.default_rng(0)
    x = rng.normal(10, 1, 30)
    point, lo, hi = iqm_ci([x])
    assert lo < point < hi and hi - lo < 2
    assert iqm_ci([[3.0, 3.0, 3.0]]) == (3.0, 3.0, 3.0)
    p, lo, hi = iqm_ci([[1.0]])
    assert p == 1.0 and math.isnan(lo) and math.isnan(hi)


def test_stratified_bootstrap_keeps_each_task_separate():
    # two tasks on very different scales: the CI of the pooled IQM stays between them
    point, lo, hi = iqm_ci([np.full(5, 0.0) + np.arange(5) * 0.01, np.full(5, 100.0) + np.arange(5)])
    assert 0 < lo <= point <= hi < 105


def test_probability_of_improvement():
    assert probability_of_improvement([3, 4], [1, 2]) == 1.0
    assert probability_of_improvement([1, 2], [3, 4]) == 0.0
    assert probability_of_improvement([1, 2], [1, 2]) == 0.5
    p, lo, hi = poi_ci([[5, 6, 7]], [[1, 2, 3]])
    assert p == 1.0 and hi == 1.0


def test_paired_difference_cancels_the_seed_spread():
    # huge spread across seeds, a constant +0.05 edge within each seed
    base = np.array([0.1, 0.5, 0.9, 0.3, 0.7])
    d = paired_difference(base + 0.05, base)
    assert d["mean"] == pytest.approx(0.05) and d["wins"] == 5 and d["n"] == 5
    assert d["low"] == pytest.approx(0.05) and d["high"] == pytest.approx(0.05)
    noisy = paired_difference(base + np.array([0.1, -0.1, 0.05, -0.05, 0.0]), base)
    assert noisy["low"] < 0 < noisy["high"] and noisy["wins"] == 2


def test_convergence_episode_of_a_known_curve():
    curve = np.concatenate([np.linspace(-100, 0, 200), np.zeros(800)])
    conv = convergence_episode(curve, window=10)
    assert 190 <= conv <= 215
    flat = np.random.default_rng(0).normal(0, 1, 1000)
    assert math.isnan(convergence_episode(flat))


def test_moving_average_and_curve_band():
    assert moving_average([1, 2, 3, 4], 2).tolist() == [1.0, 1.5, 2.5, 3.5]
    mid, lo, hi = curve_band(np.array([[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]))
    assert (lo <= mid).all() and (mid <= hi).all()


# ----------------------------------------------------------------------------- specs
@pytest.mark.parametrize(
    "change, field",
    [
        ({"seeds": []}, "seeds"),
        ({"seeds": [0, 0]}, "seeds"),
        ({"budget": {"episodes": 0}}, "budget.episodes"),
        ({"agents": ["tabulr"]}, "agent"),
        ({"agnets": []}, "experiment.agnets"),
        ({"scenarios": [{"name": "x", "preset": "nope"}]}, "preset"),
        ({"scenarios": [{"name": "x", "overrides": {"uav.battery_steps": 0}}]}, "uav.battery_steps"),
        ({"agents": [{"name": "tabular", "params": {"gama": 0.5}}]}, "agents.tabular.gama"),
    ],
)
def test_bad_specs(tmp_path, change, field):
    data = spec_dict(tmp_path)
    data.update(change)
    with pytest.raises(ConfigError) as err:
        parse_experiment(data)
    assert err.value.field == field


# ----------------------------------------------------------------------------- runs
def test_a_run_directory_holds_everything(tmp_path):
    spec = parse_experiment(spec_dict(tmp_path, agents=["tabular"], seeds=[0])).runs()[0]
    status = run_one(spec)
    d = spec.run_dir
    assert status["status"] == "finished" and status["episodes_done"] == 6
    for name in (
        "config.yaml",
        "run_spec.json",
        "command.txt",
        "episodes.csv",
        "eval.csv",
        "run.json",
        "agent.npz",
    ):
        assert (d / name).exists(), name
    assert load_yaml(d / "config.yaml") == spec.scenario.config(spec.seed)
    rows = read_rows(d / "episodes.csv")
    assert [int(r["episode"]) for r in rows] == list(range(1, 7))
    evals = read_rows(d / "eval.csv")
    assert sorted({int(r["train_episode"]) for r in evals}) == [3, 6]
    assert (d / "checkpoint" / "commit.json").exists()


def test_an_existing_run_directory_is_never_overwritten_unless_asked(tmp_path):
    runs = parse_experiment(spec_dict(tmp_path, agents=["random_walk"], seeds=[0])).runs()
    run_one(runs[0])
    before = (runs[0].run_dir / "episodes.csv").read_bytes()
    with pytest.raises(ConfigError, match="--resume"):
        launch(runs, jobs=1, show_progress=False)
    assert (runs[0].run_dir / "episodes.csv").read_bytes() == before
    again = parse_experiment(spec_dict(tmp_path, agents=["random_walk"], seeds=[0])).runs(resume=True)
    assert run_one(again[0])["status"] == "finished"  # finished: skipped
    assert (runs[0].run_dir / "episodes.csv").read_bytes() == before


def test_tensorboard_tags_are_the_same_for_every_agent(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    agents = ["tabular", "random_walk", "mec_hover", "greedy", "dqn", "ppo"]
    spec = parse_experiment(spec_dict(tmp_path, agents=agents, seeds=[0], episodes=3, eval_every=0))
    launch(spec.runs(), jobs=1, show_progress=False)
    tags = {}
    for run in spec.runs():
        acc = EventAccumulator(str(run.run_dir / "tb"))
        acc.Reload()
        scalars = set(acc.Tags()["scalars"])
        tags[run.agent.name] = {t for t in scalars if t.startswith(("episode/", "eval/"))}
        steps = [e.step for e in acc.Scalars("episode/system_reward")]
        assert steps == [1, 2, 3]
    first = tags["tabular"]
    assert {
        "episode/system_reward",
        "episode/steps",
        "episode/coverage_final",
        "eval/coverage_final",
        "episode/uav_reward/uav0",
    } <= first
    for name, t in tags.items():
        assert t == first, name
    # SB3's own tags stay, in their own directory (DQN dumps them every 4 sub-env episodes)
    sb3 = EventAccumulator(str(spec.runs()[-2].run_dir / "tb" / "sb3"))
    sb3.Reload()
    assert sb3.Tags()["scalars"]


@pytest.fixture(scope="module")
def pool_runs(tmp_path_factory):
    """The runs of :func:`spec_dict` (tabular and random_walk, seeds 0 and 1) on the process pool
    with 2 jobs, launched once a module: what every other launcher and ``--jobs 1`` must give."""
    runs = parse_experiment(spec_dict(tmp_path_factory.mktemp("pool"))).runs()
    launch(runs, jobs=2, show_progress=False)
    return runs


@pytest.mark.xdist_group("pool-runs")  # one worker launches the pool's runs for all three
def test_results_do_not_depend_on_jobs(tmp_path, pool_runs):
    a = parse_experiment(spec_dict(tmp_path / "a", agents=["tabular"], seeds=[0, 1])).runs()
    b = [r for r in pool_runs if r.agent.name == "tabular"]
    assert [(r.agent.name, r.seed) for r in b] == [("tabular", 0), ("tabular", 1)]
    launch(a, jobs=1, show_progress=False)
    for ra, rb in zip(a, b, strict=True):
        assert without_time(read_rows(ra.run_dir / "episodes.csv")) == without_time(
            read_rows(rb.run_dir / "episodes.csv")
        )
        assert np.array_equal(np.load(ra.run_dir / "agent.npz")["q"], np.load(rb.run_dir / "agent.npz")["q"])
        # jobs 1: one evaluation worker for both runs; the pool's: each run its own
        assert without_time(read_rows(ra.run_dir / "eval.csv")) == without_time(
            read_rows(rb.run_dir / "eval.csv")
        )


@pytest.mark.ray
@pytest.mark.xdist_group("pool-runs")
def test_ray_launcher_gives_the_process_pool_results(tmp_path, pool_runs):
    pytest.importorskip("ray")
    a = pool_runs
    b = parse_experiment(spec_dict(tmp_path / "ray", agents=["tabular", "random_walk"])).runs()
    launch(b, jobs=2, launcher="ray")
    for ra, rb in zip(a, b, strict=True):
        assert without_time(read_rows(ra.run_dir / "episodes.csv")) == without_time(
            read_rows(rb.run_dir / "episodes.csv")
        )
        assert read_rows(ra.run_dir / "eval.csv") == read_rows(rb.run_dir / "eval.csv")


@pytest.mark.xdist_group("pool-runs")
def test_submitit_launcher_gives_the_process_pool_results(tmp_path, pool_runs):
    """``uavrl run --launcher submitit`` goes through submitit (here its in-process executor)."""
    pytest.importorskip("submitit")
    a = pool_runs
    b = parse_experiment(spec_dict(tmp_path / "submitit", agents=["tabular", "random_walk"])).runs()
    launch(b, jobs=2, launcher="submitit", cluster="debug")
    assert list((tmp_path / "submitit" / "submitit").iterdir())  # submitit's own job folder
    for ra, rb in zip(a, b, strict=True):
        assert without_time(read_rows(ra.run_dir / "episodes.csv")) == without_time(
            read_rows(rb.run_dir / "episodes.csv")
        )
        assert read_rows(ra.run_dir / "eval.csv") == read_rows(rb.run_dir / "eval.csv")


# ----------------------------------------------------------------------------- summaries
def fake_run(root, scenario, agent, seed, coverage, finished=True, episodes=50):
    d = root / scenario / agent / f"seed{seed}"
    d.mkdir(parents=True)
    rows = [
        {
            "episode": e,
            "env_steps": 10 * e,
            "steps": 10,
            "system_reward": -100 + 4 * min(e, 25),
            "success": 0,
            "coverage_final": coverage,
            "coverage_best": coverage,
            "tbs_rate_loss": 0.1,
            "epsilon": float("nan"),
            "wall_time_s": 0.1 * e,
        }
        for e in range(1, episodes + 1)
    ]
    records.write_csv(d / "episodes.csv", rows, records.EPISODE_COLUMNS)
    ev = [
        {
            "train_episode": episodes,
            "eval_episode": k,
            "seed": k,
            "steps": 10,
            "system_reward": -1.0,
            "success": 0,
            "coverage_final": coverage,
            "coverage_best": coverage,
            "tbs_rate_loss": 0.1,
        }
        for k in range(2)
    ]
    records.write_csv(d / "eval.csv", ev, records.EVAL_COLUMNS)
    records.write_status(
        d,
        status="finished" if finished else "running",
        scenario=scenario,
        agent=agent,
        seed=seed,
        wall_time_s=5.0,
    )


def test_summary_numbers_and_unfinished_runs(tmp_path):
    for seed, cov in enumerate([0.5, 0.6, 0.7, 0.8]):
        fake_run(tmp_path, "s", "good", seed, cov)
    for seed, cov in enumerate([0.1, 0.2, 0.3]):
        fake_run(tmp_path, "s", "bad", seed, cov)
    fake_run(tmp_path, "s", "bad", 9, 0.99, finished=False)
    out = summarize(tmp_path, plots=False)
    row = next(r for r in out["rows"] if r["agent"] == "good" and r["metric"] == "eval_coverage")
    assert row["iqm"] == pytest.approx(0.65) and row["n"] == 4
    bad = next(r for r in out["rows"] if r["agent"] == "bad" and r["metric"] == "eval_coverage")
    assert bad["iqm"] == pytest.approx(0.2) and bad["n"] == 3  # the unfinished 0.99 is left out
    assert any("seed9" in u for u in out["unfinished"])
    assert "not finished" in out["markdown"]
    poi = next(p for p in out["poi"] if p["x"] == "good" and p["y"] == "bad")
    assert poi["p"] == 1.0
    conv = next(r for r in out["rows"] if r["agent"] == "good" and r["metric"] == "conv_episodes")
    assert 25 <= conv["iqm"] <= 35
    assert (tmp_path / "summary" / "summary.md").exists()
    assert json.loads((tmp_path / "s" / "good" / "seed0" / "run.json").read_text())["status"] == "finished"
