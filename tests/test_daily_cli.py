"""The daily tool: help on every argument, --version, `config`, `run`'s filters and --dry-run,
the progress lines off a terminal, the closing summary of `train`, `evaluate`'s collapsed episodes
and --render."""

from __future__ import annotations

import argparse
import io
import math

import numpy as np
import pytest
import yaml
from uavrl.experiments.cli import build_parser, main
from uavrl.experiments.progress import Progress, format_duration

import uavrl
from uavrl.core.config import field_docs

TINY = ["-o", "uav.battery_steps=12", "-o", "users.n_users=120"]


def _status(argv: list[str]) -> int:
    """main's exit status, argparse's own errors (SystemExit) included."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def test_every_argument_of_every_subcommand_has_help():
    parser = build_parser()
    missing = []
    subs = _subparsers(parser)
    assert {
        "scenario",
        "train",
        "evaluate",
        "run",
        "summarize",
        "reproduce",
        "bench",
        "agents",
        "config",
    } <= set(subs)
    for name, sub in [("uavrl", parser), *subs.items()]:
        for action in sub._actions:
            if isinstance(action, argparse._SubParsersAction):
                continue
            if not action.help or action.help == argparse.SUPPRESS:
                missing.append(f"{name} {'/'.join(action.option_strings) or action.dest}")
    assert missing == []


@pytest.mark.parametrize("command", ["summarize", "train", "evaluate", "run", "config"])
def test_help_text_has_no_doubled_percent(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, "--help"])
    assert exc.value.code == 0
    assert "%%" not in capsys.readouterr().out


def test_version(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"uavrl {uavrl.__version__}"


def test_config_lists_every_field_with_default_range_and_meaning(capsys):
    assert main(["config", "--markdown", "--preset", "urban"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| field | default | urban | allowed | meaning |"
    rows = {line.split(" | ")[0].lstrip("| "): line.split(" | ") for line in lines[2:]}
    assert set(rows) == set(field_docs())
    a = rows["channel.los_a"]
    assert a[1] == "1.0" and a[2] == "9.61" and "> 0" in a[3] and "P_LoS" in a[4]
    assert "n_uavs" in " ".join(rows)


def _experiment(tmp_path):
    spec = {
        "name": "tiny",
        "output": str(tmp_path / "exp"),
        "seeds": [0, 1, 2],
        "budget": {"episodes": 50, "eval_episodes": 1},
        "scenarios": [
            {"name": "a", "preset": "paper", "overrides": {"uav.battery_steps": 8, "users.n_users": 120}},
            {"name": "b", "preset": "urban", "overrides": {"uav.battery_steps": 8, "users.n_users": 120}},
        ],
        "agents": ["tabular", "random_walk", {"name": "mec_hover", "episodes": 3}],
    }
    path = tmp_path / "tiny.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def test_run_dry_run_lists_the_reduced_runs_and_writes_nothing(tmp_path, capsys):
    path = _experiment(tmp_path)
    argv = ["run", str(path), "--episodes", "2", "--seeds", "0,1", "--agents", "tabular,mec_hover"]
    assert main(argv + ["--scenarios", "b", "--dry-run"]) == 0
    out = capsys.readouterr().out
    assert "4 runs (1 scenarios x 2 agents x 2 seeds)" in out
    rows = [line.split() for line in out.splitlines()[2:]]
    assert [(r[0], r[1], r[2], r[3]) for r in rows] == [
        ("b", "tabular", "0", "2"),
        ("b", "tabular", "1", "2"),
        ("b", "mec_hover", "0", "2"),
        ("b", "mec_hover", "1", "2"),
    ]
    assert all(r[-1] == "(new)" for r in rows)
    assert not (tmp_path / "exp").exists()


def test_run_filters_refuse_unknown_names(tmp_path, capsys):
    path = _experiment(tmp_path)
    assert main(["run", str(path), "--agents", "tabluar", "--dry-run"]) == 2
    err = capsys.readouterr().err
    assert "--agents" in err and "tabluar" in err and "tabular, random_walk, mec_hover" in err
    assert _status(["run", str(path), "--scenarios", "c", "--dry-run"]) == 2
    assert _status(["run", str(path), "--seeds", "0,0", "--dry-run"]) == 2
    assert _status(["run", str(path), "--episodes", "0", "--dry-run"]) == 2


def test_run_with_episodes_and_seeds_runs_only_those(tmp_path, capsys):
    path = _experiment(tmp_path)
    argv = ["run", str(path), "--episodes", "3", "--seeds", "1", "--agents", "random_walk", "--no-summary"]
    assert main(argv + ["--scenarios", "a"]) == 0
    runs = sorted(p.relative_to(tmp_path / "exp") for p in (tmp_path / "exp").glob("*/*/seed*"))
    assert [str(p) for p in runs] == ["a/random_walk/seed1"]
    rows = (tmp_path / "exp" / "a" / "random_walk" / "seed1" / "episodes.csv").read_text().splitlines()
    assert len(rows) == 1 + 3


def test_run_with_two_jobs_counts_every_finished_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("UAVRL_PROGRESS_EVERY_S", "0")
    path = _experiment(tmp_path)
    argv = ["run", str(path), "--episodes", "2", "--seeds", "0,1,2", "--agents", "random_walk"]
    assert main(argv + ["--scenarios", "a", "--jobs", "2", "--no-summary"]) == 0
    err = capsys.readouterr().err
    counts = [line.split(",")[0] for line in err.splitlines() if line.startswith("runs: ")]
    # one line per finished run, in order, each count once (two workers, one of them runs two)
    assert counts == [f"runs: {k}/3 run ({100 * k / 3:.0f}%)" for k in range(1, 4)]
    for seed in (0, 1, 2):
        status = (tmp_path / "exp" / "a" / "random_walk" / f"seed{seed}" / "run.json").read_text()
        assert '"status": "finished"' in status


def test_progress_off_a_terminal_logs_lines_with_eta_and_numbers():
    buf = io.StringIO()
    bar = Progress(4, "x/tabular/seed0", unit="ep", stream=buf, tty=False, every_s=0)
    for k in range(4):
        bar.update(1, coverage=0.25 * k, reward=-100.0 * k)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert len(lines) == 4  # one per update with every_s = 0; close adds nothing already said
    assert lines[0].startswith("x/tabular/seed0: 1/4 ep (25%)") and "ETA" in lines[0]
    assert lines[-1].startswith("x/tabular/seed0: 4/4 ep (100%)") and "ETA" not in lines[-1]
    assert "coverage 0.750" in lines[-1] and "reward -300" in lines[-1]
    assert [format_duration(s) for s in (5, 65, 3725)] == ["5s", "1m05s", "1h02m"]


def test_train_logs_every_episode_off_a_terminal_and_ends_with_a_summary(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("UAVRL_PROGRESS_EVERY_S", "0")
    run = tmp_path / "tab"
    argv = ["train", "--agent", "tabular", "--episodes", "6", "--eval-episodes", "3", "--out", str(run)]
    assert main(argv + TINY) == 0
    captured = capsys.readouterr()
    progress = [line for line in captured.err.splitlines() if "/tabular/seed0:" in line]
    assert [line.split(":")[1].split()[0] for line in progress] == [f"{k}/6" for k in range(1, 7)]
    assert "coverage (mean of last 50)" in progress[-1]
    out = captured.out
    assert "training final coverage: first 1 episodes" in out
    assert "evaluation after 6 training episodes" in out
    assert "hover at the start" in out and "enclosing-circle centres (mec_hover)" in out


def test_train_summary_shows_the_planner_computed_then_cached_or_skipped(tmp_path, capsys, monkeypatch):
    from uavrl.core.config import preset
    from uavrl.engine.simulator import Simulator
    from uavrl.tasks import planner
    from uavrl.world.scenario import make_scenario

    monkeypatch.setenv("UAVRL_CACHE_DIR", str(tmp_path / "cache"))
    run = tmp_path / "mec"
    argv = ["train", "--agent", "mec_hover", "--episodes", "1", "--eval-episodes", "1", "--out", str(run)]
    small = ["-o", "uav.battery_steps=12", "-o", "users.n_users=120"]
    assert main(argv + small) == 0
    first = capsys.readouterr().out
    line = next(x for x in first.splitlines() if "reference planner (offline search)" in x)
    # the planner run independently on the same layout (scenario seed 0, the same overrides)
    cfg = preset("paper").with_overrides({"uav.battery_steps": 12, "users.n_users": 120})
    sim = Simulator(scenario=make_scenario(cfg, 0), record_trajectory=False)
    expected = planner.plan(sim, restarts=3).coverage
    assert float(line.split()[4]) == pytest.approx(expected, abs=5e-4)
    assert "computed in" in line and "cached in" in line
    assert (tmp_path / "cache" / "references.json").is_file()
    assert "interference-free upper bound" in first
    # a second run of the same config and layout reads the plan back
    assert main(argv + small + ["--overwrite"]) == 0
    second = capsys.readouterr().out
    line2 = next(x for x in second.splitlines() if "reference planner (offline search)" in x)
    assert "cached (" in line2 and line2.split()[4] == line.split()[4]
    # another layout is another plan
    assert main(argv + small + ["--overwrite", "--scenario-seed", "1"]) == 0
    assert "computed in" in capsys.readouterr().out
    assert main(argv + small + ["--overwrite", "--no-planner"]) == 0
    skipped = capsys.readouterr().out
    assert "skipped (--no-planner)" in skipped and "interference-free" not in skipped


def test_train_progress_is_labelled_by_the_preset_or_task(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("UAVRL_PROGRESS_EVERY_S", "0")
    base = ["train", "--agent", "random_walk", "--episodes", "1", "--eval-episodes", "0", "--no-summary"]
    assert main(base + ["--preset", "urban", "--out", str(tmp_path / "u")] + TINY) == 0
    assert "urban-with-overrides/random_walk/seed0: 1/1" in capsys.readouterr().err
    assert main(base + ["--task", "paper", "--out", str(tmp_path / "t")]) == 0
    assert "paper-v1/random_walk/seed0: 1/1" in capsys.readouterr().err


def test_evaluate_on_a_tasks_held_out_layouts_beside_the_yardsticks(tmp_path, capsys):
    from pathlib import Path

    from uavrl.experiments.board import references

    from uavrl.tasks.registry import get_task

    run = tmp_path / "walk"
    argv = ["train", "--task", "paper", "--agent", "random_walk", "--episodes", "1", "--eval-episodes", "1"]
    assert main(argv + ["--out", str(run), "--no-summary"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--task", "paper-v1", "--layouts", "2"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("task paper-v1 (coverage_final): 2 of 2 held-out evaluation layouts")
    task = get_task("paper")
    cache = references.load_references(Path("docs"))
    for line, layout in zip(out[2:4], (1000, 1001)):
        cells = line.split()
        assert int(cells[0]) == layout
        agent, hover, planner, score = float(cells[1]), float(cells[2]), float(cells[4]), float(cells[5])
        # hover: the UAVs held at the run's seed-0 start on that layout, counted here directly
        sim = references.single_layout_sim(task, layout, 0)
        served = sim.set_positions(sim.fixed_start).served
        assert hover == pytest.approx(sim.coverage(served), abs=5e-4)
        if references.reference_key(task, layout) in cache:
            assert planner == pytest.approx(
                cache[references.reference_key(task, layout)]["planner"], abs=5e-4
            )
        assert score == pytest.approx((agent - hover) / (planner - hover), abs=0.01)
    assert out[4].startswith("IQM [95% CI] over the 2 layouts:")
    assert "this agent (random_walk)" in out[5] and "normalised score" in out[-2]
    assert out[-1].startswith("planner references: ")
    assert main(["evaluate", str(run), "--task", "paper", "--layouts", "1", "--no-planner"]) == 0
    skipped = capsys.readouterr().out
    assert "skipped (--no-planner)" in skipped and "reference planner" not in skipped


def test_evaluate_on_a_task_refuses_an_unknown_task_another_config_or_a_layout_bound_agent(tmp_path, capsys):
    walk, tab = tmp_path / "walk", tmp_path / "tab"
    base = ["train", "--episodes", "1", "--eval-episodes", "0", "--no-summary"]
    assert main(base + ["--agent", "random_walk", "--out", str(walk)] + TINY) == 0
    assert main(base + ["--agent", "tabular", "--task", "paper", "--out", str(tab)]) == 0
    capsys.readouterr()
    for argv, words in (
        (["evaluate", str(walk), "--task", "papr"], ["--task", "papr", "did you mean 'paper'"]),
        (["evaluate", str(walk), "--task", "paper"], ["--task paper-v1: uav.battery_steps", "12", "300"]),
        (["evaluate", str(tab), "--task", "paper"], ["--task", "tabular", "uavrl leaderboard"]),
        (["evaluate", str(tab), "--task", "paper", "--layouts", "13"], ["--layouts", "13", "1 to 12"]),
        (["evaluate", str(walk), "--layouts", "2"], ["--layouts", "only with --task"]),
    ):
        assert _status(argv) == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
        assert all(w in err for w in words), (argv, err)


def test_evaluation_table_never_prints_two_lines_that_look_the_same():
    from uavrl.experiments.outcome import evaluation_lines

    def row(k, reward=-1008.61, loss=0.1781):
        cells = {"eval_episode": k, "steps": 300, "system_reward": reward, "success": 0}
        return cells | {"coverage_final": 0.59, "coverage_best": 0.6, "tbs_rate_loss": loss}

    same = evaluation_lines([row(k) for k in range(3)])
    assert len(same) == 3 and same[1].split()[:2] == ["0-2", "3"] and "the same episode" in same[-1]
    # differing only below the printed precision: one line, and said so (not "the same episode")
    close = evaluation_lines([row(0), row(1, loss=0.17812), row(2, loss=0.17809)])
    assert len(close) == 3 and "differ only below the precision shown" in close[-1]
    # the same coverage, another reward: two lines, no empty "(95% CI)"
    two = evaluation_lines([row(0), row(1, reward=-900.0)])
    assert len(two) == 4 and two[-1] == "final coverage 0.590 in every one of the 2 evaluation episodes"


def test_evaluate_collapses_identical_episodes_and_renders(tmp_path, capsys):
    run = tmp_path / "mec"
    argv = ["train", "--agent", "mec_hover", "--episodes", "1", "--eval-episodes", "1", "--out", str(run)]
    assert main(argv + TINY + ["--no-summary"]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "4", "--render", "--fps", "5"]) == 0
    out = capsys.readouterr().out
    table = out.splitlines()
    assert table[1].split()[:2] == ["0-3", "4"]  # four identical episodes on one line
    assert "all 4 evaluation episodes are the same episode" in out
    png, gif = run / "render" / "eval0.png", run / "render" / "eval0.gif"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from PIL import Image

    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == 13  # the start and 12 steps
    assert main(["evaluate", str(run), "--episodes", "1", "--render"]) == 2  # files exist now
    assert "--overwrite" in capsys.readouterr().err


def test_scenario_prints_each_presets_channel_and_reach(capsys):
    texts = {}
    for name in ("paper", "urban"):
        assert main(["scenario", "--preset", name]) == 0
        texts[name] = capsys.readouterr().out
    assert texts["paper"] != texts["urban"]
    assert "a = 9.61, b = 0.16" in texts["urban"] and "eta_NLoS = 20 dB" in texts["urban"]
    assert "a = 1, b = 1" in texts["paper"]
    # the geometric reach at 100 m: sqrt(1200^2 - 98.5^2) = 1195.95 m
    assert any(line.split()[:2] == ["100", "1196"] for line in texts["paper"].splitlines())
    assert "C7" in texts["paper"]


def test_map_shows_every_circle_whole(paper_sim):
    import matplotlib.pyplot as plt

    from uavrl.viz.render import draw_map

    fig, ax = plt.subplots()
    draw_map(ax, paper_sim.deployment)
    x0, x1 = ax.get_xlim()
    y0, y1 = ax.get_ylim()
    sc = paper_sim.scenario
    circles = list(paper_sim.deployment.circles) + [(x, y, sc.config.tbs.coverage_m) for x, y in sc.tbs_xy_m]
    for x, y, r in circles:
        assert x0 <= x - r and x + r <= x1 and y0 <= y - r and y + r <= y1
    labels = [t.get_text() for t in ax.texts if t.get_text().startswith("C")]
    assert len(labels) == len(paper_sim.deployment.circles)
    assert sum("uncoverable" in t for t in labels) == len(paper_sim.deployment.oversized)
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert any("wider than the reach" in t for t in legend) and any("zigzag sweep" in t for t in legend)
    plt.close(fig)


def test_rate_limited_reach_matches_free_space_by_hand():
    """With no excess loss the A2G loss is free space: the distance where a lone UE just gets
    rate_th solves B log2(1 + P_t (c / 4 pi f d)^2 / N) = rate_th for d."""
    from uavrl.core.config import preset
    from uavrl.world.reach import uav_reach

    cfg = preset("paper").with_overrides(
        {"channel.eta_los_db": 0.0, "channel.eta_nlos_db": 0.0, "channel.rate_threshold_bps": 4.0e6}
    )
    ch = cfg.channel
    noise_w = 10 ** ((ch.noise_psd_dbm_per_hz + 10 * math.log10(ch.bandwidth_hz) - 30) / 10)
    snr = 2 ** (ch.rate_threshold_bps / ch.bandwidth_hz) - 1
    lam = 299_792_458.0 / ch.carrier_frequency_hz
    d = lam / (4 * math.pi) * math.sqrt(cfg.uav.tx_power_w / (snr * noise_w))
    dz = 100.0 - cfg.users.height_m
    horizontal = math.sqrt(d * d - dz * dz)
    r = uav_reach(cfg, 100.0)
    assert r.rate_limited_m == pytest.approx(horizontal, abs=1.0)
    assert r.geometric_m == pytest.approx(math.sqrt(1200.0**2 - dz**2))
    assert r.reach_m == min(r.geometric_m, r.rate_limited_m)


@pytest.mark.parametrize("n", [3, 8, 13, 30])
def test_n_uavs_gives_exactly_that_many_clusters(n):
    from uavrl.core.config import preset
    from uavrl.engine.simulator import Simulator

    sim = Simulator(preset("paper").with_overrides({"clustering.n_uavs": n}), 0, record_trajectory=False)
    dep = sim.deployment
    assert sim.n_uavs == n and len(dep.circles) == n
    assert sorted(np.unique(dep.target_group)) == list(range(n))  # every cluster has UEs
    assert dep.m_total.sum() == dep.n_targets


def test_n_uavs_more_than_the_discovered_ues_is_refused(capsys):
    assert main(["scenario", "-o", "clustering.n_uavs=201"]) == 2
    err = capsys.readouterr().err
    assert "clustering.n_uavs = 201" in err and "<= 200" in err


def test_device_and_threads_are_recorded_and_cuda_is_refused_without_a_gpu(tmp_path, capsys):
    import json

    import torch

    run = tmp_path / "ppo"
    argv = ["train", "--agent", "ppo", "--episodes", "1", "--eval-episodes", "1", *TINY, "--no-summary"]
    assert main(argv + ["--out", str(run), "--device", "auto", "--torch-threads", "1"]) == 0
    status = json.loads((run / "run.json").read_text())
    assert status["device"] == ("cuda" if torch.cuda.is_available() else "cpu")
    assert status["torch_threads"] == 1
    spec = json.loads((run / "run_spec.json").read_text())
    assert spec["device"] == "auto" and spec["torch_threads"] == 1
    if not torch.cuda.is_available():
        for extra in (["--device", "cuda"], ["-p", "device=cuda"]):
            out = tmp_path / f"cuda{len(extra[1])}"
            assert main(argv + ["--out", str(out), *extra]) == 2
            assert "torch.cuda.is_available() is False" in capsys.readouterr().err
            assert not out.exists()


def test_the_harness_passes_the_device_to_agents_that_declare_it():
    from uavrl.agents.devices import agent_params

    class Declares:
        defaults = {"device": "cpu", "torch_threads": 1, "lr": 0.1}

    class DoesNot:
        defaults = {"lr": 0.1}

    assert agent_params(Declares, {"lr": 0.2}, "cuda", 3) == {"lr": 0.2, "device": "cuda", "torch_threads": 3}
    assert agent_params(Declares, {"device": "cpu"}, "cuda") == {"device": "cpu"}  # the run's own wins
    assert agent_params(DoesNot, {}, "cuda", 3) == {}


def test_sb3_agents_accept_a_device_parameter(paper_sim):
    from uavrl.agents import registry

    agent = registry.make_direct("dqn", paper_sim, {"device": "auto", "learning_starts": 10}, 0)
    assert str(agent.model.device).split(":")[0] == agent.device.split(":")[0]
    with pytest.raises(uavrl.ConfigError, match="device"):
        registry.make_direct("dqn", paper_sim, {"device": "tpu"}, 0)


def test_a_finished_run_is_logged_once_not_once_by_update_and_again_by_the_pool_loop():
    buf = io.StringIO()
    bar = Progress(3, "runs", unit="run", stream=buf, tty=False, every_s=0)
    bar.update(1)  # every_s = 0: update writes the line itself ...
    bar.log(only_if_changed=True)  # ... so the pool loop's line for the same count is not written again
    bar.log()  # a heartbeat (no run finished) is always written
    bar.update(1)
    bar.log(only_if_changed=True)
    lines = buf.getvalue().splitlines()
    assert [line.split(",")[0] for line in lines] == [
        "runs: 1/3 run (33%)",
        "runs: 1/3 run (33%)",
        "runs: 2/3 run (67%)",
    ]
