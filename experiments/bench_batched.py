"""``uavrl bench --batched``: the batched simulator and the spatial backend, each beside its baseline.

Sections (the baseline is always timed in the same run, so ratios hold on a loaded machine):

1. paper scale: one deployment per call (``Simulator.step``) against the batch (B deployments in
   one compiled call) on 1 and 2 threads, and B = 1 against the plain numpy reference;
2. 40,000 UEs x 128 UAVs: the fast backend against the spatial backend, exact and with the
   interference cutoff, with the SINR and served-count error the cutoff costs;
3. fixed density (UEs, TBS cells and UAVs grown together): the spatial backend with the cutoff,
   time per UAV-step from 8 to 512 UAVs and its fitted growth exponent;
4. SB3 PPO's transitions per second on the one-deployment VecEnv and on the batched VecEnv, and
   the native MAPPO (``agents/mappo.py``) on the batched simulator, timed in the same run.

Written to ``docs/benchmarks-batched.md``.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from numba.typed import List
from uavrl.experiments.bench import fit_exponent, kmeans_deployment, machine

from uavrl.core.config import preset
from uavrl.core.io import atomic_write_text
from uavrl.engine import profile
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.simulator import Simulator
from uavrl.engine.spatial import SpatialBackend, rebuild
from uavrl.world.deployment import Deployment, plan_deployment
from uavrl.world.scenario import make_scenario

CUTOFF_M = 4000.0
"""The interference cutoff of the fixed-density scaling (m)."""

BATCH_ROUNDS = 7
"""Rounds of each batch rate (1 and 2 threads alternated, the best of each kept): the machine is
shared, and its speed moves between rounds by more than the effects measured."""

CUTOFFS_M = [2000.0, 4000.0, 6000.0]
"""The cutoffs timed at 40,000 UEs x 128 UAVs, each with the error it costs."""


def _rate(fn, units: float, repeats: int = 3) -> float:
    """Median over ``repeats`` of units / s of ``fn()`` (after one warm-up call)."""
    fn()
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        rates.append(units / (time.perf_counter() - t0))
    return float(np.median(rates))


def _sim_loop(sim: Simulator, actions: np.ndarray):
    def run() -> None:
        sim.reset(seed=0)
        for a in actions:
            sim.step(a)
            if sim.done:
                sim.reset()

    return run


# ----------------------------------------------------------------------------- 1
def bench_row_free(n_envs: int, joint_steps: int, repeats: int = 5) -> dict[str, float]:
    """UAV-steps/s of the batch's per-deployment kernel on rows (before) and row-free (now).

    One thread, B copies of paper, the two alternated and the best of ``repeats`` kept: the
    before/after of the batched step's evaluation in one run.
    """
    batch = BatchedSimulator.copies(n_envs, preset("paper"))
    batch.reset(seed=0)
    on_rows, row_free = profile.batch_kernels(batch.simulators)
    n = batch.n_uavs
    actions = np.random.default_rng(3).integers(0, 7, (joint_steps, n_envs, n))
    on_rows(actions[0])
    row_free(actions[0])
    rows, free = [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for a in actions:
            on_rows(a)
        rows.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        for a in actions:
            row_free(a)
        free.append(time.perf_counter() - t0)
    units = joint_steps * n_envs * n
    return {"rows": units / min(rows), "row_free": units / min(free)}


@numba.njit(parallel=True)  # not cached: a few lines, compiled in well under a second
def _ceiling_kernel(n, out):
    """Pure arithmetic, one independent chain per parallel iteration (no memory traffic)."""
    for c in numba.prange(out.shape[0]):
        s = 0.0
        x = 1.0 + c
        for _ in range(n):
            x = x * 1.0000001 + 1e-9
            s += x
        out[c] = s


def machine_ceiling(repeats: int = 5) -> tuple[float, float]:
    """Speed-up of 2 threads over 1 on work that shares nothing (the machine's own ceiling), and
    the time (us) of one parallel launch that does nothing (2 threads, the threading layer's cost)."""
    threads = numba.get_num_threads()
    out = np.zeros(2)
    numba.set_num_threads(min(2, threads))
    _ceiling_kernel(1, out)
    calls = 2000
    t0 = time.perf_counter()
    for _ in range(calls):
        _ceiling_kernel(1, out)
    launch_us = (time.perf_counter() - t0) / calls * 1e6
    best = {}
    for t in sorted({1, min(2, threads)}):
        numba.set_num_threads(t)
        _ceiling_kernel(1000, out)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            _ceiling_kernel(20_000_000, out)
            times.append(time.perf_counter() - t0)
        best[t] = min(times)
    numba.set_num_threads(threads)
    return best[1] / best.get(2, float("nan")), launch_us


def _batch_rates(
    batch: BatchedSimulator, actions: np.ndarray, threads: list[int], rounds: int, shared_record: bool = False
) -> dict[int, float]:
    """UAV-steps/s of ``batch.step`` (or, with ``shared_record``, of its parallel kernel on one
    model record repeated B times: the batch before each deployment got its own), best of
    ``rounds`` alternated over ``threads``."""
    b_count, n = actions.shape[1], actions.shape[2]
    units = actions.shape[0] * b_count * n
    if shared_record:
        args = list(batch._kernel_args(actions[0]))
        # every kernel copy reads one model record (its arrays' reference counts shared)
        args[0] = List([batch.simulators[0].backend.model] * len(batch._kernel_rows))
        buffer = args[4]  # the actions, after (models, rows, states, worlds)

        def run() -> None:
            args[-1] = numba.get_num_threads()
            kernel = batch._step_parallel
            call = tuple(args)
            for a in actions:
                buffer[...] = a
                kernel(*call)
    else:

        def run() -> None:
            for a in actions:
                batch.step(a)

    before = numba.get_num_threads()
    best = {t: 0.0 for t in threads}
    for _ in range(rounds):
        for t in threads:
            numba.set_num_threads(t)
            run()  # warm-up (and, the first time, the compilation)
            t0 = time.perf_counter()
            run()
            best[t] = max(best[t], units / (time.perf_counter() - t0))
    numba.set_num_threads(before)
    return best


def bench_paper_batch(
    n_envs: int, steps: int, rounds: int = BATCH_ROUNDS, large_envs: int = 256
) -> dict[str, float]:
    """UAV-steps/s: one deployment per call, the batch on 1 and 2 threads (B = ``n_envs`` and
    ``large_envs``), the batch before a model record per deployment, B = 1, the reference."""
    cfg = preset("paper")
    rng = np.random.default_rng(0)
    single = Simulator(cfg, 0, record_trajectory=False)
    n = single.n_uavs
    one_actions = rng.integers(0, 7, (steps, n))
    single_rate = _rate(_sim_loop(single, one_actions), steps * n)
    ref = Simulator(deployment=single.deployment, backend="reference", record_trajectory=False)
    ref_steps = max(steps // 40, 100)
    ref_rate = _rate(_sim_loop(ref, one_actions[:ref_steps]), ref_steps * n)
    threads = sorted({1, min(2, numba.get_num_threads())})

    out: dict[str, float] = {"n_envs": n_envs, "large_envs": large_envs, "uavs": n}
    for key, b_count in (("batch", n_envs), ("large", large_envs)):
        batch = BatchedSimulator.copies(b_count, cfg)
        batch.reset(seed=0)
        actions = rng.integers(0, 7, (max(steps // b_count, 20), b_count, n))
        rates = _batch_rates(batch, actions, threads, rounds)
        out[f"{key}_1_thread"] = rates[1]
        out[f"{key}_2_threads"] = rates.get(2, float("nan"))
        out[f"{key}_efficiency"] = out[f"{key}_2_threads"] / (2 * rates[1])
        if key == "batch":
            batch.reset(seed=0)
            shared = _batch_rates(batch, actions, threads, rounds, shared_record=True)
            out["shared_1_thread"] = shared[1]
            out["shared_2_threads"] = shared.get(2, float("nan"))
    out["batch_2_threads_best"] = max(out["batch_2_threads"], out["large_2_threads"])

    b1 = BatchedSimulator.copies(1, cfg)
    b1.reset(seed=0)
    b1_actions = rng.integers(0, 7, (steps, 1, n))
    threads_before = numba.get_num_threads()
    numba.set_num_threads(1)

    def one_batch() -> None:
        for a in b1_actions:
            b1.step(a)

    b1_rate = _rate(one_batch, steps * n)
    numba.set_num_threads(threads_before)
    ceiling, launch_us = machine_ceiling()
    out.update(
        single_uav_steps_per_s=single_rate,
        reference_uav_steps_per_s=ref_rate,
        b1_uav_steps_per_s=b1_rate,
        ceiling=ceiling,
        launch_us=launch_us,
        efficiency=out["batch_efficiency"],
        batch_1_thread=out["batch_1_thread"],
        batch_2_threads=out["batch_2_threads"],
    )
    return out


# ----------------------------------------------------------------------------- 2
def cutoff_error(exact: Simulator, cut: Simulator, positions: list[np.ndarray]) -> dict[str, float]:
    """SINR and served-count error of ``cut`` (cutoff) against ``exact`` at the same positions."""
    rel, served_exact, served_diff = [], 0, 0
    for pos in positions:
        exact.set_positions(pos)
        cut.set_positions(pos)
        owner, sinr_exact = exact.backend.target_sinr()
        _, sinr_cut = cut.backend.target_sinr()
        ok = owner >= 0
        rel.append((sinr_cut[ok] - sinr_exact[ok]) / sinr_exact[ok])
        served_exact += int(exact.served.sum())
        served_diff += int(np.abs(cut.served - exact.served).sum())
    r = np.concatenate(rel) if rel else np.zeros(1)
    return {
        "sinr_rel_median": float(np.median(r)),
        "sinr_rel_p99": float(np.quantile(r, 0.99)),
        "sinr_rel_max": float(r.max()),
        "served_error": served_diff / max(served_exact, 1),
        "served_exact": served_exact,
        "served_diff": served_diff,
    }


def incremental(deployment: Deployment, grid, masks) -> SpatialBackend:
    """The spatial backend with its incremental strategy (the totals kept by moved UAVs' updates)."""
    return SpatialBackend(deployment, grid, masks, strategy="incremental")


def target_by_target(deployment: Deployment, grid, masks) -> SpatialBackend:
    """The pruned strategy deciding every target alone, as before the chunks (the before row)."""
    return SpatialBackend(deployment, grid, masks, chunks=False)


def bench_large(n_users: int, n_uavs: int, steps: int, cutoffs: list[float]) -> dict[str, Any]:
    """Steps/s at ``n_users`` x ``n_uavs``: fast, spatial exact, spatial with each cutoff; its error."""
    dep = kmeans_deployment(n_users, n_uavs)
    sims = {
        "fast": Simulator(deployment=dep, record_trajectory=False),
        "spatial_exact": Simulator(deployment=dep, backend="spatial", record_trajectory=False),
        "incremental_exact": Simulator(deployment=dep, backend=incremental, record_trajectory=False),
    }
    for r in cutoffs:
        cfg = dep.scenario.config.with_overrides({"channel.interference_range_m": r})
        cut = dataclasses.replace(dep, scenario=dataclasses.replace(dep.scenario, config=cfg))
        sims[f"cutoff_{r:.0f}"] = Simulator(deployment=cut, backend="spatial", record_trajectory=False)
        sims[f"incremental_{r:.0f}"] = Simulator(deployment=cut, backend=incremental, record_trajectory=False)
        sims[f"alone_{r:.0f}"] = Simulator(deployment=cut, backend=target_by_target, record_trajectory=False)
    rng = np.random.default_rng(0)
    out: dict[str, Any] = {"users": n_users, "targets": dep.n_targets, "uavs": n_uavs, "errors": {}}
    for name, sim in sims.items():
        k = steps if name.startswith(("cutoff", "alone")) or name == "spatial_exact" else max(steps // 10, 20)
        actions = rng.integers(0, 7, (k, n_uavs))
        out[name] = _rate(_sim_loop(sim, actions), k, repeats=3)
    positions = [sims["fast"].sample_start(rng) for _ in range(10)]
    for r in cutoffs:
        out["errors"][r] = cutoff_error(sims["spatial_exact"], sims[f"cutoff_{r:.0f}"], positions)
    return out


class RebuildOnChange(SpatialBackend):
    """The spatial backend as it was: every world change rebuilt the model, its power table and
    ring bounds, and the kept totals from scratch (for the before row)."""

    def update_world(self, change, masks) -> None:  # noqa: ANN001 (the base class's signature)
        self._build(change.deployment, self._grid, masks)
        rebuild(self.model, self.index, self._state)


def bench_spatial_walking(steps: int, repeats: int = 3) -> dict[str, float]:
    """Steps/s where users walk (a world change every step): fast, spatial, spatial as it was."""
    cfg = preset("paper").with_overrides(
        {"mobility.user_model": "random_waypoint", "world.step_duration_s": 4.0}
    )
    fast = Simulator(cfg, 0, record_trajectory=False)
    sims = {
        "fast": fast,
        "spatial": Simulator(deployment=fast.deployment, backend="spatial", record_trajectory=False),
        "spatial_before": Simulator(
            deployment=fast.deployment, backend=RebuildOnChange, record_trajectory=False
        ),
    }
    actions = np.random.default_rng(2).integers(0, 7, (steps, fast.n_uavs))
    out = {}
    for name, sim in sims.items():
        k = steps if name != "spatial_before" else max(steps // 20, 20)
        out[name] = _rate(_sim_loop(sim, actions[:k]), k, repeats)
    return out


# ----------------------------------------------------------------------------- 3
def density_config(n_cells_side: int, cutoff_m: float):
    """The paper's density on an n x n grid of TBS cells: 100 UEs per TBS, a checkerboard crashed."""
    states = tuple(int((i + j) % 2 == 1) for i in range(n_cells_side) for j in range(n_cells_side))
    return preset("paper").with_overrides(
        {
            "tbs.rows": n_cells_side,
            "tbs.cols": n_cells_side,
            "tbs.states": states,
            "users.n_users": 100 * n_cells_side**2,
            "channel.interference_range_m": cutoff_m,
        }
    )


def bench_density(sides: list[int], steps: int) -> list[dict[str, Any]]:
    """Time per UAV-step of the spatial backend with the cutoff at fixed density."""
    rows = []
    for side in sides:
        cfg = density_config(side, CUTOFF_M)
        dep = plan_deployment(make_scenario(cfg, 0))
        sim = Simulator(deployment=dep, backend="spatial", record_trajectory=False)
        n = sim.n_uavs
        k = max(steps // max(n // 8, 1), 50)
        actions = np.random.default_rng(0).integers(0, 7, (k, n))
        rate = _rate(_sim_loop(sim, actions), k)
        rows.append(
            {
                "side": side,
                "users": sim.scenario.n_users,
                "targets": sim.n_targets,
                "uavs": n,
                "steps_per_s": rate,
                "us_per_uav_step": 1e6 / (rate * n),
            }
        )
    return rows


# ----------------------------------------------------------------------------- 4
def bench_sb3_ppo(n_envs: int, timesteps: int) -> dict[str, float]:
    """SB3 PPO transitions/s on the one-deployment VecEnv and on the batched VecEnv (same PPO)."""
    from stable_baselines3 import PPO

    from uavrl.envs.sb3_vecenv import UAVVecEnv

    cfg = preset("paper")
    out = {}
    for name, venv in (
        ("one", UAVVecEnv(Simulator(cfg, 0, record_trajectory=False))),
        ("batched", UAVVecEnv(BatchedSimulator.copies(n_envs, cfg))),
    ):
        n_steps = max(timesteps // venv.num_envs, 16)
        model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=1, seed=0, device="cpu")
        model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up, as MAPPO's first rollout
        before, t0 = model.num_timesteps, time.perf_counter()
        model.learn(total_timesteps=n_steps * venv.num_envs, reset_num_timesteps=False)
        out[name] = (model.num_timesteps - before) / (time.perf_counter() - t0)
    return out


MAPPO_PARAMS = {"observation": "position", "update_epochs": 1, "minibatches": 4, "anneal_lr": False}
"""MAPPO's settings in the side-by-side timing (one update epoch, as SB3 PPO's n_epochs = 1 here)."""


def bench_mappo(n_envs: int, rollouts: int) -> dict[str, float]:
    """MAPPO transitions/s (UAV-steps, rollout and update) on ``n_envs`` batched copies of paper."""
    from uavrl.agents import registry

    sim = Simulator(preset("paper"), 0, record_trajectory=False)
    world = functools.partial(Simulator, preset("paper"), 0, record_trajectory=False)
    agent = registry.make_barred("mappo", world, {**MAPPO_PARAMS, "n_envs": n_envs}, 0)
    agent.learn(1)  # the first rollout starts the copies; timed from the next one
    before, t0 = agent.env_steps, time.perf_counter()
    while agent.env_steps - before < rollouts * n_envs * sim.config.uav.battery_steps:
        agent.learn(agent.episode + 1)
    return {"transitions_per_s": (agent.env_steps - before) * sim.n_uavs / (time.perf_counter() - t0)}


# ----------------------------------------------------------------------------- report
def batch_rows(paper: dict[str, float]) -> list[str]:
    """Table rows of the batch at both sizes, on 1 and 2 threads, against one deployment per call."""
    rows = []
    for key, size in (("batch", paper["n_envs"]), ("large", paper["large_envs"])):
        for label, col in (("1 thread", f"{key}_1_thread"), ("2 threads", f"{key}_2_threads")):
            rate = paper[col]
            rows.append(
                f"| batch B = {size:.0f}, {label} | {rate:,.0f} | "
                f"{rate / paper['single_uav_steps_per_s']:.1f}x |"
            )
    return rows


def run_batched_bench(quick: bool = False, out: Path | None = None) -> str:
    """Run the sections, print the report and write it to ``out``."""
    if out is None:
        out = Path("runs/bench-batched-quick.md") if quick else Path("docs/benchmarks-batched.md")
    n_envs = 64
    print("paper scale, batched ...", flush=True)
    paper = bench_paper_batch(n_envs, 5_000 if quick else 40_000)
    kernel = bench_row_free(n_envs, 50 if quick else 300)
    print("40,000 UEs x 128 UAVs ...", flush=True)
    big = bench_large(4_000 if quick else 40_000, 32 if quick else 128, 100 if quick else 400, CUTOFFS_M)
    print("fixed density ...", flush=True)
    sides = [2, 4] if quick else [2, 4, 8, 16]
    dens = bench_density(sides, 200 if quick else 1000)
    walking = bench_spatial_walking(100 if quick else 1000)
    print("SB3 PPO and MAPPO ...", flush=True)
    ppo = bench_sb3_ppo(n_envs, 2_048 if quick else 16_384)
    mappo = bench_mappo(8 if quick else n_envs, 1 if quick else 2)

    n_axis = [r["uavs"] for r in dens]
    exponent = fit_exponent(n_axis, [r["us_per_uav_step"] for r in dens]) if len(dens) > 1 else float("nan")
    lines = [
        "# Benchmarks: batched simulation and the spatial backend",
        "",
        f"Written by `uavrl bench --batched{' --quick' if quick else ''}` on {time.strftime('%Y-%m-%d')}. "
        f"Machine: {machine()}; numba threading layer {numba.threading_layer()}.",
        "Every baseline is timed in the same run as what it is compared with; the machine is shared, "
        "so absolute rates move between runs and the ratios are what to read.",
        "",
        f"## Paper scale ({paper['uavs']} UAVs, 200 targets): one deployment per call against a batch "
        f"of B = {paper['n_envs']}",
        "",
        "| how | UAV-steps/s | vs one deployment per call |",
        "|---|---|---|",
        f"| `Simulator.step`, one deployment per call | {paper['single_uav_steps_per_s']:,.0f} | 1.0x |",
        *batch_rows(paper),
        f"| batch B = {paper['n_envs']}, 2 threads, one model record shared by all (the kernel before; "
        f"no Python around it) | {paper['shared_2_threads']:,.0f} | "
        f"{paper['shared_2_threads'] / paper['single_uav_steps_per_s']:.1f}x |",
        f"| batch B = 1 (1 thread) | {paper['b1_uav_steps_per_s']:,.0f} | "
        f"{paper['b1_uav_steps_per_s'] / paper['single_uav_steps_per_s']:.1f}x |",
        f"| reference backend (plain numpy), one per call | {paper['reference_uav_steps_per_s']:,.0f} | "
        f"{paper['reference_uav_steps_per_s'] / paper['single_uav_steps_per_s']:.2f}x |",
        "",
        f"Parallel efficiency 1 -> 2 threads: {paper['batch_efficiency']:.0%} at B = {paper['n_envs']}, "
        f"{paper['large_efficiency']:.0%} at B = {paper['large_envs']}; the machine's own ceiling (pure "
        f"arithmetic, nothing shared): {paper['ceiling']:.2f}x, {paper['ceiling'] / 2:.0%}. "
        f"Each batch rate is the best of {BATCH_ROUNDS} rounds, 1 and 2 threads alternated. "
        "The shared record row is the batch as it was: "
        f"every thread took references to one model's arrays, and their atomic reference counts "
        f"contended for the same cache lines ({paper['shared_2_threads'] / paper['shared_1_thread']:.2f}x "
        f"from 1 to 2 threads there). One parallel launch that does nothing costs "
        f"{paper['launch_us']:.0f} us here (numba's {numba.threading_layer()} layer; `uavrl.core.threads` "
        "picks tbb where it loads: workqueue wakes its worker each call, 20-34 us on this machine), "
        f"against about {1e6 * paper['n_envs'] * paper['uavs'] / paper['batch_2_threads']:.0f} us "
        f"for a B = {paper['n_envs']} step: a larger B spreads it. B = 1 against the plain numpy reference: "
        f"{paper['b1_uav_steps_per_s'] / paper['reference_uav_steps_per_s']:.0f}x.",
        "",
        f"The batch's per-deployment kernel, B = {n_envs}, one thread, alternated (best of 5): on power "
        f"rows (`episode_step`, the batch before its row-free evaluation) {kernel['rows']:,.0f} UAV-steps/s; "
        f"row-free (`episode_step_at`, gathers at associated targets only) {kernel['row_free']:,.0f} "
        f"({kernel['row_free'] / kernel['rows']:.2f}x).",
        "",
        f"## {big['users']:,} UEs ({big['targets']:,} targets) x {big['uavs']} UAVs",
        "",
        "| backend | steps/s | vs fast |",
        "|---|---|---|",
        f"| fast (every UAV x target, today's path) | {big['fast']:,.1f} | 1.0x |",
        f"| spatial, exact, incremental totals (before) | {big['incremental_exact']:,.1f} | "
        f"{big['incremental_exact'] / big['fast']:.1f}x |",
        f"| spatial, exact, pruned by bounds (now) | {big['spatial_exact']:,.1f} | "
        f"{big['spatial_exact'] / big['fast']:.1f}x |",
        *[
            row
            for r in CUTOFFS_M
            for row in (
                f"| spatial, cutoff {r:.0f} m, incremental (before) | {big[f'incremental_{r:.0f}']:,.1f} | "
                f"{big[f'incremental_{r:.0f}'] / big['fast']:.1f}x |",
                f"| spatial, cutoff {r:.0f} m, pruned target by target (before) | "
                f"{big[f'alone_{r:.0f}']:,.1f} | {big[f'alone_{r:.0f}'] / big['fast']:.1f}x |",
                f"| spatial, cutoff {r:.0f} m, pruned by chunks, then by target (now) | "
                f"{big[f'cutoff_{r:.0f}']:,.1f} | {big[f'cutoff_{r:.0f}'] / big['fast']:.1f}x |",
            )
        ],
        "",
        "Both strategies serve exactly as the fast path without a cutoff, and as a brute force of "
        "the cutoff's definition with one (tests). Pruned: each target's interference "
        "from the UAVs near its cell, nearest first, is a lower bound; with a cutoff those are every "
        "UAV within R, so it is the sum; without one, every other UAV at its distance ring's upper "
        "or lower bound (over the whole cell, then for the target alone) brackets the sum, and only "
        "the targets the bounds cannot decide are summed in full (`uavrl.engine.spatial.evaluate_pruned`). "
        "With a cutoff, a cell's targets are first bounded by chunks (one UAV's targets in a compact "
        "box, most ruled out whole), and each other target's sum is closed from both sides by its "
        "chunk's bounds of the UAVs not yet summed (`uavrl.engine.spatial.decide_cells`). "
        "Above 5,000 targets the cells are shared out between the threads, in one compiled call a "
        "step.",
        "",
        "What each cutoff costs, over 10 random joint positions (dropping interference only raises SINR):",
        "",
        "| cutoff | SINR rel. error, median | 99th pct | max | served counts that differ |",
        "|---|---|---|---|---|",
        *[
            f"| {r:.0f} m | {e['sinr_rel_median']:.2e} | {e['sinr_rel_p99']:.2e} | {e['sinr_rel_max']:.2e} | "
            f"{e['served_diff']} of {e['served_exact']} ({e['served_error']:.2%}) |"
            for r, e in big["errors"].items()
        ],
        "",
        f"## Fixed density, cutoff {CUTOFF_M:.0f} m (spatial backend)",
        "",
        "TBS grid n x n cells of 5200 m, 100 UEs per TBS, a checkerboard of crashed TBSs; UAVs from "
        "the paper's clustering.",
        "",
        "| cells | UEs | targets | UAVs | steps/s | us per UAV-step |",
        "|---|---|---|---|---|---|",
        *[
            f"| {r['side']}x{r['side']} | {r['users']:,} | {r['targets']:,} | {r['uavs']} | "
            f"{r['steps_per_s']:,.1f} | {r['us_per_uav_step']:.2f} |"
            for r in dens
        ],
        "",
        f"Fitted growth of the time per UAV-step: ~ UAVs^{exponent:.2f}.",
        "",
        "## Where users walk (a world change every step)",
        "",
        "Paper preset, random-waypoint survivors, 4 s steps; `Simulator.step` with resets.",
        "",
        "| backend | steps/s | vs fast |",
        "|---|---|---|",
        f"| fast | {walking['fast']:,.0f} | 1.0x |",
        f"| spatial, every change rebuilt from scratch (before) | {walking['spatial_before']:,.1f} | "
        f"{walking['spatial_before'] / walking['fast']:.3f}x |",
        f"| spatial, the model updated and the ring bounds kept (now) | {walking['spatial']:,.0f} | "
        f"{walking['spatial'] / walking['fast']:.2f}x |",
        "",
        "## Training on the paper task, transitions (UAV-steps) per second",
        "",
        "SB3 PPO: n_epochs = 1, batch 256, position observations. MAPPO (`agents/mappo.py`): "
        f"`{MAPPO_PARAMS}`, a rollout of battery_steps joint steps per update.",
        "",
        "| learner | transitions/s | vs SB3 PPO, one deployment per call |",
        "|---|---|---|",
        "| SB3 PPO, one deployment per call (`UAVVecEnv` of one simulator, 8 sub-envs) | "
        f"{ppo['one']:,.0f} | 1.0x |",
        f"| SB3 PPO, batched (`UAVVecEnv` of a batch, {n_envs} x 8 sub-envs) | {ppo['batched']:,.0f} | "
        f"{ppo['batched'] / ppo['one']:.1f}x |",
        f"| MAPPO on the batched simulator (B = {8 if quick else n_envs}) | "
        f"{mappo['transitions_per_s']:,.0f} | {mappo['transitions_per_s'] / ppo['one']:.1f}x |",
        "",
        f"MAPPO against SB3 PPO on the batched VecEnv: {mappo['transitions_per_s'] / ppo['batched']:.1f}x.",
        "",
        "## The floors of this run (each figure beside its baseline, from the tables above)",
        "",
        "| floor | measured | baseline in the same run |",
        "|---|---|---|",
        f"| batch B >= 64, 2 threads >= 1,000,000 UAV-steps/s | "
        f"B = {paper['n_envs']}: {paper['batch_2_threads']:,.0f}; B = {paper['large_envs']}: "
        f"{paper['large_2_threads']:,.0f} | one per call {paper['single_uav_steps_per_s']:,.0f} |",
        f"| parallel efficiency 1 -> 2 threads >= 80% | B = {paper['n_envs']}: "
        f"{paper['batch_efficiency']:.0%}; B = {paper['large_envs']}: {paper['large_efficiency']:.0%} | "
        f"machine ceiling {paper['ceiling'] / 2:.0%} |",
        f"| B = 1 >= 10x plain numpy | "
        f"{paper['b1_uav_steps_per_s'] / paper['reference_uav_steps_per_s']:.1f}x | "
        f"reference {paper['reference_uav_steps_per_s']:,.0f} UAV-steps/s |",
        f"| {big['users']:,} x {big['uavs']} exact >= 5x the fast path | "
        f"{big['spatial_exact'] / big['fast']:.1f}x ({big['spatial_exact']:,.1f} steps/s) | "
        f"fast {big['fast']:,.1f} steps/s |",
        f"| {big['users']:,} x {big['uavs']} with the cutoff >= 2,000 steps/s | "
        + ", ".join(f"{r:.0f} m: {big[f'cutoff_{r:.0f}']:,.1f}" for r in CUTOFFS_M)
        + f" | fast {big['fast']:,.1f} steps/s |",
        f"| fixed density: time per UAV-step <= UAVs^0.2 | UAVs^{exponent:.2f} | "
        f"{dens[0]['us_per_uav_step']:.2f} us at {dens[0]['uavs']} UAVs |",
        f"| MAPPO >= 5x SB3 PPO | {mappo['transitions_per_s'] / ppo['one']:.1f}x (one per call), "
        f"{mappo['transitions_per_s'] / ppo['batched']:.1f}x (batched VecEnv) | "
        f"SB3 {ppo['one']:,.0f} / {ppo['batched']:,.0f} transitions/s |",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    atomic_write_text(out, text + "\n")
    print(f"written to {out}")
    return text
