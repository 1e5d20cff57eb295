"""The simulator with each channel model, timed in one run beside the paper's (``uavrl bench``'s
channel section, or alone with ``uavrl bench --channels``).

Per configuration: building the simulator (scenario, deployment, the A2G power table, the TBS
powers: where the G2G model and the layout's shadowing are computed), and random-action
``Simulator.step`` on the fast and the reference backend. The G2G model (TBS-UE) is computed once
per deployment, so it shows in the build; the A2G model is the compiled formula inside the step.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from uavrl.experiments.bench_timing import steps_per_s

from uavrl.core.config import Config, preset
from uavrl.engine.simulator import Simulator
from uavrl.radio import a2g_shadowing, shadowing

_EX = {"channel.outside_validity": "extrapolate"}  # the paper's 100 m TBSs and ~10 km interferers
_BACKHAUL = {
    "channel.backhaul_model": "uma_av",
    "channel.backhaul_interference": "tbs",
    "channel.backhaul_threshold_db": 3.0,
}

CONFIGS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("paper (al_hourani + two_ray)", "paper", {}),
    ("paper, a2g free_space", "paper", {"channel.a2g_model": "free_space"}),
    ("paper, g2g two_ray_crossover", "paper", {"channel.g2g_model": "two_ray_crossover"}),
    ("paper, g2g tr38901_rma (extrapolated)", "paper", {"channel.g2g_model": "tr38901_rma", **_EX}),
    (
        "paper, g2g tr38901_rma drawn (extrapolated)",
        "paper",
        {"channel.g2g_model": "tr38901_rma", "channel.g2g_fading": "drawn", **_EX},
    ),
    ("urban-3gpp, g2g two_ray (its baseline)", "urban-3gpp", {"channel.g2g_model": "two_ray"}),
    ("urban-3gpp (tr38901_uma mean)", "urban-3gpp", {}),
    ("urban-3gpp, tr38901_uma drawn", "urban-3gpp", {"channel.g2g_fading": "drawn"}),
    (
        "urban-3gpp, tr38901_umi (TBS at 10 m)",
        "urban-3gpp",
        {"channel.g2g_model": "tr38901_umi", "tbs.height_m": 10.0},
    ),
    (
        "urban-3gpp, tr38901_rma (TBS at 35 m)",
        "urban-3gpp",
        {"channel.g2g_model": "tr38901_rma", "tbs.height_m": 35.0},
    ),
    # the UAV-UE link's layout shadowing (rows from the formula: no offset table) and TR 36.777's
    # backhaul condition; the 500 m ceiling is above Table B-3's 300 m, hence extrapolated
    ("paper, a2g shadowing uma_av (extrapolated)", "paper", {"channel.a2g_shadowing": "uma_av", **_EX}),
    (
        "urban-3gpp, a2g shadowing uma_av (extrapolated)",
        "urban-3gpp",
        {"channel.a2g_shadowing": "uma_av", **_EX},
    ),
    (
        "urban-3gpp, backhaul uma_av SINR >= 3 dB (extrapolated)",
        "urban-3gpp",
        {**_BACKHAUL, **_EX},
    ),
    (
        "urban-3gpp, drawn + a2g shadowing + backhaul (extrapolated)",
        "urban-3gpp",
        {"channel.g2g_fading": "drawn", "channel.a2g_shadowing": "uma_av", **_BACKHAUL, **_EX},
    ),
)


def _config(name: str, over: dict[str, Any]) -> Config:
    return preset(name).with_overrides(over)


def bench_channels(steps: int, ref_steps: int, repeats: int) -> list[dict[str, Any]]:
    """One row per configuration of :data:`CONFIGS` (build s, fast and reference steps/s).

    The repeats are interleaved (every configuration once per round), so that a change of the
    machine's load during the run falls on every configuration alike. A timed build starts with
    the layout's shadowing uncached (the A2G power table stays cached: it is shared by every
    configuration with the same A2G model and grid)."""
    sims, refs, builds = [], [], []
    for _label, name, over in CONFIGS:
        cfg = _config(name, over)
        Simulator(cfg, 0, record_trajectory=False)  # compile and cache once
        times = []
        for _ in range(repeats):
            shadowing._fields.cache_clear()
            a2g_shadowing._draw.cache_clear()
            t0 = time.perf_counter()
            sim = Simulator(cfg, 0, record_trajectory=False)
            times.append(time.perf_counter() - t0)
        builds.append(float(np.median(times)))
        sims.append(sim)
        refs.append(Simulator(deployment=sim.deployment, backend="reference", record_trajectory=False))
    fast: list[list[float]] = [[] for _ in CONFIGS]
    slow: list[list[float]] = [[] for _ in CONFIGS]
    for _ in range(repeats):
        for k, (sim, ref) in enumerate(zip(sims, refs)):
            actions = np.random.default_rng(1).integers(0, 7, (steps, sim.n_uavs))
            steps_per_s(sim, actions[: min(steps, 500)])  # warm up
            fast[k].append(steps_per_s(sim, actions))
            slow[k].append(steps_per_s(ref, actions[:ref_steps]))
    rows = []
    for k, (label, _name, _over) in enumerate(CONFIGS):
        rows.append(
            {
                "label": label,
                "n_uavs": sims[k].n_uavs,
                "n_targets": sims[k].n_targets,
                "build_s": builds[k],
                "fast_steps_per_s": float(np.median(fast[k])),
                "reference_steps_per_s": float(np.median(slow[k])),
            }
        )
    return rows


def _scenario(label: str) -> str:
    return label.split(",")[0].split(" (")[0]


def channel_section(quick: bool) -> list[str]:
    """The benchmark report's lines for the channel models."""
    rows = bench_channels(2_000 if quick else 20_000, 100 if quick else 500, 3 if quick else 5)
    first: dict[str, dict[str, Any]] = {}
    for r in rows:
        first.setdefault(_scenario(r["label"]), r)
    lines = [
        "## Channel models",
        "",
        "Each configuration timed in the same run (`experiments/bench_channels.py`): the simulator "
        "build (scenario, deployment, A2G power table, TBS powers: where a G2G model and the "
        "layout's shadowing are computed; the A2G shadowing's fields and the backhaul table too) and "
        "random-action `Simulator.step` on both backends "
        "(median of the repeats, interleaved across configurations). `paper` rows: the paper's "
        "scenario; `urban-3gpp` rows: that preset's "
        "(2 km UMa cells). Speed ratios are to the first row of the same scenario.",
        "",
        "| configuration | UAVs / targets | build (s) | fast (steps/s) | vs baseline | reference (steps/s) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        b = first[_scenario(r["label"])]
        lines.append(
            f"| {r['label']} | {r['n_uavs']} / {r['n_targets']} | {r['build_s']:.2f} | "
            f"{r['fast_steps_per_s']:,.0f} | {r['fast_steps_per_s'] / b['fast_steps_per_s']:.2f}x | "
            f"{r['reference_steps_per_s']:,.0f} |"
        )
    lines.append("")
    return lines
