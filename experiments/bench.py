"""``uavrl bench``: the speed of the fast path, always beside the readable reference, in one run.

Sections (every time is a median over repeats, on one core):

1. network evaluation for one joint position: reference ``evaluate_network`` vs fast path;
2. the whole simulator step (actions, bounds, collisions, evaluation, reward), random actions:
   ``Simulator.step`` on both backends, and the compiled step called directly;
3. where the fast step's time goes (moves, power rows, evaluation), a profile by parts;
4. the paper's full tabular training (10000 episodes, one seed) and two seeds on two cores, with
   peak memory and the Q-tables' size;
5. SB3 DQN and PPO: the environment's share of ``learn()`` time;
6. growth: the step at 400 / 4000 / 40000 UEs and 8 / 32 / 128 UAVs, fitted exponents, memory;
7. world dynamics; 8. the step with each channel model (``bench_channels``);
9. the single step (B = 1) beside the code before the batch-first engine (:data:`PRE_CHANGE`), the
   two alternated round by round in worker processes (``bench_paired``).

The table is printed and written, with the machine's description, to ``docs/benchmarks.md``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numba
import numpy as np
from uavrl.experiments.bench_channels import channel_section
from uavrl.experiments.bench_dynamics import dynamics_section
from uavrl.experiments.bench_paired import SINGLE_STEP_JOB, paired_rates, round_ratios
from uavrl.experiments.bench_timing import steps_per_s

from uavrl.core.config import preset
from uavrl.core.geometry import minimal_enclosing_circle
from uavrl.core.io import atomic_write_text
from uavrl.engine import profile
from uavrl.engine.reference import evaluate_network
from uavrl.engine.simulator import Simulator
from uavrl.world.deployment import Deployment, plan_deployment
from uavrl.world.scenario import make_scenario

PRE_CHANGE = "af75a5b"
"""The last revision before the batch-first engine (the flat module layout, a static-only batch
beside the simulator): the single step's pre-change reference."""
PRE_OPTIONS = "4a54c6f"
"""The last revision before the channel options (``channel.a2g_shadowing``, then the backhaul
condition): the single step beside it is what the options cost while off (their fields in the
compiled model, their checks in the step)."""
OPTIONS_LABEL = "before the channel options: what they cost while off"


def median_time(fn: Callable[[], Any], repeats: int = 5, number: int = 1) -> float:
    """Median over ``repeats`` of the mean time of ``number`` calls (seconds)."""
    fn()  # warm up (compilation, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - t0) / number)
    return float(np.median(times))


def load_now() -> float | None:
    """The 1-minute load average (runnable processes), or None where the OS has none."""
    try:
        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def load_sentence(start: float | None, end: float | None) -> str:
    """One sentence of the load measured at the start and the end of a bench run."""
    if start is None or end is None:
        return "The load during the run was not measurable here; compare ratios within the table."
    busy = (
        "other jobs shared the machine"
        if max(start, end) > 0.5 * (os.cpu_count() or 1) + 0.5
        else ("the machine was nearly idle")
    )
    return (
        f"1-minute load average {start:.1f} at the start and {end:.1f} at the end on "
        f"{os.cpu_count()} logical cores ({busy}); every baseline is timed in the same run, so the "
        "ratios are what to compare across machines, not the absolute rates."
    )


