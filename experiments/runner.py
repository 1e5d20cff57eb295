"""One run: train an agent on a scenario for a seed, evaluate it, log everything to its directory.

A run directory holds:

- ``config.yaml`` (the resolved config), ``run_spec.json`` and ``command.txt`` (how to redo it);
- ``episodes.csv`` (one row per training episode) and ``eval.csv`` (one row per evaluation episode);
- ``tb/`` (TensorBoard events; SB3's own tags in ``tb/sb3``);
- ``checkpoint/`` (everything to resume), ``agent.*`` (the trained agent);
- ``run.json``: status (``running`` / ``finished``), episodes done, wall-clock.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import sys
import time
from typing import Any

from agents import registry
from agents.base import Agent, EpisodeRecord, run_episode
from agents.devices import agent_params, apply_torch
from experiments import records
from experiments.progress import Progress, RunningMean
from experiments.spec import RunSpec
from uavrl.config import save_yaml
from uavrl.errors import ConfigError
from uavrl.io import atomic_write_text
from uavrl.scenario import make_scenario
from uavrl.simulator import Simulator

EVAL_SEED_BASE = 1_000_000
"""Evaluation episode k of every run and agent uses seed EVAL_SEED_BASE + k: the same episodes."""


def eval_seed(k: int) -> int:
    return EVAL_SEED_BASE + k


def check_run_dir(spec: RunSpec) -> str:
    """What to do with the run's directory: ``"new"``, ``"resume"``, ``"skip"`` or ``"overwrite"``.

    Raises ConfigError when the directory holds a run and neither resume nor overwrite was asked,
    so that nothing already written is changed.
    """
    run_dir = spec.run_dir
    if not run_dir.exists() or not any(run_dir.iterdir()):
        return "new"
    if spec.overwrite:
        return "overwrite"
    if spec.resume:
        return "skip" if records.read_status(run_dir).get("status") == "finished" else "resume"
    raise ConfigError(
        "run directory",
        str(run_dir),
        "a directory that does not exist yet (pass --resume to continue it, --overwrite to replace it)",
    )


def evaluate(agent: Agent, sim: Simulator, episodes: int, train_episode: int) -> list[dict[str, Any]]:
    """Greedy evaluation episodes (seeds ``eval_seed(k)``, the same for every agent)."""
    rows = []
    t0 = time.perf_counter()
    for k in range(episodes):
        run_episode(agent, sim, seed=eval_seed(k))
        rec = EpisodeRecord.from_simulator(sim, k + 1, sim.stats.steps, t0)
        rows.append(records.eval_row(train_episode, k, eval_seed(k), rec))
    return rows


def _due(episode: int, every: int) -> bool:
    return every > 0 and episode % every == 0


def run_one(spec: RunSpec, show_progress: bool = False) -> dict[str, Any]:
    """Do one run (or resume it); returns its final status."""
    action = check_run_dir(spec)
    run_dir = spec.run_dir
    if action == "skip":
        return records.read_status(run_dir)
    # build everything first: a bad config or hyperparameter fails before anything is written
    cfg = spec.scenario.config(spec.seed)
    scenario = make_scenario(cfg, spec.scenario.scenario_seed)
    train_sim = Simulator(scenario=scenario, record_trajectory=False)
    eval_sim = Simulator(scenario=scenario, deployment=train_sim.deployment, record_trajectory=False)
    torch_meta = apply_torch(spec.device, spec.torch_threads)
    params = agent_params(
        registry.get(spec.agent.name), spec.agent.params, torch_meta["device"], spec.torch_threads
    )
    agent = registry.make(spec.agent.name, train_sim, params, spec.seed)
    agent.plan(spec.episodes)
    if action == "overwrite":
        shutil.rmtree(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    save_yaml(cfg, run_dir / "config.yaml")
    atomic_write_text(run_dir / "run_spec.json", json.dumps(dataclasses.asdict(spec), indent=2, default=str))
    if not (run_dir / "command.txt").exists() or action != "resume":
        atomic_write_text(run_dir / "command.txt", " ".join(sys.argv) + "\n")

    ckpt = run_dir / "checkpoint"
    episode_rows: list[dict[str, Any]] = []
    eval_rows: list[dict[str, Any]] = []
    done = 0
    if action == "resume" and ckpt.exists() and hasattr(agent, "restore"):
        agent.restore(ckpt / "agent")
        done = int(json.loads((ckpt / "progress.json").read_text())["episodes"])
        episode_rows = records.read_csv(run_dir / records.EPISODES_FILE)[:done]
        eval_rows = [r for r in records.read_csv(run_dir / records.EVAL_FILE) if r["train_episode"] <= done]
    if hasattr(agent, "set_log_dir"):
        agent.set_log_dir(run_dir / "tb")
    tb = records.TensorBoardLog(run_dir / "tb", purge_step=done + 1 if done else None)
    records.write_status(
        run_dir,
        status="running",
        experiment=spec.experiment,
        scenario=spec.scenario.name,
        agent=spec.agent.label,
        agent_name=spec.agent.name,
        seed=spec.seed,
        episodes_planned=spec.episodes,
        episodes_done=done,
        n_uavs=train_sim.n_uavs,
        task=spec.scenario.task,
        task_hash=spec.scenario.task_hash,
        layout=spec.scenario.scenario_seed,
        **torch_meta,
    )
    t_start = time.perf_counter()
    wall_before = float(records.read_status(run_dir).get("wall_time_s", 0.0)) if done else 0.0

    bar = _progress(spec, done, show_progress)
    recent = RunningMean(50)

    def on_episode(record: EpisodeRecord) -> None:
        episode_rows.append(records.episode_row(record))
        tb.episode(record)
        means = recent.add(coverage=record.coverage_final, reward=record.system_reward)
        bar.update(1, **{f"{k} (mean of last 50)": v for k, v in means.items()})

    def save_progress(episodes: int) -> None:
        if hasattr(agent, "checkpoint"):
            agent.checkpoint(ckpt / "agent")
            atomic_write_text(ckpt / "progress.json", json.dumps({"episodes": episodes}))
        records.write_csv(run_dir / records.EPISODES_FILE, episode_rows, records.EPISODE_COLUMNS)
        records.write_csv(run_dir / records.EVAL_FILE, eval_rows, records.EVAL_COLUMNS)
        tb.flush()
        records.write_status(
            run_dir, episodes_done=episodes, wall_time_s=wall_before + time.perf_counter() - t_start
        )

    b = spec.budget
    stops = sorted(
        {spec.episodes}
        | {e for e in range(done + 1, spec.episodes) if _due(e, b.eval_every) or _due(e, b.checkpoint_every)}
    )
    for stop in stops:
        if stop <= done:
            continue
        agent.learn(stop, on_episode)
        done = len(episode_rows)
        bar.set_to(done)
        if (_due(done, b.eval_every) or done >= spec.episodes) and b.eval_episodes:
            rows = evaluate(agent, eval_sim, b.eval_episodes, done)
            eval_rows.extend(rows)
            tb.evaluation(done, rows)
        if _due(done, b.checkpoint_every) or done >= spec.episodes:
            save_progress(done)
        if done < stop:  # the agent stopped early
            break
    bar.close()
    agent.save(run_dir / f"agent{agent.file_suffix}")
    save_progress(done)
    tb.close()
    records.write_status(run_dir, status="finished", finished_at=time.time())
    return records.read_status(run_dir)


def _progress(spec: RunSpec, done: int, show: bool) -> Progress:
    """Per-episode progress: a bar on a terminal, a periodic line otherwise."""
    return Progress(
        spec.episodes,
        f"{spec.scenario.name}/{spec.agent.label}/seed{spec.seed}",
        unit="ep",
        initial=done,
        enabled=show,
    )
