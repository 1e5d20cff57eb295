"""The reference rule of the dynamic tasks: score 1 is never below a non-learning policy we ship.

On every evaluation layout (and seed) of a dynamic task the policies the project ships that learn
nothing are played in the task's world with the agents' evaluation episodes:

- ``planner``: the re-planning reference (:func:`~uavrl.experiments.board.references.dynamic_reference`);
- ``planner_static``: the first state's plan flown and hovered;
- ``circle``: ``mec_hover`` (the circle centres at the best altitude, flown there and hovered);
- ``greedy``: hill-climbing on the served counts; ``random_walk``; ``hover`` (score 0);
- ``hindsight``: the re-planner's placements of the episode flown early by their travel time
  (:mod:`uavrl.experiments.board.hindsight`: it knows the episode's events in advance);
- ``lookahead``: the look-ahead reference (:mod:`uavrl.tasks.lookahead`): the static plan kept
  unless a rollout in a copy of the world says a placement searched for the world to come (or
  another hold of the battery) scores more, so by construction never below ``planner_static`` or
  ``circle``.

Each value is cached in the plan cache (:func:`cached_value`). The *held reference* of a layout is
the best of them (:func:`held_reference`), so no shipped
non-learning policy scores above 1 on any evaluation layout. :func:`reference_table` keeps every
value, which policy was the best and the margin of the re-planning reference over
``planner_static`` and ``circle`` (negative where the re-planner alone would have been beaten).

What this is not: an optimum. The look-ahead reference searches placements for the coming world
with a coordinate ascent of the served count and tries a handful of holds; it bounds nothing a
learner could reach.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from uavrl.experiments.board.references import (
    PLANNER_VERSION,
    config_hash,
    dynamic_reference,
    reference,
    single_layout_sim,
    stats_metric,
)
from uavrl.experiments.board.rule_ci import ci_label, dynamic_margins_ci

from uavrl.tasks.registry import TaskSpec

NON_LEARNING = ("planner", "planner_static", "circle", "greedy", "random_walk", "hover", "hindsight")
"""The policies the held reference is the best of (``planner``: the re-planning reference), and
``lookahead`` where it was measured (``uavrl headroom --lookahead``)."""
LOOKAHEAD = "lookahead"
PLAYED_VERSIONS = {"mec_hover": 1, "greedy": 1, "random_walk": 1, "hindsight": 1, "lookahead": 1}
"""Bumped with a policy's behaviour (invalidates its cached values); ``lookahead`` follows
:data:`uavrl.tasks.lookahead.LOOKAHEAD_VERSION`, ``hindsight`` the re-planner's version."""


def played_key(task: TaskSpec, name: str, layout: int, seed: int) -> str:
    """The plan-cache key of a policy's value on one (layout, seed) of a dynamic task."""
    from uavrl.tasks.lookahead import LOOKAHEAD_VERSION
    from uavrl.tasks.replan import REPLAN_VERSION

    version = {"lookahead": LOOKAHEAD_VERSION, "hindsight": REPLAN_VERSION}.get(name, PLAYED_VERSIONS[name])
    return (
        f"{config_hash(task)}/planner{PLANNER_VERSION}-{name}{version}/{int(layout)}/"
        f"seed{int(seed)}/eval{task.eval_episodes}"
    )


def cached_value(
    task: TaskSpec,
    name: str,
    layout: int,
    seed: int,
    cache: dict[str, Any] | None,
    compute: Callable[[], tuple[list[float], dict[str, float]]],
) -> tuple[float, dict[str, float]]:
    """(the mean over the evaluation episodes, details) of policy ``name``, from ``cache`` or
    ``compute()`` (which returns the episodes' values and details); stored back in ``cache``."""
    key = played_key(task, name, layout, seed)
    if cache is not None and key in cache:
        return float(cache[key]["value"]), dict(cache[key].get("detail", {}))
    t0 = time.perf_counter()
    values, detail = compute()
    entry = {"episodes": [float(v) for v in values], "value": float(np.mean(values))}
    entry["seconds"] = time.perf_counter() - t0
    if detail:
        entry["detail"] = {k: float(v) for k, v in detail.items()}
    if cache is not None:
        cache[key] = entry
    return entry["value"], dict(detail)


