"""A learner trained on a task's training layouts, scored greedily on every held-out layout.

``python -m uavrl.experiments.learner_results --task T --agent A --episodes E --seeds 0,1,2``

Per seed: the agent trains on the task's training split (a ``per-episode`` task: its pool, a new
layout every episode; a ``per-layout`` task: its first training layout), and every
``--eval-every`` training episodes plays the task's greedy evaluation episodes on each held-out
evaluation layout, never trained on (a policy that acts on any number of UAVs: the ``ego``
learners). Beside it, on the same layouts, seeds and evaluation episodes, in the task's metric:
the enclosing-circle centres (``mec_hover``).

Reported (JSON, and a Markdown table on stdout):

- per evaluation: training episodes, UAV transitions (joint steps x UAVs), training wall-clock
  (evaluations excluded) and the mean metric over the layouts;
- time-to-score: the first evaluation whose mean reaches the circle centres' mean;
- at the end: the paired difference agent - circle centres over (layout, seed) pairs with its
  95% bootstrap CI (:func:`uavrl.experiments.stats.paired_difference`: the pairs resampled as if
  independent), and beside it the two-level CI (the layouts resampled, then the seeds within each:
  :func:`uavrl.experiments.stats.paired_difference_two_level`), the one to read where the baseline
  has one value per layout.

``--render JSON --out JSON --md PAGE``: no study; a stored result's statistics computed again from
its runs and its page written again (no training, no play).

``--split standard``: the standard track's protocol (:func:`uavrl.tasks.registry.held_out_split`: a
training pool of one UAV count, a new pool layout every episode, and >= 10 held-out evaluation
layouts of that count) instead of the task's first training layout and its evaluation layouts. It
runs on a paper-track task too (a study, not a ranking: the leaderboard's ``--standard`` refuses
those).
``--baseline planner_static`` (a dynamic task): the baseline is the reference planner's plan of
the first state flown and hovered, never re-planned (the leaderboard's ``planner_static``,
:func:`uavrl.experiments.board.references.dynamic_reference`; the plan from the committed plan
cache where it is there, else planned with its 3 restarts), played on the same episode seeds;
the circle centres are still reported beside it.

Each finished seed (of a ``--per-layout`` study: each seed on each layout) is written atomically
to ``<out>.seeds/`` as it ends; a study killed part-way keeps them, and the same command with
``--resume`` reads them back and trains only the others (settings that differ, and a damaged or
foreign file, are refused before any seed trains). The command's files are removed once ``--out``
is written (the folder too when nothing else is in it); without ``--resume`` a study refuses to
start beside one, so no finished seed is overwritten.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
from uavrl.agents import registry
from uavrl.agents.base import run_episode
from uavrl.experiments.board.references import (
    hover_coverage,
    is_dynamic,
    load_references,
    planner_score,
    reference,
    single_layout_sim,
    stats_metric,
)
from uavrl.experiments.board.scores import normalised
from uavrl.experiments.commands.common import Parser, check_report_files, int_at_least, path_arg
from uavrl.experiments.lock import RunLock
from uavrl.experiments.plan_cache import committed_docs
from uavrl.experiments.runner import eval_seed
from uavrl.experiments.seed_files import (
    finish_removal,
    read_finished,
    remove_finished,
    seed_file,
    seeds_folder,
    study_spec,
    write_finished,
)
from uavrl.experiments.stats import (
    iqm,
    iqm_ci,
    iqm_ci_two_level,
    paired_difference,
    paired_difference_two_level,
)

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text, check_output_dir, strict_json
from uavrl.tasks.layouts import LayoutPerEpisode
from uavrl.tasks.registry import TaskSpec, get_task, held_out_split, make_simulator

BASELINES = ("circle", "planner_static")
STUDY_ONLY = ("task", "agent", "param", "episodes", "eval_every", "eval_at", "seeds", "layouts", "layout_ids")
STUDY_ONLY += ("per_layout", "split", "baseline", "normalise", "save", "untrained", "resume")
"""The options of a study, refused beside ``--render`` (which trains and plays nothing)."""
"""What the agent is paired against: the circle centres or the first state's plan flown and hovered."""


def score(agent: Any, task: TaskSpec, sims: dict[int, Any] | EvalLayouts) -> dict[int, float]:
    """Mean metric of ``agent``'s greedy episodes (seeds ``eval_seed(k)``) on each layout's
    simulator (``sims``: layout -> simulator, in this process), or on an :class:`EvalLayouts`'
    layouts (where the agent's track says)."""
    if isinstance(sims, EvalLayouts):
        return sims.score(agent)
    out = {}
    for layout, sim in sims.items():
        values = []
        for k in range(task.eval_episodes):
            run_episode(agent, sim, seed=eval_seed(k))
            values.append(stats_metric(task, sim.stats, sim.n_uavs))
        out[layout] = float(np.mean(values))
    return out


