"""``uavrl bench --worlds``: every world batched, beside one deployment at a time, in one run.

For each task (the static paper task, walking users, aftershocks, the energy battery, all of them
at once, a new layout per episode) the same random actions are stepped

- one deployment at a time, the way these tasks ran before the batch took worlds: each copy its
  own :class:`~uavrl.engine.simulator.Simulator`, stepped by ``Simulator.step`` (the world's
  Python hooks) in a Python loop, with its resets, for a whole episode (so the aftershocks and the
  episode's end are in it; the baseline, on one core);
- by :class:`~uavrl.engine.batched.BatchedSimulator` over B copies, each with its own world and
  generator (the per-copy world change compiled where :mod:`uavrl.engine.batch_world` takes it),
  on 1 and 2 numba threads.

and, for the static batch, the bare compiled kernel of the batch before it took worlds (each
copy's ``episode_step_at`` in a ``prange``, no auto-reset, no world, no Python around it): an
upper bound of the old static batch, to read the new one's overhead against; and, for the dynamic
worlds, the batch of the revision before their Python path was cut (:data:`BEFORE`: the grown
areas, the failed-TBS configs and the group k-means computed afresh at every event and reset,
numba typing every world record) alternated with this checkout's round by round in two worker
processes (:mod:`uavrl.experiments.bench_paired`), where git has that revision.

Every rate is in UAV-steps per second (joint steps x UAVs), the best of a few alternated rounds;
the batched runs are long enough to hold every copy's episode end and reset. Written to
``docs/benchmarks-batched-worlds.md``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba.typed import List
from uavrl.experiments.bench import load_now, load_sentence, machine
from uavrl.experiments.bench_paired import WORLDS_JOB, paired_rates, round_ratios

from uavrl.core.io import atomic_write_text
from uavrl.engine.batched import BatchedSimulator, own_references
from uavrl.engine.profile import bare_static_batch
from uavrl.tasks.registry import get_task, make_simulator

TASKS = (
    "paper",
    "mobile-v1",
    "aftershock-v1",
    "aftershock-v2",
    "energy-v2",
    "disaster-v1",
    "disaster-v2",
    "generalize-v1",
)
"""The tasks timed, by versioned id (a bare family name follows its newest version, so a page
would change task when a version is added): the paper's static world, then every world of the
dynamic tasks and the per-episode layouts of ``generalize``."""

DYNAMIC = ("mobile-v1", "aftershock-v1", "energy-v2", "disaster-v1", "disaster-v2")
"""The tasks timed beside the revision :data:`BEFORE` too (each one it has under the same id)."""

BEFORE = "ea37566"
"""The revision before the batched disaster worlds' Python path was cut (the step of its copies'
events and resets); its energy-v2 and disaster-v2 copies did not yet price changes of velocity."""

FLOOR = 250_000.0
"""UAV-steps/s the dynamic worlds must reach batched at B >= 64 on 2 threads."""


def _loop_rate(task: str, copies: int, steps: int, seed: int = 0) -> float:
    """UAV-steps/s of ``copies`` lone simulators stepped one after the other (the baseline)."""
    sims = [make_simulator(task) for _ in range(copies)]
    n = sims[0].n_uavs
    actions = np.random.default_rng(seed).integers(0, 7, (steps, copies, n))
    for b, sim in enumerate(sims):
        sim.reset(seed=seed + b)
    for b, sim in enumerate(sims):  # warm-up: compile what the world's first changes need
        for a in actions[:5, b]:
            sim.step(a)
            if sim.done:
                sim.reset()
    t0 = time.perf_counter()
    for a in actions:
        for b, sim in enumerate(sims):
            sim.step(a[b])
            if sim.done:
                sim.reset()
    return steps * copies * n / (time.perf_counter() - t0)


def _batch(task: str, n_envs: int) -> BatchedSimulator:
    """B copies of ``task``'s training simulator, each its own world (and layout draws)."""
    return BatchedSimulator.for_training(make_simulator(task), n_envs, layout_per_episode=True)


