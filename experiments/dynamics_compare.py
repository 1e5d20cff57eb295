"""Does learning beat the best fixed placement once the disaster moves? Paired by seed, with CIs.

For every dynamic task (:mod:`uavrl.tasks.dynamic`) and every seed (the fixed start and the
agent's seed; UE layout ``layout``), each agent plays the same greedy evaluation episodes:

- ``mec_hover``: fly to the circle centres at the best altitude and hover (a fixed placement);
- ``planner_static``: fly to the reference planner's placement of the episode's first state and
  hover (the other fixed placement; needs :mod:`uavrl.tasks.planner`);
- ``greedy``: privileged hill-climbing on each UAV's served count, every step (reactive, no learning);
- the learner (default ``ppo``, rich observation), trained ``--episodes`` episodes on the task.

Metrics per evaluation episode: ``coverage_final`` (fraction of the targets served at the last
step) and ``service_time`` (mean over the UAVs and the 300-step horizon of min(1, M_n/M_total_n),
0 after an early end: (system return + N steps) / (N horizon)). The report gives each agent's mean
and, per task, the learner minus the better fixed placement, paired by seed, with a 95% bootstrap
CI (``uavrl.experiments.stats.paired_difference``).

    uavrl dynamics-compare --seeds 3 --episodes 60 --out runs/dynamics-compare.md
"""

from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.agents.env_process import close, process_view, run_view_episode
from uavrl.experiments.stats import paired_difference

from uavrl.core.config import Config, preset
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.engine.episode import service_time as episode_service_time
from uavrl.engine.simulator import Simulator
from uavrl.tasks.dynamic import dynamic_overrides
from uavrl.world.grid import HOVER

EVAL_SEED_BASE = 1_000_000


def task_config(task: str, seed: int) -> Config:
    """The dynamic task's config with the fixed start of ``seed``."""
    return preset("paper").with_overrides({**dynamic_overrides(task), "uav.start_seed": int(seed)})


def service_time(sim: Simulator) -> float:
    """Mean over UAVs and the horizon of min(1, M_n / M_total_n), 0 after the episode ended."""
    return episode_service_time(
        sim.stats.system_return, sim.stats.steps, sim.n_uavs, sim.config.uav.battery_steps
    )


class PlacementAgent:
    """Fly to fixed nodes (one axis at a time) and hover there."""

    def __init__(self, targets: np.ndarray) -> None:
        self.targets = targets

    def act(self, sim: Simulator) -> np.ndarray:
        from uavrl.agents.baselines import towards

        return towards(sim.positions, self.targets)


def _play(sim: Simulator, policy, seed: int) -> dict[str, float]:  # noqa: ANN001
    sim.reset(seed=seed)
    while not sim.done:
        sim.step(policy(sim))
    return {"coverage_final": sim.stats.coverage, "service_time": service_time(sim), "steps": sim.stats.steps}


def evaluate_fixed(task: str, seed: int, layout: int, episodes: int) -> dict[str, list[dict[str, float]]]:
    """The non-learning agents' evaluation episodes."""
    from uavrl.agents.baselines import MECHoverAgent

    sim = Simulator(task_config(task, seed), layout, record_trajectory=False)
    out: dict[str, list[dict[str, float]]] = {}
    centres = PlacementAgent(MECHoverAgent.plan_targets(sim))
    out["mec_hover"] = [_play(sim, centres.act, EVAL_SEED_BASE + k) for k in range(episodes)]
    try:
        from uavrl.tasks import planner
    except ImportError:
        planner = None
    if planner is not None:
        sim.reset(seed=EVAL_SEED_BASE)
        placement = PlacementAgent(planner.plan(sim, restarts=1).positions)
        out["planner_static"] = [_play(sim, placement.act, EVAL_SEED_BASE + k) for k in range(episodes)]
    greedy = registry.make("greedy", sim, {}, seed)
    out["greedy"] = [
        _play(sim, lambda s: greedy.act(greedy.observe(s), s), EVAL_SEED_BASE + k) for k in range(episodes)
    ]
    out["hover"] = [
        _play(sim, lambda s: np.full(s.n_uavs, HOVER), EVAL_SEED_BASE + k) for k in range(episodes)
    ]
    return out