class EvalLayouts:
    """A study's evaluation layouts, played where the agent's track says: a learning-track agent's
    by the evaluation worker (:mod:`uavrl.experiments.eval_worker`, the leaderboard's way), so this
    process never builds those worlds and no frame, local or object of the study that the agent's
    code could reach while it trains leads to them; a planning-track agent's here, on simulators
    (it is handed the model anyway). Both play the same episodes (seeds ``eval_seed(k)``) and give
    the same scores. Use as a context manager (the worker ends with it).

    Args:
        task: the task scored (its evaluation episodes and metric).
        layouts: the evaluation layout seeds.
        seed: the run's seed (the deployment's, as :func:`single_layout_sim` builds it).
        agent: the agent to be scored (its track decides where).
    """

    def __init__(self, task: TaskSpec, layouts: list[int], seed: int, agent: Any) -> None:
        from uavrl.agents.tracks import is_planning

        self.task, self.seed, self.layouts = task, int(seed), [int(L) for L in layouts]
        planning = is_planning(agent)
        self._sims = {L: single_layout_sim(task, L, seed) for L in self.layouts} if planning else None
        self._worker: Any = None

    def score(self, agent: Any) -> dict[int, float]:
        """layout -> the mean metric of ``agent``'s greedy evaluation episodes there."""
        if self._sims is not None:
            return score(agent, self.task, self._sims)
        from uavrl.experiments.board.references import metric_value
        from uavrl.experiments.eval_worker import EvalWorker, evaluate_isolated

        if self._worker is None:
            self._worker = EvalWorker()
        n = self.task.eval_episodes
        seeds = [eval_seed(k) for k in range(n)]
        result = evaluate_isolated(agent, self.task.config(self.seed), self.layouts, n, seeds, self._worker)
        out = {}
        for layout, recs in zip(result.layouts, result.records):
            n_uavs = len(recs[0].uav_rewards)
            rows = [
                {
                    "coverage_final": r.coverage_final,
                    "coverage_best": r.coverage_best,
                    "system_reward": r.system_reward,
                    "steps": r.steps,
                }
                for r in recs
            ]
            out[int(layout)] = float(np.mean([metric_value(self.task, row, n_uavs) for row in rows]))
        return out

    def __iter__(self) -> Iterator[int]:
        """The layouts (as a layout -> simulator mapping iterates)."""
        return iter(self.layouts)

    def close(self) -> None:
        """End the evaluation worker, if one was started."""
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> EvalLayouts:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def train_simulator(task: TaskSpec, seed: int, split: str = "task") -> Any:
    """The training simulator: the pool (per-episode) or the first training layout (per-layout);
    ``split="standard"``: the standard track's training pool, a new layout every episode."""
    if split == "standard":
        return LayoutPerEpisode(task.config(seed), held_out_split(task).train_pool)
    if task.protocol == "per-episode":
        return make_simulator(task, seed=seed)
    return make_simulator(task, layout=task.train_layouts[0], seed=seed)


def evaluations(
    agent: Any,
    task: TaskSpec,
    sims: dict[int, Any] | EvalLayouts,
    episodes: int,
    every: int | tuple[int, ...],
    untrained: bool = False,
) -> Iterator[dict[int, float]]:
    """Train ``agent`` up to ``episodes`` training episodes, ``every`` at a time, and after each
    share yield its greedy scores on the layouts ``sims`` (:func:`score`): the seed loop of the
    learner studies. ``every`` a tuple of episode counts: evaluate after each of those instead
    (:func:`eval_points`; e.g. on a log scale), and at ``episodes``. ``untrained``: yield the
    scores of the policy before any training first."""
    if untrained:
        yield score(agent, task, sims)
    if isinstance(every, tuple | list):
        for target in eval_points(every, episodes):
            if agent.episode < target:
                agent.learn(target)
                yield score(agent, task, sims)
        return
    target = 0
    while agent.episode < episodes:
        target = min(target + every, episodes)
        agent.learn(target)
        yield score(agent, task, sims)


def eval_points(at: tuple[int, ...] | list[int], episodes: int) -> list[int]:
    """The training-episode counts a study evaluates at: ``at`` (increasing, each in
    [1, ``episodes``]) with ``episodes`` appended when it is not the last."""
    points = [int(x) for x in at]
    return points if points and points[-1] == episodes else [*points, episodes]