def machine() -> str:
    """A one-paragraph description of this machine and the library versions."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} logical cores, {platform.system()} {platform.release()}; "
        f"Python {platform.python_version()}, numpy {np.__version__}, numba {numba.__version__}"
    )


# ----------------------------------------------------------------------------- 1-3
def bench_network(sim: Simulator, repeats: int) -> dict[str, float]:
    rng = np.random.default_rng(0)
    sim.reset(seed=0)
    positions = [sim.sample_start(rng) for _ in range(64)]
    it = iter(range(10**9))

    def reference() -> None:
        evaluate_network(sim.deployment, sim.positions_m(positions[next(it) % 64]))

    evaluate_at = profile.evaluation(sim)

    def fast() -> None:
        evaluate_at(positions[next(it) % 64])

    ref = median_time(reference, repeats, 50)
    fst = median_time(fast, repeats, 2000)
    return {"reference_s": ref, "fast_s": fst}


def bench_step(sim: Simulator, ref_sim: Simulator, steps: int) -> dict[str, float]:
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 7, (steps, sim.n_uavs))
    steps_per_s(sim, actions[:1000])  # warm up
    fast = float(np.median([steps_per_s(sim, actions) for _ in range(3)]))
    ref = float(np.median([steps_per_s(ref_sim, actions[: max(steps // 50, 200)]) for _ in range(3)]))
    sim.reset(seed=0)
    kernel_loop = profile.episode_steps(sim, actions)

    kernel = steps / median_time(kernel_loop, 3)
    return {"reference_steps_per_s": ref, "fast_steps_per_s": fast, "kernel_steps_per_s": kernel}


def bench_breakdown(sim: Simulator, steps: int) -> dict[str, float]:
    """Microseconds per step spent in moves, in power rows and in the evaluation (compiled loops)."""
    rng = np.random.default_rng(2)
    actions = rng.integers(0, 7, (steps, sim.n_uavs))
    sim.reset(seed=0)
    per_step = {k: median_time(f, 3) / steps * 1e6 for k, f in profile.stages(sim, actions).items()}
    moves, rows, total, rows_direct = (per_step[k] for k in ("moves", "rows", "steps", "rows_direct"))
    return {
        "moves_us": moves,
        "rows_us": rows - moves,
        "evaluate_us": total - rows,
        "total_us": total,
        "rows_direct_us": rows_direct - moves,
    }


# ----------------------------------------------------------------------------- 4
_TRAIN_SCRIPT = """
import json, resource, sys, time
from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator
from uavrl.agents.tabular import TabularQAgent
episodes, seed = int(sys.argv[1]), int(sys.argv[2])
sim = Simulator(preset("paper").with_overrides({"uav.start_seed": seed}), 0, record_trajectory=False)
agent = TabularQAgent(sim, seed=seed)
agent.learn(2)  # compile outside the timing
t0 = time.perf_counter()
agent.learn(episodes + 2)
dt = time.perf_counter() - t0
print(json.dumps({"seconds": dt, "env_steps": agent.env_steps, "q_bytes": agent.table_bytes,
                  "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))
"""


def _train_process(episodes: int, seed: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", _TRAIN_SCRIPT, str(episodes), str(seed)], stdout=subprocess.PIPE, text=True
    )


def bench_tabular(episodes: int) -> dict[str, Any]:
    one = json.loads(_train_process(episodes, 0).communicate()[0])
    t0 = time.perf_counter()
    procs = [_train_process(episodes, s) for s in (1, 2)]
    two = [json.loads(p.communicate()[0]) for p in procs]
    wall_two = time.perf_counter() - t0
    return {"one": one, "two": two, "two_wall_s": wall_two}


# ----------------------------------------------------------------------------- 5
def _timed(fn: Callable[[], Any], spent: list[float]) -> Callable[[], Any]:
    """``fn`` that adds its run time to ``spent[0]``."""

    def wrapper() -> Any:
        t0 = time.perf_counter()
        try:
            return fn()
        finally:
            spent[0] += time.perf_counter() - t0

    return wrapper


def bench_sb3(sim: Simulator, episodes: int) -> dict[str, dict[str, float]]:
    from uavrl.agents.sb3_agents import DQNAgent, PPOAgent

    from uavrl.envs.sb3_vecenv import UAVVecEnv

    out = {}
    for cls in (DQNAgent, PPOAgent):
        agent = cls(sim, {}, seed=0)
        spent = [0.0]
        venv = agent.venv.venv  # the UAVVecEnv under VecMonitor
        assert isinstance(venv, UAVVecEnv)
        venv.step_wait = _timed(venv.step_wait, spent)
        venv.reset = _timed(venv.reset, spent)
        agent.plan(episodes)
        t0 = time.perf_counter()
        agent.learn(episodes)
        total = time.perf_counter() - t0
        out[cls.name] = {
            "learn_s": total,
            "env_s": spent[0],
            "share": spent[0] / total,
            "transitions": agent.env_steps * sim.n_uavs,
        }
    return out


# ----------------------------------------------------------------------------- 6
def kmeans_deployment(n_users: int, n_uavs: int) -> Deployment:
    """A paper-geometry deployment with exactly ``n_uavs`` clusters (k-means), for scaling runs."""
    from sklearn.cluster import KMeans

    cfg = preset("paper").with_overrides({"users.n_users": n_users})
    dep = plan_deployment(make_scenario(cfg, 0))
    xy = dep.targets_xy_m
    labels = KMeans(n_clusters=n_uavs, n_init=1, random_state=0).fit_predict(xy).astype(np.int64)
    circles = np.array([minimal_enclosing_circle(xy[labels == c]) for c in range(n_uavs)])
    return dataclasses.replace(
        dep,
        association="cluster",
        target_owner=labels,
        target_group=labels,
        area_xy_m=circles[:, :2],
        area_radius_m=circles[:, 2],
        m_total=np.bincount(labels, minlength=n_uavs).astype(float),
        uav_region=np.zeros(n_uavs, dtype=np.int64),
        circles=circles,
        oversized=np.empty(0, dtype=np.int64),
    )


def bench_scaling(users: list[int], uavs: list[int], steps: int) -> list[dict[str, Any]]:
    rows = []
    for m in users:
        for n in uavs:
            dep = kmeans_deployment(m, n)
            sim = Simulator(deployment=dep, record_trajectory=False)
            ref = Simulator(deployment=dep, backend="reference", record_trajectory=False)
            rng = np.random.default_rng(0)
            k = max(20, int(steps * 8 * 400 / (m * n)))
            actions = rng.integers(0, 7, (k, n))
            fast = steps_per_s(sim, actions)
            ref_k = max(2, min(k, int(2000 * 8 * 400 / (m * n))))
            reference = steps_per_s(ref, actions[:ref_k])
            rows.append(
                {
                    "users": m,
                    "targets": dep.n_targets,
                    "uavs": n,
                    "fast_steps_per_s": fast,
                    "reference_steps_per_s": reference,
                    "model_bytes": profile.model_bytes(sim),
                }
            )
    return rows


def fit_exponent(x: list[float], y: list[float]) -> float:
    """Slope of log y against log x (the growth exponent)."""
    return float(np.polyfit(np.log(x), np.log(y), 1)[0])


# ----------------------------------------------------------------------------- report
def run_bench(quick: bool = False, out: Path | None = None) -> str:
    """Run every measurement, print the report and write it to ``out``.

    Default ``out``: ``docs/benchmarks.md``, or ``runs/bench-quick.md`` with ``quick``.
    """
    if out is None:
        out = Path("runs/bench-quick.md") if quick else Path("docs/benchmarks.md")
    sim = Simulator(preset("paper"), 0, record_trajectory=False)
    m = measure(sim, quick)
    lines = (
        header_lines(sim, quick)
        + step_lines(m["network"], m["step"], m["breakdown"])
        + tabular_lines(m["tabular"], sim)
        + sb3_lines(m["sb3"])
        + growth_lines(m["scaling"], m["users"], m["uavs"])
        + m["dynamics"]
        + m["channels"]
        + single_lines(m["single"])
    )
    text = "\n".join(lines)
    print(text)
    if out is not None:
        atomic_write_text(out, text + "\n")
        print(f"written to {out}")
    return text


def measure(sim: Simulator, quick: bool) -> dict[str, Any]:
    """Every measurement of the report, in its order (``sim``: the paper preset's fast simulator)."""
    repeats = 3 if quick else 7
    ref = Simulator(deployment=sim.deployment, backend="reference", record_trajectory=False)
    out: dict[str, Any] = {}
    print("network evaluation ...", flush=True)
    out["network"] = bench_network(sim, repeats)
    print("simulator step ...", flush=True)
    out["step"] = bench_step(sim, ref, 20_000 if quick else 100_000)
    out["breakdown"] = bench_breakdown(sim, 20_000 if quick else 100_000)
    print("tabular training ...", flush=True)
    out["tabular"] = bench_tabular(500 if quick else 10_000)
    print("SB3 env share ...", flush=True)
    sb3_sim = Simulator(preset("paper"), 0, record_trajectory=False)
    out["sb3"] = bench_sb3(sb3_sim, 3 if quick else 20)
    print("scaling ...", flush=True)
    out["users"] = [400, 4000] if quick else [400, 4000, 40000]
    out["uavs"] = [8, 32] if quick else [8, 32, 128]
    out["scaling"] = bench_scaling(out["users"], out["uavs"], 2000 if quick else 5000)
    print("world dynamics ...", flush=True)
    out["dynamics"] = dynamics_section(quick)
    print("channel models ...", flush=True)
    out["channels"] = channel_section(quick)
    print(f"the single step beside revision {PRE_CHANGE} ...", flush=True)
    out["single"] = bench_single(quick)
    return out


def bench_single(quick: bool, rev: str = PRE_CHANGE) -> dict[str, Any]:
    """``Simulator.step`` (B = 1, paper preset, fast backend, random actions) under this checkout
    and under revision ``rev``, alternated round by round (joint steps/s)."""
    args = {"steps": 20_000 if quick else 100_000, "seed": 1}
    return paired_rates(SINGLE_STEP_JOB, args, rev, ["step"], 3 if quick else 5)


def single_lines(res: dict[str, Any], label: str = "before the batch-first engine") -> list[str]:
    """The single step's line beside the earlier revision (``label`` says what it was before)."""
    head = [f"## The single step beside revision {res['rev']} ({label})", ""]
    if res["skipped"]:
        return head + [f"Not timed: {res['skipped']}.", ""]
    now, before = res["best"]["step"]
    cpu_now, cpu_before = res["cpu"]["step"]
    return head + [
        f"`Simulator.step` with random actions (B = 1, the `paper` preset, the fast backend) under "
        f"this checkout: {now:,.0f} joint steps/s; under revision {res['rev']}: {before:,.0f} "
        f"({now / before:.2f}x, best round of each; per round {round_ratios(res, 'step')}). Per second "
        f"of CPU time (steadier where other jobs share the cores): {cpu_now:,.0f} against "
        f"{cpu_before:,.0f} ({cpu_now / cpu_before:.2f}x). Two worker processes, one per tree, "
        "alternated round by round on the same actions, so both saw the same load.",
        "",
    ]


def header_lines(sim: Simulator, quick: bool) -> list[str]:
    return [
        "# Benchmarks",
        "",
        f"Written by `uavrl bench{' --quick' if quick else ''}` on {time.strftime('%Y-%m-%d')}. "
        f"Machine: {machine()}.",
        "Every time is a median of repeats on one core; the readable reference is timed in the same run.",
        f"Scenario: the `paper` preset, UE seed 0: {sim.scenario.n_users} UEs, {sim.n_targets} of them "
        f"unserved, {sim.n_uavs} UAVs, 2 working TBSs.",
        "",
    ]


def step_lines(net: dict[str, float], stp: dict[str, float], brk: dict[str, float]) -> list[str]:
    return [
        "## Network evaluation and simulator step (paper scale)",
        "",
        "| measurement | reference | fast | speed-up |",
        "|---|---|---|---|",
        f"| network evaluation, one joint position (us) | {net['reference_s'] * 1e6:.1f} | "
        f"{net['fast_s'] * 1e6:.2f} | {net['reference_s'] / net['fast_s']:.0f}x |",
        f"| `Simulator.step`, random actions (joint steps/s) | {stp['reference_steps_per_s']:,.0f} | "
        f"{stp['fast_steps_per_s']:,.0f} | {stp['fast_steps_per_s'] / stp['reference_steps_per_s']:.0f}x |",
        f"| compiled step called from Python (joint steps/s) | | {stp['kernel_steps_per_s']:,.0f} | |",
        "",
        "The reference evaluates every UE (the TBS-served ones too) in numpy; the fast path evaluates "
        "the discovered UEs, the only ones the reward needs, from cached power rows (the TBS-served "
        "UEs' rates come from `fast_model.tbs_rate_loss` once per episode). Both give the same served "
        "counts (tests/test_fast.py).",
        "",
        "Where a fast step's time goes (compiled loop, random actions, us per joint step): "
        f"moves and collisions {brk['moves_us']:.2f}, power rows of the moved UAVs "
        f"{brk['rows_us']:.2f}, evaluation (association, SINR, served, reward) {brk['evaluate_us']:.2f}; "
        f"total {brk['total_us']:.2f}. The rows are gathers from the power table (tens of MB), bound by "
        "memory latency. Computing the same rows from the channel formula (asin and two exp per "
        f"UAV-UE pair), as the fast path did before the table, takes {brk['rows_direct_us']:.2f} us "
        f"per step ({brk['rows_direct_us'] / brk['rows_us']:.1f}x the gathers); the fast path still "
        "does that when the UEs are not on grid nodes.",
        "",
    ]


def tabular_lines(tab: dict[str, Any], sim: Simulator) -> list[str]:
    one = tab["one"]
    return [
        "## The paper's full tabular training",
        "",
        f"- one seed, {tab['one']['env_steps']:,} joint steps: **{one['seconds']:.1f} s** "
        f"({one['env_steps'] / one['seconds']:,.0f} joint steps/s with the Q-learning updates)",
        f"- two seeds at once on two cores: {tab['two_wall_s']:.1f} s wall-clock "
        "(each " + ", ".join(f"{t['seconds']:.1f} s" for t in tab["two"]) + ")",
        f"- Q-tables: {one['q_bytes'] / 2**20:.1f} MiB (float32, one table per UAV over its area's "
        f"bounding box x {sim.grid.n_levels} altitude levels x 7 actions); peak resident memory of the "
        f"whole run {one['peak_rss_bytes'] / 2**20:.0f} MiB",
        "",
    ]


def sb3_lines(sb3: dict[str, dict[str, float]]) -> list[str]:
    lines = [
        "## SB3: the environment's share of `learn()`",
        "",
        "| agent | transitions | learn() s | env s | env share |",
        "|---|---|---|---|---|",
    ]
    for name, r in sb3.items():
        lines.append(
            f"| {name} | {r['transitions']:,} | {r['learn_s']:.1f} | {r['env_s']:.2f} | {r['share']:.1%} |"
        )
    return lines


def growth_lines(scale: list[dict[str, Any]], users: list[int], uavs: list[int]) -> list[str]:
    lines = [
        "",
        "## Growth",
        "",
        "k-means deployments on the paper's geometry with exactly N UAVs; random actions.",
        "",
        "| UEs | targets | UAVs | fast steps/s | reference steps/s | speed-up | fast-path memory (MiB) |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in scale:
        lines.append(
            f"| {r['users']:,} | {r['targets']:,} | {r['uavs']} | {r['fast_steps_per_s']:,.0f} | "
            f"{r['reference_steps_per_s']:,.1f} | "
            f"{r['fast_steps_per_s'] / r['reference_steps_per_s']:.0f}x | "
            f"{r['model_bytes'] / 2**20:.1f} |"
        )
    big_n = uavs[-1]
    small_n = uavs[0]
    e_users = fit_exponent(
        [r["targets"] for r in scale if r["uavs"] == big_n],
        [1 / r["fast_steps_per_s"] for r in scale if r["uavs"] == big_n],
    )
    e_uavs = fit_exponent(
        [r["uavs"] for r in scale if r["users"] == users[-1]],
        [1 / r["fast_steps_per_s"] for r in scale if r["users"] == users[-1]],
    )
    e_users_small = fit_exponent(
        [r["targets"] for r in scale if r["uavs"] == small_n],
        [1 / r["fast_steps_per_s"] for r in scale if r["uavs"] == small_n],
    )
    lines += [
        "",
        f"Fitted growth of the fast step time: ~ targets^{e_users:.2f} at {big_n} UAVs "
        f"(^{e_users_small:.2f} at {small_n}), ~ UAVs^{e_uavs:.2f} at {users[-1]:,} UEs. Each step "
        "costs O(moved UAVs x targets) for the power rows plus O(UAVs x targets) for the "
        "interference sums, so the step grows with UAVs x targets; at small sizes the fixed cost of "
        "a call from Python (a few us) dominates. Memory is the power table (levels x offsets, "
        "independent of N and M) plus two UAVs x targets rows.",
        "",
    ]
    return lines


if __name__ == "__main__":  # the same command as 'uavrl bench' (its parser: experiments/commands)
    import importlib

    sys.exit(importlib.import_module("uavrl.experiments.cli").main(["bench", *sys.argv[1:]]))