def _batch_rates(batch: BatchedSimulator, steps: int, rounds: int, budget_s: float) -> dict[int, float]:
    """UAV-steps/s of ``batch.step`` on 1 and 2 threads, best of ``rounds`` alternated; a round
    stops after ``steps`` steps or ``budget_s`` seconds (the slow worlds)."""
    n_uavs = int(batch.n_uavs_each.sum())
    rng = np.random.default_rng(1)
    batch.reset(seed=0)
    warm = rng.integers(0, 7, (5, batch.n_envs, batch.n_uavs))
    for a in warm:
        batch.step(a)
    before = numba.get_num_threads()
    threads = sorted({1, min(2, before)})
    best = {t: 0.0 for t in threads}
    for _ in range(rounds):
        for t in threads:
            numba.set_num_threads(t)
            actions = rng.integers(0, 7, (steps, batch.n_envs, batch.n_uavs))
            t0 = time.perf_counter()
            done = 0
            for a in actions:
                batch.step(a)
                done += 1
                if time.perf_counter() - t0 > budget_s:
                    break
            best[t] = max(best[t], done * n_uavs / (time.perf_counter() - t0))
    numba.set_num_threads(before)
    return best


def _bare_rate(n_envs: int, steps: int, rounds: int) -> tuple[float, float]:
    """UAV-steps/s of :func:`uavrl.engine.profile.bare_static_batch` and of
    ``BatchedSimulator.step`` on 2 threads over the same B copies of paper, alternated round by
    round (the best of each)."""
    batch = _batch("paper", n_envs)
    batch.reset(seed=0)
    states = [s.backend.state for s in batch.simulators]
    model = List([own_references(s.model) for s in states])
    pos, ints, floats = (List([getattr(s, k) for s in states]) for k in ("positions", "ints", "floats"))
    n = batch.n_uavs
    actions = np.random.default_rng(3).integers(0, 7, (steps, n_envs, n))
    before = numba.get_num_threads()
    threads = min(2, before)
    numba.set_num_threads(threads)
    bare_static_batch(model, pos, actions[0], ints, floats, threads)
    batch.step(actions[0])
    bare = stepped = 0.0
    for _ in range(rounds):
        t0 = time.perf_counter()
        for a in actions:
            bare_static_batch(model, pos, a, ints, floats, threads)
        bare = max(bare, steps * n_envs * n / (time.perf_counter() - t0))
        t0 = time.perf_counter()
        for a in actions:
            batch.step(a)
        stepped = max(stepped, steps * n_envs * n / (time.perf_counter() - t0))
    numba.set_num_threads(before)
    return bare, stepped


def bench_worlds(
    n_envs: int = 64, steps: int = 330, loop_copies: int = 8, loop_steps: int = 310, rounds: int = 2
) -> list[dict[str, Any]]:
    """One row per task: the baseline loop, the batch on 1 and 2 threads (UAV-steps/s)."""
    rows = []
    for task in TASKS:
        print(f"  {task} ...", flush=True)
        t0 = time.perf_counter()
        batch = _batch(task, n_envs)
        build_s = time.perf_counter() - t0
        compiled = sum(1 for m in batch._world_mode if m)
        rates = _batch_rates(batch, steps, rounds, budget_s=12.0)
        loop = _loop_rate(task, loop_copies, loop_steps)
        rows.append(
            {
                "task": get_task(task).id,
                "loop": loop,
                "batch_1": rates[1],
                "batch_2": rates.get(2, float("nan")),
                "build_s": build_s,
                "compiled_worlds": compiled,
                "n_envs": n_envs,
                "uavs": batch.n_uavs,
            }
        )
    return rows


def before_rates(n_envs: int, steps: int, rounds: int, rev: str = BEFORE) -> dict[str, Any]:
    """The dynamic tasks' batch on 2 threads under this checkout and under revision ``rev``,
    alternated round by round (:func:`uavrl.experiments.bench_paired.paired_rates`)."""
    args = {"tasks": list(DYNAMIC), "n_envs": n_envs, "steps": steps, "threads": 2, "budget_s": 12.0}
    return paired_rates(WORLDS_JOB, args, rev, list(DYNAMIC), rounds)


def before_lines(res: dict[str, Any], n_envs: int) -> list[str]:
    """The paired table of the dynamic worlds (this checkout against revision ``res['rev']``)."""
    head = [f"## The dynamic worlds beside revision {res['rev']}, alternated round by round", ""]
    if res["skipped"]:
        return head + [f"Not timed: {res['skipped']}.", ""]
    lines = head + [
        f"`BatchedSimulator.step` at B = {n_envs} on 2 numba threads (UAV-steps/s, best round of "
        f"each) under this checkout and under revision {res['rev']} (before the copies' events and "
        "resets were cut: the grown areas, the failed-TBS configs and the group k-means computed "
        "afresh, numba typing every world record), two worker processes alternated round by round "
        "on the same actions, so both saw the same load; the last column counts the workers' CPU "
        "time instead of the wall clock (both threads; steadier where other jobs share the cores). "
        "That revision's energy-v2 and disaster-v2 "
        "copies did not price changes of velocity (a lone simulator's battery differed).",
        "",
        "| task | this checkout | revision before | ratio (best) | ratio per round | per CPU-second: "
        "this checkout, before, ratio |",
        "|---|---|---|---|---|---|",
    ]
    for task, (now, before) in res["best"].items():
        cpu_now, cpu_before = res["cpu"][task]
        cpu = f"{cpu_now:,.0f}, {cpu_before:,.0f}, {cpu_now / cpu_before:.2f}x"
        lines.append(
            f"| {get_task(task).id} | {now:,.0f} | {before:,.0f} | {now / before:.2f}x | "
            f"{round_ratios(res, task)} | {cpu} |"
        )
    return lines + [""]


