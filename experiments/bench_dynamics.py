"""Speed of the step with each world dynamic on, the fast path beside the reference in one run.

Part of ``uavrl bench`` (:func:`uavrl.experiments.bench.run_bench` adds :func:`dynamics_section`).
Every row is the paper preset, UE seed 0, with one dynamic switched on as in the dynamic tasks
(:mod:`uavrl.tasks.dynamic`: 4 s steps), random actions; steps per second of ``Simulator.step``
(episodes reset when they end, the resets included). Rows where users walk are timed a third
time with every change refreshing every target's entries (``full refresh``: the world's changes
stripped of ``moved_targets``), the cost the per-target refresh saves, in the same run.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Any

import numpy as np
from uavrl.experiments.bench_timing import steps_per_s

from uavrl.core.config import preset
from uavrl.engine.simulator import Simulator
from uavrl.tasks.dynamic import BATTERY_J, STEP_S
from uavrl.world.dynamics import world_for

_BASE = {"world.step_duration_s": STEP_S}
DYNAMICS: dict[str, dict[str, Any]] = {
    "static (the paper)": {},
    "random waypoint": {"mobility.user_model": "random_waypoint"},
    "group mobility": {"mobility.user_model": "group"},
    "aftershocks (TBS 1 at 300 s, TBS 2 at 700 s)": {
        "aftershock.aftershock_mode": "schedule",
        "aftershock.schedule_s": [300.0, 700.0],
        "aftershock.schedule_tbs": [1, 2],
    },
    "energy battery": {"energy.battery_model": "rotary_wing", "energy.battery_j": BATTERY_J},
    "TBS-served users walk": {"mobility.tbs_user_model": "random_waypoint"},
    "aftershocks, each TBS repaired after 200 s": {
        "aftershock.aftershock_mode": "schedule",
        "aftershock.schedule_s": [300.0, 700.0],
        "aftershock.schedule_tbs": [1, 2],
        "aftershock.repair_s": 200.0,
    },
    "all (group, Poisson aftershocks, energy)": {
        "mobility.user_model": "group",
        "aftershock.aftershock_mode": "poisson",
        "aftershock.rate_per_s": 1.0 / 600.0,
        "energy.battery_model": "rotary_wing",
        "energy.battery_j": BATTERY_J,
    },
    "every dynamic (all + TBS users walk + repairs)": {
        "mobility.user_model": "group",
        "mobility.tbs_user_model": "random_waypoint",
        "aftershock.aftershock_mode": "poisson",
        "aftershock.rate_per_s": 1.0 / 600.0,
        "aftershock.repair_s": 200.0,
        "energy.battery_model": "rotary_wing",
        "energy.battery_j": BATTERY_J,
    },
}


def _full_refresh_world(cfg: Any) -> Any:
    """The world ``cfg`` asks for, its changes naming no moved targets (every entry refreshed)."""
    world = world_for(cfg)
    base = type(world)

    class FullRefresh(base):  # type: ignore[misc, valid-type]
        def before_step(self, sim: Simulator, actions: np.ndarray) -> Any:
            change = base.before_step(self, sim, actions)
            return None if change is None else dataclasses.replace(change, moved_targets=None)

    return FullRefresh(cfg)


def _walks(over: dict[str, Any]) -> bool:
    return any(k.startswith("mobility.") and v != "static" for k, v in over.items())


def bench_dynamics(steps: int, repeats: int = 3) -> list[dict[str, Any]]:
    """Steps per second of the fast and the reference ``Simulator.step`` with each dynamic on."""
    rows = []
    for name, over in DYNAMICS.items():
        cfg = preset("paper").with_overrides({**_BASE, **over} if over else {})
        fast = Simulator(cfg, 0, record_trajectory=False)
        ref = Simulator(deployment=fast.deployment, backend="reference", record_trajectory=False)
        actions = np.random.default_rng(1).integers(0, 7, (steps, fast.n_uavs))
        steps_per_s(fast, actions[: min(steps, 600)])  # warm up (compilation, caches)
        f = float(np.median([steps_per_s(fast, actions) for _ in range(repeats)]))
        r = float(np.median([steps_per_s(ref, actions[: max(steps // 20, 300)]) for _ in range(repeats)]))
        full = float("nan")
        if _walks(over):
            slow = Simulator(
                deployment=fast.deployment, record_trajectory=False, world=_full_refresh_world(cfg)
            )
            steps_per_s(slow, actions[: min(steps, 300)])
            full = float(
                np.median([steps_per_s(slow, actions[: max(steps // 4, 300)]) for _ in range(repeats)])
            )
        rows.append(
            {
                "dynamic": name,
                "fast_steps_per_s": f,
                "reference_steps_per_s": r,
                "full_refresh_steps_per_s": full,
            }
        )
    return rows


def bench_layout_switch(layouts: tuple[int, ...] = (0, 4, 11, 13), repeats: int = 3) -> dict[str, float]:
    """Seconds to build a new layout's deployment, and to rebuild a simulator on a built one."""
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.scenario import make_scenario

    cfg = preset("paper")
    Simulator(cfg, 0, record_trajectory=False)  # compile once
    plan, build = [], []
    for seed in layouts:
        t0 = time.perf_counter()
        dep = plan_deployment(make_scenario(cfg, seed))
        plan.append(time.perf_counter() - t0)
        for _ in range(repeats):
            t0 = time.perf_counter()
            Simulator(deployment=dep, record_trajectory=False)
            build.append(time.perf_counter() - t0)
    return {"plan_s": float(np.median(plan)), "simulator_s": float(np.median(build))}


def dynamics_section(quick: bool) -> list[str]:
    """The benchmark report's lines for the dynamics."""
    rows = bench_dynamics(1_200 if quick else 20_000, 1 if quick else 3)
    switch = bench_layout_switch()
    base = rows[0]["fast_steps_per_s"]
    lines = [
        "## The step with each world dynamic on",
        "",
        f"Paper preset, UE seed 0, {STEP_S:g} s steps (the dynamic tasks), random actions; "
        "`Simulator.step` with resets, fast and reference timed in the same run (docs/dynamics.md).",
        "",
        "| dynamic | fast steps/s | fast vs static | fast, full refresh steps/s | reference steps/s |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        full = r["full_refresh_steps_per_s"]
        full_text = "" if full != full else f"{full:,.0f}"
        lines.append(
            f"| {r['dynamic']} | {r['fast_steps_per_s']:,.0f} | {r['fast_steps_per_s'] / base:.2f}x | "
            f"{full_text} | {r['reference_steps_per_s']:,.0f} |"
        )
    lines += [
        "",
        "A new UE layout (the `per-episode` tasks): building its deployment (sweep, BIRCH, areas) "
        f"takes {switch['plan_s'] * 1e3:.0f} ms; a simulator on an already built deployment "
        f"{switch['simulator_s'] * 1e3:.0f} ms (medians over 4 layouts).",
        "",
    ]
    return lines


if __name__ == "__main__":  # the same command as 'uavrl bench-dynamics' (its parser: experiments/commands)
    import importlib
    import sys

    sys.exit(importlib.import_module("uavrl.experiments.cli").main(["bench-dynamics", *sys.argv[1:]]))