def played(task: TaskSpec, layout: int, seed: int, agent: str, cache: dict[str, Any] | None = None) -> float:
    """The task's metric of a registered non-learning agent, mean over the evaluation episodes
    (kept in ``cache`` when one is given)."""
    from uavrl.agents import registry
    from uavrl.agents.base import run_episode
    from uavrl.experiments.runner import eval_seed

    def compute() -> tuple[list[float], dict[str, float]]:
        sim = single_layout_sim(task, layout, seed)
        policy = registry.make_barred(agent, lambda: sim, {}, seed)  # random_walk: on a view of it
        values = []
        for k in range(task.eval_episodes):
            run_episode(policy, sim, seed=eval_seed(k))
            values.append(stats_metric(task, sim.stats, sim.n_uavs))
        return values, {}

    if cache is None:
        return float(np.mean(compute()[0]))
    return cached_value(task, agent, layout, seed, cache, compute)[0]


def lookahead_settings(task: TaskSpec) -> dict[str, Any]:
    """The look-ahead reference's settings on a task: where only the last step is scored
    (``coverage_final``) one decision at the start, for the world of the last step; where every
    step counts (``service_time``) decisions every 50 steps and at every change of the world, for
    the world half-way to the end."""
    if task.metric == "coverage_final":
        return {"every_steps": None, "aheads": (1.0,)}
    return {"every_steps": 50, "aheads": (0.5,)}


def lookahead_value(
    task: TaskSpec, layout: int, seed: int, initial: Any, cache: dict[str, Any] | None = None
) -> float:
    """The look-ahead reference (:class:`uavrl.tasks.lookahead.LookaheadPlanner`) from the static
    plan ``initial``, mean over the evaluation episodes (cached)."""
    from uavrl.experiments.runner import eval_seed

    from uavrl.tasks.lookahead import LookaheadPlanner, play

    def compute() -> tuple[list[float], dict[str, float]]:
        sim = single_layout_sim(task, layout, seed)
        policy = LookaheadPlanner(
            sim, np.asarray(initial), task.metric, seed=seed, **lookahead_settings(task)
        )
        runs = [play(policy, sim, eval_seed(k)) for k in range(task.eval_episodes)]
        decisions = sum(len(r.decisions) for r in runs)
        switches = sum(d.switched for r in runs for d in r.decisions)
        return [r.value for r in runs], {"decisions": decisions, "switches": switches}

    return cached_value(task, "lookahead", layout, seed, cache, compute)[0]


def layout_values(
    task: TaskSpec, layout: int, seed: int, cache: dict[str, Any], with_lookahead: bool = False
) -> dict[str, float]:
    """Every policy of :data:`NON_LEARNING` on one (layout, seed), in the task's metric, and the
    look-ahead reference with ``with_lookahead`` (or where its value is cached)."""
    from uavrl.experiments.board.hindsight import hindsight_value

    ref = reference(task, layout, cache)
    dyn = dynamic_reference(task, layout, seed, ref, cache)
    out = {name: float(dyn[name]) for name in ("planner", "planner_static", "hover")}

    def hindsight() -> tuple[list[float], dict[str, float]]:
        value, lead = hindsight_value(task, layout, seed, np.asarray(ref["positions"]))
        return [value] * task.eval_episodes, {"lead": lead}  # the best lead's mean, per episode

    out["hindsight"], detail = cached_value(task, "hindsight", layout, seed, cache, hindsight)
    out["hindsight_lead"] = detail["lead"]
    if with_lookahead or played_key(task, LOOKAHEAD, layout, seed) in cache:
        out[LOOKAHEAD] = lookahead_value(task, layout, seed, ref["positions"], cache)
    out["circle"] = played(task, layout, seed, "mec_hover", cache)
    out["greedy"] = played(task, layout, seed, "greedy", cache)
    out["random_walk"] = played(task, layout, seed, "random_walk", cache)
    return out