def parse_eval_at(text: str, episodes: int) -> tuple[int, ...]:
    """``--eval-at``: comma-separated training-episode counts, strictly increasing, each in
    [1, ``episodes``]; refused in one line naming the field."""
    allowed = f"comma-separated integers, strictly increasing, each in [1, {episodes}] (--episodes)"
    try:
        values = [int(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError("--eval-at", text, allowed) from None
    if any(b <= a for a, b in zip(values, values[1:], strict=False)) or not all(
        1 <= v <= episodes for v in values
    ):
        raise ConfigError("--eval-at", text, allowed)
    return tuple(values)


def run_seed(
    task: TaskSpec,
    agent_name: str,
    params: dict,
    seed: int,
    episodes: int,
    every: int | tuple[int, ...],
    layouts: list[int],
    train_on: int | None = None,
    split: str = "task",
    baseline: str = "circle",
    cache: dict[str, Any] | None = None,
    save: Path | None = None,
    untrained: bool = False,
) -> dict[str, Any]:
    """Train one seed, evaluating every ``every`` episodes (a tuple: at those episode counts,
    :func:`evaluations`); the curve and the final per-layout scores.

    ``untrained``: evaluate the policy once before any training too (the curve's first row, at 0
    episodes): what a warm-started policy (``centre_prior``) scores before it learns.

    ``save``: a folder the trained agent is saved in at the end (``seed<S>`` + its file suffix, with
    ``-layout<L>`` for a per-layout run), for a look at the policy afterwards.

    ``train_on``: train on that evaluation layout itself (the per-layout protocol's scored run)
    instead of the training split. ``baseline``: what ``"circle"`` in the result holds is always
    the circle centres; with ``planner_static`` its scores are under ``"baseline"`` too.
    """
    # the circle centres on simulators built for them and dropped: the learner's evaluation
    # layouts are an EvalLayouts (a learning-track agent's never enter this process)
    circle = score_circle(task, {layout: single_layout_sim(task, layout, seed) for layout in layouts})
    base = circle if baseline == "circle" else score_planner_static(task, layouts, seed, cache or {})
    if train_on is None:
        world = functools.partial(train_simulator, task, seed, split)
    else:
        world = functools.partial(make_simulator, task, layout=train_on, seed=seed, split="eval")
    agent = registry.make_barred(agent_name, world, params, seed)  # a learner trains on its env view
    agent.plan(episodes)
    curve = []
    with EvalLayouts(task, layouts, seed, agent) as sims:
        for scores in evaluations(agent, task, sims, episodes, every, untrained):
            curve.append(
                {
                    "episodes": agent.episode,
                    "uav_transitions": int(agent.env_steps * agent.simulator.n_uavs),
                    "train_seconds": agent.elapsed_s,
                    "mean": float(np.mean(list(scores.values()))),
                    "layouts": {str(k): v for k, v in scores.items()},
                }
            )
            print(
                f"seed {seed}: {curve[-1]} (circle centres {np.mean(list(circle.values())):.3f}, "
                f"{baseline} {np.mean(list(base.values())):.3f})",
                flush=True,
            )
    if save is not None:
        save.mkdir(parents=True, exist_ok=True)
        where = "" if train_on is None else f"-layout{train_on}"
        agent.save(save / f"seed{seed}{where}{getattr(agent, 'file_suffix', '')}")
    return {
        "seed": seed,
        "trained_on": train_on,
        "curve": curve,
        "agent": scores,
        "circle": circle,
        "baseline": base,
    }


def score_planner_static(
    task: TaskSpec, layouts: list[int], seed: int, cache: dict[str, Any]
) -> dict[int, float]:
    """``planner_static`` on each layout: the first state's reference plan flown and hovered,
    never re-planned, on the agents' evaluation episodes (``eval_seed(k)``)."""
    from uavrl.experiments.board.references import reference

    from uavrl.tasks import replan

    out = {}
    for layout in layouts:
        sim = single_layout_sim(task, layout, seed)
        plan = np.asarray(reference(task, layout, cache)["positions"])
        policy = replan.ReplanningPlanner(sim, initial=plan, replan=False, hold="hover")
        values = [
            stats_metric(task, replan.rollout(policy, sim, eval_seed(k)).stats, sim.n_uavs)
            for k in range(task.eval_episodes)
        ]
        out[layout] = float(np.mean(values))
    return out


def score_circle(task: TaskSpec, sims: dict[int, Any]) -> dict[int, float]:
    """The circle centres (``mec_hover``, built for each layout) on the same episodes."""
    from uavrl.agents.baselines import MECHoverAgent

    out = {}
    for layout, sim in sims.items():
        out.update(score(MECHoverAgent(sim), task, {layout: sim}))
    return out


def summarise(task: TaskSpec, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Paired difference over (layout, seed) pairs against the run's baseline (the circle centres
    unless another was asked for) and each seed's time-to-score (first evaluation at its mean).

    ``paired`` / ``paired_circle``: the pairs resampled as if independent
    (:func:`paired_difference`); ``paired_two_level`` / ``paired_circle_two_level``: the layouts
    resampled, then the seeds within each (:func:`paired_difference_two_level`), the CI to read
    where a baseline has one value per layout."""
    agent = [r["agent"][k] for r in runs for k in sorted(r["agent"])]
    layout = [int(k) for r in runs for k in sorted(r["agent"])]
    circle = [r["circle"][k] for r in runs for k in sorted(r["circle"])]
    base = [r.get("baseline", r["circle"])[k] for r in runs for k in sorted(r["circle"])]
    reached = []
    for r in runs:
        bar = float(np.mean(list(r.get("baseline", r["circle"]).values())))
        first = next((c for c in r["curve"] if c["mean"] >= bar), None)
        reached.append(
            {"seed": r["seed"], "trained_on": r.get("trained_on"), "circle_mean": bar, "first": first}
        )
    return {
        "agent_mean": float(np.mean(agent)),
        "circle_mean": float(np.mean(circle)),
        "baseline_mean": float(np.mean(base)),
        "paired": paired_difference(agent, base),
        "paired_circle": paired_difference(agent, circle),
        "paired_two_level": paired_difference_two_level(agent, base, layout),
        "paired_circle_two_level": paired_difference_two_level(agent, circle, layout),
        "time_to_score": reached,
    }


def normalise(task: TaskSpec, runs: list[dict[str, Any]], cache: dict[str, Any]) -> dict[str, Any]:
    """The leaderboard's normalised score of every evaluation of ``runs`` (a static task):
    (metric - hovering at the deployment) / (reference planner - hovering), per (layout, seed),
    :func:`uavrl.experiments.board.scores.normalised`; the planner from the plan ``cache`` (the
    committed one; planned with its 3 restarts where it lacks a layout). Per evaluation: the IQM and
    the mean over (layout, seed) pairs; ``circle``: the circle centres' on the same pairs."""
    if is_dynamic(task):
        raise ConfigError(
            "--normalise",
            True,
            f"a static task ({task.id}'s world changes; its score 1 is the held reference)",
        )
    layouts = sorted({int(k) for r in runs for k in r["agent"]})
    best = {k: planner_score(task, k, reference(task, k, cache)) for k in layouts}
    hover = {(k, r["seed"]): hover_coverage(task, k, r["seed"]) for r in runs for k in layouts}

    def scores(r: dict[str, Any], values: dict[Any, float]) -> list[float]:
        return [
            normalised(values[key], hover[(int(key), r["seed"])], best[int(key)])
            for key in sorted(values, key=int)
        ]

    curve = []
    for i in range(min(len(r["curve"]) for r in runs)):
        x = [v for r in runs for v in scores(r, r["curve"][i]["layouts"])]
        c = runs[0]["curve"][i]
        curve.append(
            {
                "evaluation": i + 1,
                "uav_transitions": [r["curve"][i]["uav_transitions"] for r in runs],
                "train_seconds": [r["curve"][i]["train_seconds"] for r in runs],
                "episodes": c["episodes"],
                "iqm": iqm(x),
                "mean": float(np.mean(x)),
            }
        )
    final = [v for r in runs for v in scores(r, r["agent"])]
    final_layouts = [int(k) for r in runs for k in sorted(r["agent"], key=int)]  # as ``scores`` orders
    circle = [v for r in runs for v in scores(r, r["circle"])]
    point, low, high = iqm_ci([final])
    _, low2, high2 = iqm_ci_two_level([final], [final_layouts])  # layouts, then their seeds
    return {
        "curve": curve,
        "final": {
            "iqm": point,
            "low": low,
            "high": high,
            "low_two_level": low2,
            "high_two_level": high2,
            "mean": float(np.mean(final)),
            "n": len(final),
        },
        "circle": {"iqm": iqm(circle), "mean": float(np.mean(circle))},
        "planner": {str(k): best[k] for k in layouts},
        "hover": {f"{k}/{s}": v for (k, s), v in hover.items()},
    }


def normalised_lines(norm: dict[str, Any]) -> list[str]:
    """A Markdown table of the normalised score at each evaluation (0: hovering, 1: the planner)."""
    f, c = norm["final"], norm["circle"]
    out = [
        "",
        "Normalised score (0 = the UAVs hovering where deployed, 1 = the reference planner, per "
        f"(layout, seed)): final IQM {f['iqm']:.3f} [95% CI {f['low']:.3f}, {f['high']:.3f}]"
        + (
            f" (pairs resampled; two-level, layouts then their seeds: [{f['low_two_level']:.3f},"
            f" {f['high_two_level']:.3f}])"
            if "low_two_level" in f
            else ""
        )
        + f", mean {f['mean']:.3f} over {f['n']} pairs; the circle centres IQM {c['iqm']:.3f}, mean"
        f" {c['mean']:.3f}.",
        "",
        "| evaluation | training episodes | UAV transitions | training s | normalised IQM | "
        "normalised mean |",
        "|---|---|---|---|---|---|",
    ]
    for c in norm["curve"]:
        steps = "/".join(f"{v:,}" for v in c["uav_transitions"])
        secs = "/".join(f"{v:.0f}" for v in c["train_seconds"])
        out.append(
            f"| {c['evaluation']} | {c['episodes']} | {steps} | {secs} | {c['iqm']:.3f} | {c['mean']:.3f} |"
        )
    return out


def lines(
    task: TaskSpec, agent: str, runs: list[dict[str, Any]], summary: dict[str, Any], baseline: str = "circle"
) -> list[str]:
    """A Markdown report of the runs."""
    p = summary["paired"]
    name = "circle centres" if baseline == "circle" else f"`{baseline}`"
    head = "| layout | seed | agent | circle centres |" + ("" if baseline == "circle" else f" {baseline} |")
    out = [f"### {task.id}: `{agent}` against the {name} ({task.metric})", "", head, head_rule(head)]
    for r in runs:
        for k in sorted(r["agent"]):
            row = f"| {k} | {r['seed']} | {r['agent'][k]:.3f} | {r['circle'][k]:.3f} |"
            if baseline != "circle":
                row += f" {r['baseline'][k]:.3f} |"
            out.append(row)
    out += [
        "",
        f"Mean over {p['n']} (layout, seed) pairs: agent {summary['agent_mean']:.3f}, {name} "
        f"{summary.get('baseline_mean', summary['circle_mean']):.3f}; paired difference {p['mean']:+.3f} "
        f"[95% CI {p['low']:+.3f}, {p['high']:+.3f}], agent ahead on {p['wins']} of {p['n']}.",
        two_level_line(summary["paired_two_level"]),
    ]
    if baseline != "circle":
        c = summary["paired_circle"]
        out.append(
            f"Against the circle centres ({summary['circle_mean']:.3f}): {c['mean']:+.3f} "
            f"[95% CI {c['low']:+.3f}, {c['high']:+.3f}], agent ahead on {c['wins']} of {c['n']}."
        )
        out.append(two_level_line(summary["paired_circle_two_level"]))
    out += [
        "",
        "| trained on | seed | evaluation | training episodes | UAV transitions | training s | mean |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in runs:
        where = "training split" if r.get("trained_on") is None else f"layout {r['trained_on']}"
        for i, c in enumerate(r["curve"]):
            out.append(
                f"| {where} | {r['seed']} | {i + 1} | {c['episodes']} | {c['uav_transitions']:,} | "
                f"{c['train_seconds']:.0f} | {c['mean']:.3f} |"
            )
    out += ["", f"Time-to-score (first evaluation at the {name}' mean over the layouts):", ""]
    for t in summary["time_to_score"]:
        f = t["first"]
        got = (
            f"{f['uav_transitions']:,} UAV transitions, {f['train_seconds']:.0f} s of training "
            f"({f['episodes']} episodes)"
            if f
            else "not reached within the budget"
        )
        where = "" if t.get("trained_on") is None else f"layout {t['trained_on']}, "
        out.append(f"- {where}seed {t['seed']} ({name} {t['circle_mean']:.3f}): {got}")
    return out


def two_level_line(t: dict[str, Any]) -> str:
    """The two-level bootstrap's CI of a paired difference, said as such (see :func:`summarise`)."""
    return (
        f"Two-level bootstrap (the {t['layouts']} layouts resampled, then the seeds within each; the "
        f"CI to read where a pair is not independent of its layout's others): {t['mean']:+.3f} "
        f"[95% CI {t['low']:+.3f}, {t['high']:+.3f}]."
    )


def head_rule(head: str) -> str:
    """The Markdown rule under a table's ``head`` row."""
    return "|" + "---|" * (head.count("|") - 1)


def page(task: TaskSpec, args: argparse.Namespace, record: dict[str, Any], text: str) -> str:
    """A docs page: what was run (layouts, seeds, budget, wall-clock, the command), then the report."""
    runs = record["runs"]
    transitions = [r["curve"][-1]["uav_transitions"] for r in runs]
    seconds = [r["curve"][-1]["train_seconds"] for r in runs]
    split = "the standard track's split" if args.split == "standard" else "the task's split"
    return "\n".join(
        [
            f"# `{record['agent']}` on {task.id} against `{args.baseline}`",
            "",
            f"Written by `{record['command']}`.",
            "",
            f"- Split: {split}; evaluation layouts (never trained on): {record['layouts']}; agent seeds "
            f"{record['seeds']}; {task.eval_episodes} greedy evaluation episode(s) per layout and seed "
            "(the task's), the same episode seeds for every policy.",
            f"- Parameters: {json.dumps(record['params'])}.",
            f"- Budget per seed: {args.episodes} training episodes, "
            f"{min(transitions):,}-{max(transitions):,} UAV transitions; training wall-clock "
            f"{min(seconds):.0f}-{max(seconds):.0f} s per seed; the whole command "
            f"{record['wall_seconds'] / 60:.1f} min (evaluations and baselines included) "
            f"on {record['machine']['cpus']} cores, load average {record['machine']['load_start']:.1f} at "
            f"the start and {record['machine']['load_end']:.1f} at the end (1 min).",
            "",
            text,
        ]
    )


def render(source: Path, out: Path, md: Path | None, argv: list[str]) -> int:
    """``--render``: a study's page re-written from its stored JSON, no training and no play.

    The statistics (:func:`summarise`: the paired differences, both CIs) are computed again from the
    stored ``runs``; ``out`` gets the record with that summary (its runs, command and machine as
    they were), ``md`` the page, which says it was re-rendered. A file that is not such a record is
    refused in one line, before anything is written."""
    try:
        record = json.loads(Path(source).read_text())
        runs = record["runs"]
        task = get_task(record["task"])
        episodes = runs[0]["curve"][-1]["episodes"]
    except (OSError, ValueError, KeyError, IndexError, TypeError) as err:
        raise ConfigError("--render", str(source), f"a learner_results JSON file ({err!r})") from None
    except ConfigError as err:
        raise ConfigError("--render", str(source), f"a record of a known task ({err.allowed})") from None
    problem = _render_problem(record, Path(source), page=md is not None)
    if problem:  # before anything is written: a page that fails half-way would leave --out changed
        raise ConfigError("--render", str(source), f"a learner_results JSON file ({problem})")
    check_report_files(out, md)
    baseline = record.get("baseline") or "circle"
    summary = summarise(task, runs)
    body = lines(task, record["agent"], runs, summary, baseline)
    if "normalised" in record.get("summary", {}):  # planned with the cache of its run: kept as it was
        summary["normalised"] = record["summary"]["normalised"]
        body += normalised_lines(summary["normalised"])
    text = "\n".join(body)
    print(text)
    record["summary"] = summary
    atomic_write_text(out, strict_json(record, indent=1) + "\n")
    if md is not None:
        args = argparse.Namespace(split=record.get("split") or "task", baseline=baseline, episodes=episodes)
        again = "python -m uavrl.experiments.learner_results " + " ".join(argv)
        note = f"Re-rendered from its JSON by `{again}` (no training; the statistics recomputed).\n\n"
        atomic_write_text(md, page(task, args, record, note + text) + "\n")
    return 0


def _render_problem(record: dict[str, Any], source: Path, page: bool = True) -> str:
    """What keeps ``record`` from being rendered (its first problem), or "" when nothing does:
    the fields the page reads (agent, command, params, wall-clock, machine) and
    every run a finished seed's (:func:`uavrl.experiments.seed_files.read_finished`'s checks:
    finite scores by layout for the agent, the circle centres and the baseline, a curve of finite
    evaluations), all on the same layouts (a per-layout run on its own); with ``page`` (``--md``)
    also the wall-clock and the machine. A study stored before a field existed (``baseline``,
    ``machine``) is refused, not half-rendered."""
    import math

    from uavrl.experiments.seed_files import _check_run

    def finite(x: Any) -> bool:
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    for key, kind in (("agent", str), ("command", str), ("params", dict)):
        if not isinstance(record.get(key), kind):
            return f"{key}: a {kind.__name__}, the file has {record.get(key)!r}"
    if page and not finite(record.get("wall_seconds")):
        return f"wall_seconds: a finite number, the file has {record.get('wall_seconds')!r}"
    machine = record.get("machine")
    if page and not (
        isinstance(machine, dict) and all(finite(machine.get(k)) for k in ("cpus", "load_start", "load_end"))
    ):
        return "machine: cpus, load_start and load_end (a study stored before they were recorded)"
    runs = record["runs"]
    if not isinstance(runs, list) or not all(isinstance(r, dict) for r in runs):
        return "runs: a list of runs"
    layouts = None
    for r in runs:
        if not isinstance(r.get("seed"), int) or isinstance(r.get("seed"), bool):
            return f"runs[].seed: an integer, the file has {r.get('seed')!r}"
        own = r.get("trained_on")  # a per-layout run is scored on its own layout
        try:
            _check_run(source, r, None, None, [own] if isinstance(own, int) else layouts)
        except ConfigError as err:
            return f"seed {r['seed']}'s run: {err.allowed}"
        if not all(
            finite(c.get(k)) for c in r["curve"] for k in ("episodes", "uav_transitions", "train_seconds")
        ):
            return f"seed {r['seed']}'s curve: finite episodes, UAV transitions and training seconds"
        if not isinstance(own, int):
            layouts = layouts if layouts is not None else [int(k) for k in r["agent"]]
    return ""


def _int_list(field: str, text: str) -> list[int]:
    """Comma-separated integers (seeds, layout ids), refused in one line naming ``field``."""
    try:
        values = [int(x) for x in text.split(",")]
    except ValueError:
        raise ConfigError(field, text, "comma-separated integers, e.g. 0,1,2") from None
    if len(set(values)) != len(values):  # a repeat would score the same runs twice
        raise ConfigError(field, text, "comma-separated integers, each once")
    return values


def main(argv: list[str] | None = None) -> int:
    """The command line (see the module's docstring)."""
    ap = Parser(prog="python -m uavrl.experiments.learner_results", description=__doc__)
    ap.add_argument("--task", default=None, help="the task (required unless --render)")
    ap.add_argument("--agent", default="ppo_batch", help="NAME or NAME@FILE (hyperparameters; -p overrides)")
    ap.add_argument("--param", "-p", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int_at_least(0, "--episodes"), default=1920)
    ap.add_argument("--eval-every", type=int_at_least(1, "--eval-every"), default=None, help="(default 320)")
    ap.add_argument(
        "--eval-at",
        default=None,
        metavar="E1,E2,...",
        help="evaluate after these training-episode counts (strictly increasing, e.g. on a log "
        "scale) and at --episodes, instead of every --eval-every",
    )
    ap.add_argument("--seeds", default="0")
    ap.add_argument(
        "--layouts",
        type=int_at_least(1, "--layouts"),
        default=None,
        help="only the first K evaluation layouts",
    )
    ap.add_argument("--layout-ids", default=None, help="only these evaluation layouts (comma-separated)")
    ap.add_argument(
        "--per-layout",
        action="store_true",
        help="train from scratch on each evaluation layout and score it there (a per-layout task's "
        "scored protocol) instead of training once on the training split",
    )
    ap.add_argument(
        "--split",
        choices=("task", "standard"),
        default="task",
        help="task: the task's first training layout and its evaluation layouts (default); standard: "
        "the standard track's training pool (a new layout every episode) and held-out layouts",
    )
    ap.add_argument(
        "--baseline",
        choices=BASELINES,
        default="circle",
        help="what the agent is paired against (default circle: the circle centres; planner_static: "
        "a dynamic task's first-state plan flown and hovered)",
    )
    ap.add_argument(
        "--normalise",
        action="store_true",
        help="also report the leaderboard's normalised score at every evaluation (a static task: "
        "0 = hovering at the deployment, 1 = the reference planner, from the committed plan cache)",
    )
    ap.add_argument(
        "--save", type=path_arg, default=None, help="save each seed's trained agent in this folder"
    )
    ap.add_argument("--out", type=path_arg, default=None, help="the JSON file to write (required)")
    ap.add_argument(
        "--render",
        type=path_arg,
        default=None,
        metavar="JSON",
        help="no study: re-write the report of this stored result (its statistics recomputed) to "
        "--out, and its page to --md",
    )
    ap.add_argument("--md", type=path_arg, default=None, help="also write the Markdown report here")
    ap.add_argument(
        "--untrained",
        action="store_true",
        help="also evaluate each seed's policy before any training (a curve row at 0 episodes; "
        "with --episodes 0 that policy alone)",
    )
    ap.add_argument(
        "--resume",
        action="store_true",
        help="keep the seeds an interrupted run of the same command finished (each is written to "
        "<out>.seeds/ as it ends) and train only the others",
    )
    args = ap.parse_args(argv)
    if args.out is None:
        raise ConfigError("--out", None, "the JSON file to write (required)")
    if args.render is not None:
        given = [
            f"--{k.replace('_', '-')}"
            for k, v in vars(args).items()
            if k in STUDY_ONLY and v != ap.get_default(k)
        ]
        if given:
            raise ConfigError(
                given[0],
                getattr(args, given[0][2:].replace("-", "_")),
                "not with --render (it re-writes a stored result)",
            )
        return render(
            args.render, args.out, args.md, list(argv if argv is not None else __import__("sys").argv[1:])
        )
    if args.task is None:
        raise ConfigError("--task", None, "a task id (required unless --render)")
    if args.episodes == 0 and not args.untrained:
        allowed = "an integer >= 1 (0 only with --untrained: the untrained policy alone)"
        raise ConfigError("--episodes", 0, allowed)
    if args.eval_at is not None and args.eval_every is not None:
        raise ConfigError("--eval-at", args.eval_at, "either --eval-at or --eval-every, not both")
    every: int | tuple[int, ...] = 320 if args.eval_every is None else args.eval_every
    if args.eval_at is not None:
        every = parse_eval_at(args.eval_at, args.episodes)
    task = get_task(args.task)
    from uavrl.experiments.agent_params import params_with_overrides, parse_agent

    entry = parse_agent(args.agent, "--agent")  # NAME or NAME@FILE (agents/configs/ by stem)
    params = params_with_overrides(entry, args.param)  # a bad -p fails now, not at the first seed
    pool = held_out_split(task).eval_layouts if args.split == "standard" else task.eval_layouts
    if args.layouts is not None and not 1 <= args.layouts <= len(pool):
        raise ConfigError("--layouts", args.layouts, f"an integer in [1, {len(pool)}]")
    layouts = list(pool[: args.layouts or len(pool)])
    seeds = _int_list("--seeds", args.seeds)
    if any(not 0 <= s <= 2**31 - 1 for s in seeds):
        raise ConfigError("--seeds", args.seeds, f"comma-separated integers in [0, {2**31 - 1}]")
    if args.layout_ids:
        layouts = _int_list("--layout-ids", args.layout_ids)
        bad = [x for x in layouts if x not in pool]
        if bad:
            raise ConfigError("--layout-ids", bad, f"evaluation layouts of {task.id}: {list(pool)}")
    if args.save is not None:  # before any training: a file in its place fails now, not at the end
        args.save = check_output_dir("--save", args.save)
    check_report_files(args.out, args.md)  # so are the report's: hours of training are not lost
    if args.save is not None and args.save.resolve() in {p.resolve() for p in (args.out, args.md) if p}:
        raise ConfigError("--save", str(args.save), "a folder other than the --out and --md files")
    if args.split == "standard" and args.per_layout:
        raise ConfigError("--per-layout", True, "not with --split standard (it trains on the pool)")
    cache: dict[str, Any] = {}
    if args.normalise and is_dynamic(task):
        raise ConfigError(
            "--normalise",
            True,
            f"a static task ({task.id}'s world changes: its score 1 is the held reference)",
        )
    if args.baseline == "planner_static":
        if not is_dynamic(task):
            raise ConfigError(
                "--baseline", args.baseline, f"a dynamic task ({task.id}'s world does not change)"
            )
        cache = load_references(committed_docs())
    folder = check_output_dir("--out", seeds_folder(args.out))  # each finished seed goes there
    try:  # one study per --out at a time: a second beside it would overwrite its seeds
        lock = RunLock(folder).acquire()
    except ConfigError as err:
        raise ConfigError("--out", str(args.out), f"a study no other process runs ({err.allowed})") from None
    try:
        finish_removal(folder)  # the seeds of a study whose result was written, if a kill cut it short
        if not args.resume and any(folder.glob("seed*.json")):
            raise ConfigError(
                "--out",
                str(args.out),
                f"a study without finished seeds of an earlier run beside it ({folder} has some: give "
                "--resume to keep them, or remove the folder)",
            )
        spec = study_spec(
            task=task.id,
            agent=entry.name,
            params=params,
            episodes=args.episodes,
            eval_every=every if isinstance(every, int) else None,
            layouts=layouts,
            split=args.split,
            baseline=args.baseline,
            **({"untrained": True} if args.untrained else {}),  # the specs of earlier runs unchanged
            **({"eval_at": list(every)} if isinstance(every, tuple) else {}),
        )
        jobs = (
            [(s, layout) for layout in layouts for s in seeds]
            if args.per_layout
            else [(s, None) for s in seeds]
        )
        t0 = time.perf_counter()
        load_start = os.getloadavg()[0]
        runs, resumed = [], []
        paths = [seed_file(folder, s, train_on) for s, train_on in jobs]
        kept = [  # every finished seed read and checked before any trains: a bad file fails now
            read_finished(path, spec, s, train_on, layouts if train_on is None else [train_on])
            if args.resume
            else None
            for path, (s, train_on) in zip(paths, jobs, strict=True)
        ]
        for path, run, (s, train_on) in zip(paths, kept, jobs, strict=True):
            if run is not None:  # finished before the kill: kept, not trained again
                resumed.append(path.name)
            else:
                run = run_seed(
                    task,
                    entry.name,
                    params,
                    s,
                    args.episodes,
                    every,
                    layouts if train_on is None else [train_on],
                    train_on,
                    split=args.split,
                    baseline=args.baseline,
                    cache=cache,
                    save=args.save,
                    untrained=args.untrained,
                )
                write_finished(path, spec, run)  # atomically, before the next seed starts
            runs.append(run)
        summary = summarise(task, runs)
        body = lines(task, entry.label, runs, summary, args.baseline)
        if args.normalise:
            summary["normalised"] = normalise(task, runs, load_references(committed_docs()))
            body += normalised_lines(summary["normalised"])
        text = "\n".join(body)
        print(text)
        command = "python -m uavrl.experiments.learner_results " + " ".join(
            argv or __import__("sys").argv[1:]
        )
        record = {"task": task.id, "agent": entry.label, "params": params, "command": command, "runs": runs}
        record.update(split=args.split, baseline=args.baseline, layouts=layouts, seeds=seeds)
        record["machine"] = {"cpus": os.cpu_count(), "load_start": load_start, "load_end": os.getloadavg()[0]}
        record.update(summary=summary, wall_seconds=time.perf_counter() - t0)
        if resumed:
            record["resumed"] = resumed  # their training time is in their curves, not in wall_seconds
        atomic_write_text(args.out, strict_json(record, indent=1) + "\n")  # an undefined CI is null
        if args.md is not None:
            atomic_write_text(args.md, page(task, args, record, text) + "\n")
        remove_finished(paths)  # every seed is in --out now (another --seeds list's stay)
    finally:
        lock.release(remove=True)
        with contextlib.suppress(OSError):  # removed when no finished seed is left in it
            folder.rmdir()
    return 0


if __name__ == "__main__":
    from uavrl.core.errors import run_module

    run_module(main)