def evaluate_learner(
    task: str, seed: int, layout: int, agent: str, params: dict[str, Any], train_episodes: int, episodes: int
) -> tuple[list[dict[str, float]], float]:
    """Train the learner on the task, then its greedy evaluation episodes; and the training seconds."""
    world = functools.partial(Simulator, task_config(task, seed), layout, record_trajectory=False)
    learner = registry.make_barred(agent, world, params, seed)  # a learner trains on its env view
    learner.plan(train_episodes)
    t0 = time.perf_counter()
    learner.learn(train_episodes)
    spent = time.perf_counter() - t0
    # the training layout again (its deployment is planned the same way), in a child process: no
    # frame of this process below the learner's holds it (uavrl.agents.env_process)
    env = process_view(world)
    rows = []
    try:
        for k in range(episodes):
            run_view_episode(learner, env, seed=EVAL_SEED_BASE + k)
            st = env.stats
            rows.append(
                {
                    "coverage_final": st.coverage,
                    "service_time": episode_service_time(
                        st.system_return, st.steps, env.n_uavs, env.config.uav.battery_steps
                    ),
                    "steps": st.steps,
                }
            )
    finally:
        close(env)
    return rows, spent


def _mean(rows: list[dict[str, float]], key: str) -> float:
    return float(np.mean([r[key] for r in rows]))


def run(
    tasks: list[str],
    seeds: list[int],
    layout: int,
    agent: str,
    params: dict[str, Any],
    train_episodes: int,
    episodes: int,
    after_task: Any = None,
) -> dict[str, Any]:
    """Every agent on every task and seed; per-seed means of each metric.

    ``after_task(results)`` is called as each task finishes (to write the report so far).
    """
    results: dict[str, Any] = {}
    for task in tasks:
        per: dict[str, dict[str, list[float]]] = {}
        for seed in seeds:
            t0 = time.perf_counter()
            fixed = evaluate_fixed(task, seed, layout, episodes)
            learned, spent = evaluate_learner(task, seed, layout, agent, params, train_episodes, episodes)
            for name, rows in {**fixed, agent: learned}.items():
                for key in ("coverage_final", "service_time"):
                    per.setdefault(name, {}).setdefault(key, []).append(_mean(rows, key))
            print(
                f"{task} seed {seed}: "
                + ", ".join(
                    f"{k} {v['service_time'][-1]:.3f}/{v['coverage_final'][-1]:.3f}" for k, v in per.items()
                )
                + f" ({time.perf_counter() - t0:.0f} s, training {spent:.0f} s)",
                flush=True,
            )
        results[task] = per
        if after_task is not None:
            after_task(results)
    return results


def report(results: dict[str, Any], agent: str, seeds: list[int], train_episodes: int, wall_s: float) -> str:
    """The markdown report: means per agent, the learner minus the best fixed placement by seed."""
    lines = [
        "# Learning against the best fixed placement on the dynamic tasks",
        "",
        f"Written by `uavrl dynamics-compare`; {len(seeds)} seeds "
        f"(fixed start and agent seed), {agent} trained {train_episodes} episodes per seed; "
        f"wall-clock {wall_s / 60:.1f} min on "
        "a shared, loaded 2-core machine. Cells: service time / final coverage, mean over seeds.",
        "",
    ]
    for task, per in results.items():
        names = list(per)
        lines += [f"## {task}", "", "| agent | service time | final coverage |", "|---|---|---|"]
        for name in names:
            st, cov = np.mean(per[name]["service_time"]), np.mean(per[name]["coverage_final"])
            lines.append(f"| {name} | {st:.3f} | {cov:.3f} |")
        fixed = [n for n in ("mec_hover", "planner_static") if n in per]
        lines.append("")
        for key in ("service_time", "coverage_final"):
            best = max(fixed, key=lambda n: np.mean(per[n][key]))
            d = paired_difference(per[agent][key], per[best][key])
            lines.append(
                f"- {key}: {agent} - {best} (the better fixed placement) = {d['mean']:+.3f} "
                f"[{d['low']:+.3f}, {d['high']:+.3f}] (95% bootstrap CI over seeds), {agent} ahead on "
                f"{d['wins']} of {d['n']} seeds."
            )
        lines.append("")
    return "\n".join(lines)


def compare(
    tasks: list[str],
    seeds: list[int],
    layout: int,
    agent: str,
    episodes: int,
    eval_episodes: int,
    out: Path,
) -> str:
    """Run the comparison, writing the report to ``out`` (Markdown) and ``out.json`` after each
    task; returns the report's text."""
    params = {"observation": "rich"} if agent in ("ppo", "dqn") else {}
    t0 = time.perf_counter()

    def write(results: dict[str, Any]) -> str:
        text = report(results, agent, seeds, episodes, time.perf_counter() - t0)
        atomic_write_text(out, text + "\n")
        atomic_write_text(out.with_suffix(".json"), strict_json(results, indent=1))
        return text

    return write(run(tasks, seeds, layout, agent, params, episodes, eval_episodes, write))


if __name__ == "__main__":  # the same command as 'uavrl dynamics-compare' (its parser: experiments/commands)
    import importlib
    import sys

    sys.exit(importlib.import_module("uavrl.experiments.cli").main(["dynamics-compare", *sys.argv[1:]]))