def held_reference(values: dict[str, float]) -> tuple[float, str]:
    """(the best value, the policy that gave it) of one layout's :func:`layout_values`."""
    names = NON_LEARNING + ((LOOKAHEAD,) if LOOKAHEAD in values else ())
    best = max(names, key=lambda name: (values[name], name == "planner"))
    return values[best], best


def reference_table(
    task: TaskSpec,
    cache: dict[str, Any],
    layouts: Sequence[int] | None = None,
    seeds: Sequence[int] = (0,),
    with_lookahead: bool = False,
    after_layout: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """One row per (layout, seed): every policy's value, the held reference and the margins;
    ``after_layout(layout)``: called after each layout's rows (a caller saves the plan cache there,
    so a run stopped inside a task keeps the layouts it finished: a look-ahead takes minutes a
    layout)."""
    rows = []
    for layout in layouts if layouts is not None else task.eval_layouts:
        for seed in seeds:
            values = layout_values(task, layout, seed, cache, with_lookahead)
            held, best = held_reference(values)
            rows.append(
                {
                    "task": task.id,
                    "layout": int(layout),
                    "seed": int(seed),
                    **values,
                    "held": held,
                    "best": best,
                    "replan_over_static": values["planner"] - values["planner_static"],
                    "replan_over_circle": values["planner"] - values["circle"],
                    **(
                        {
                            "lookahead_over_static": values[LOOKAHEAD] - values["planner_static"],
                            "lookahead_over_circle": values[LOOKAHEAD] - values["circle"],
                        }
                        if LOOKAHEAD in values
                        else {}
                    ),
                    "held_over_static": held - values["planner_static"],
                    "held_over_circle": held - values["circle"],
                }
            )
        if after_layout is not None:
            after_layout(int(layout))
    return rows


def minimum_margins(rows: Sequence[dict[str, Any]]) -> dict[str, float]:
    """The smallest margins over a table's rows (and the layouts where the re-planner was beaten)."""
    keys = ("replan_over_static", "replan_over_circle", "held_over_static", "held_over_circle")
    out: dict[str, Any] = {k: float(min(r[k] for r in rows)) for k in keys}
    measured = [r for r in rows if "lookahead_over_static" in r]
    for k in ("lookahead_over_static", "lookahead_over_circle") if measured else ():
        out[k] = float(min(r[k] for r in measured))
    out["lookahead_layouts"] = len(measured)
    out["replanner_beaten_on"] = sorted({r["layout"] for r in rows if r["best"] != "planner"})
    return out


BASELINES = ("circle", "greedy", "random_walk")
"""The shipped non-learning baselines the headroom rule compares the reference with."""


def dynamic_verdict(rows: Sequence[dict[str, Any]], rule: dict[str, float]) -> dict[str, Any]:
    """The headroom rule on a dynamic task's table (means over its rows, the task's metric):
    held - hover >= rule["planner_minus_hover"] and
    held - best baseline >= rule["planner_minus_best_baseline"]; with each margin's 95% CI over the
    layouts (``ci``) and the rule's CI form (``at_ci``, ``within_ci``:
    :mod:`uavrl.experiments.board.rule_ci`)."""
    held = float(np.mean([r["held"] for r in rows]))
    hover = float(np.mean([r["hover"] for r in rows]))
    best = float(np.mean([max(r[b] for b in BASELINES) for r in rows]))
    out: dict[str, Any] = {"held_minus_hover": held - hover, "held_minus_best_baseline": held - best}
    fails = []
    if out["held_minus_hover"] < rule["planner_minus_hover"]:
        fails.append("held - hover")
    if out["held_minus_best_baseline"] < rule["planner_minus_best_baseline"]:
        fails.append("held - best baseline")
    out["fails"], out["ranked"] = fails, not fails
    out["ci"] = dynamic_margins_ci(rows, BASELINES)  # 95% CIs; the track is decided by the means
    thresholds = {
        "held_minus_hover": rule["planner_minus_hover"],
        "held_minus_best_baseline": rule["planner_minus_best_baseline"],
    }
    out["at_ci"], out["within_ci"] = ci_label(out["ci"], thresholds, out["ranked"])
    return out


HELD_FLOOR = "held"
"""The floors-file tag of a dynamic layout's held reference (:func:`held_floor_key`)."""


def held_floor_key(task: TaskSpec, layout: int, seed: int) -> str:
    """The floors-file key of a dynamic task's held reference on one (layout, seed): config hash,
    the planner's and re-planner's versions, layout, seed and evaluation episodes (a policy whose
    version changes may score otherwise, so its floor is another key)."""
    from uavrl.tasks.replan import REPLAN_VERSION

    return (
        f"{config_hash(task)}/planner{PLANNER_VERSION}-replan{REPLAN_VERSION}-{HELD_FLOOR}/"
        f"{int(layout)}/seed{int(seed)}/eval{task.eval_episodes}"
    )


def cached_held(task: TaskSpec, layout: int, seed: int, cache: dict[str, Any]) -> float | None:
    """The held reference of one (layout, seed) read from the plan cache alone: the best of every
    policy of :data:`NON_LEARNING` (and ``lookahead`` where cached), nothing computed; None when
    one of :data:`NON_LEARNING` is not cached."""
    from uavrl.experiments.board.references import dynamic_reference_key

    dyn = cache.get(dynamic_reference_key(task, layout, seed))
    if not isinstance(dyn, dict):
        return None
    values = [float(dyn[name]) for name in ("planner", "planner_static", "hover")]
    played_as = {
        "circle": "mec_hover",
        "greedy": "greedy",
        "random_walk": "random_walk",
        "hindsight": "hindsight",
    }
    for agent in played_as.values():
        entry = cache.get(played_key(task, agent, layout, seed))
        if not isinstance(entry, dict):
            return None
        values.append(float(entry["value"]))
    entry = cache.get(played_key(task, LOOKAHEAD, layout, seed))
    if isinstance(entry, dict):
        values.append(float(entry["value"]))
    return max(values)


def held_floors(
    tasks: Sequence[TaskSpec], cache: dict[str, Any], seeds: Sequence[int] = (0,)
) -> dict[str, float]:
    """floor key -> the held reference read from ``cache`` (:func:`cached_held`), for every
    evaluation layout and held-out standard-split layout of the dynamic ``tasks`` where it is cached."""
    from uavrl.experiments.board.references import is_dynamic

    from uavrl.tasks.registry import held_out_split

    out: dict[str, float] = {}
    for task in tasks:
        if not is_dynamic(task):
            continue
        layouts = dict.fromkeys([*task.eval_layouts, *held_out_split(task).eval_layouts])
        for layout in layouts:
            for seed in seeds:
                held = cached_held(task, layout, seed, cache)
                if held is not None:
                    out[held_floor_key(task, layout, seed)] = held
    return out


def held_floor_violations(
    tasks: Sequence[TaskSpec], cache: dict[str, Any], floors: dict[str, float]
) -> list[str]:
    """One line per held floor of the dynamic ``tasks`` (evaluation layouts and standard-split
    layouts, seed 0) that ``cache`` no longer meets: a policy's value missing, or the best of them
    below the floor (a lost look-ahead entry, a re-run that scored less); empty when all hold."""
    from uavrl.experiments.board.references import is_dynamic

    from uavrl.tasks.registry import held_out_split

    out = []
    for task in tasks:
        if not is_dynamic(task):
            continue
        for layout in dict.fromkeys([*task.eval_layouts, *held_out_split(task).eval_layouts]):
            key = held_floor_key(task, layout, 0)
            if key not in floors:
                continue
            held = cached_held(task, layout, 0, cache)
            if held is None:
                out.append(
                    f"{task.id} {layout}: a policy of the held reference is missing (floor {floors[key]:.4f})"
                )
            elif held < floors[key] - 1e-12:
                out.append(f"{task.id} {layout}: held reference {held:.4f} below its floor {floors[key]:.4f}")
    return out