def worlds_lines(rows: list[dict[str, Any]], bare: float, paired: float) -> list[str]:
    """The section's table and the floors' lines."""
    b = rows[0]["n_envs"]
    lines = [
        f"## Every world batched (B = {b}), beside one deployment at a time",
        "",
        "UAV-steps/s (joint steps x UAVs). The loop: lone simulators stepped one after the other "
        "by `Simulator.step` (the worlds' Python hooks), as these tasks ran before the batch took "
        "worlds. The batch: `BatchedSimulator.for_training(sim, B, layout_per_episode=True)`, each "
        "copy its own world and generator, the per-copy world change compiled where "
        "`uavrl.engine.batch_world` takes it (copies whose world it took: the column).",
        "",
        "| task | one at a time | batch, 1 thread | batch, 2 threads | vs one at a time | world compiled |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['task']} | {r['loop']:,.0f} | {r['batch_1']:,.0f} | {r['batch_2']:,.0f} | "
            f"{r['batch_2'] / r['loop']:.1f}x | {r['compiled_worlds']} of {r['n_envs']} |"
        )
    static = rows[0]
    lines += [
        "",
        f"The bare compiled kernel of the static batch before it took worlds (`episode_step_at` "
        f"per copy in a `prange`, 2 threads, no auto-reset, no world, no Python around it): "
        f"{bare:,.0f} UAV-steps/s; `BatchedSimulator.step` on the same copies, alternated with it "
        f"round by round: {paired:,.0f} ({paired / bare:.2f}x of it; below 1, the share of a step "
        "that the batch adds around the kernel: its auto-reset, the world checks, the outcome arrays).",
        "",
        "| floor | measured (2 threads) | baseline in the same run |",
        "|---|---|---|",
        f"| static batch at B = {b} >= 1,000,000 UAV-steps/s | {static['batch_2']:,.0f}; paired with "
        f"the bare kernel {paired:,.0f} | bare kernel {bare:,.0f}; one at a time {static['loop']:,.0f} |",
    ]
    for r in rows[1:]:
        if r["task"].startswith("generalize"):
            continue
        ok = "met" if r["batch_2"] >= FLOOR else "NOT met"
        lines.append(
            f"| {r['task']} batched at B = {b} >= {FLOOR:,.0f} UAV-steps/s ({ok}) | {r['batch_2']:,.0f} | "
            f"one at a time {r['loop']:,.0f} |"
        )
    return lines


def run_worlds_bench(quick: bool = False, out: Path | None = None) -> str:
    """Run the section, print it and write it to ``out``."""
    if out is None:
        out = Path("runs/bench-worlds-quick.md") if quick else Path("docs/benchmarks-batched-worlds.md")
    n_envs = 16 if quick else 64
    load_start = load_now()
    print("every world batched ...", flush=True)
    rows = bench_worlds(n_envs, 40 if quick else 330, 4, 10 if quick else 310, 1 if quick else 2)
    bare, paired = _bare_rate(n_envs, 40 if quick else 300, 1 if quick else 3)
    print(f"the dynamic worlds beside revision {BEFORE} ...", flush=True)
    before = before_rates(n_envs, 40 if quick else 330, 1 if quick else 3)
    lines = [
        "# Benchmarks: every world batched",
        "",
        f"Written by `uavrl bench --worlds{' --quick' if quick else ''}` on {time.strftime('%Y-%m-%d')}. "
        f"Machine: {machine()}; numba threading layer {numba.threading_layer()}. "
        + load_sentence(load_start, load_now()),
        "",
        *worlds_lines(rows, bare, paired),
        "",
        *before_lines(before, n_envs),
    ]
    text = "\n".join(lines)
    print(text)
    atomic_write_text(out, text + "\n")
    print(f"written to {out}")
    return text
