"""What the paper's figures claim about placements, checked without training: whether a placement
serves every UE (Fig. 9 can only fall below the battery then), whether UAVs serve their whole
cluster at a random deployment (Fig. 8), and whether BIRCH's best placement beats the ablation's
(Fig. 10), per reading of the paper; written by ``make reproduce`` to
``docs/results/planner_checks.{json,md}``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402

from uavrl.core.config import preset  # noqa: E402
from uavrl.core.io import atomic_write_text, strict_json  # noqa: E402
from uavrl.engine.simulator import Simulator  # noqa: E402
from uavrl.world.deployment import plan_deployment  # noqa: E402
from uavrl.world.scenario import make_scenario  # noqa: E402

# What the paper's figures claim about placements can be checked without training: whether a
# placement exists that serves every UE (Fig. 9 can only fall below the battery then), whether
# UAVs serve their whole cluster at a random deployment (Fig. 8), and whether BIRCH's best
# placement beats the ablation's (Fig. 10). The reference planner answers each, per reading.

READINGS_CHECKED: dict[str, dict[str, Any]] = {
    "as read (docs/fidelity.md)": {},
    "range 1500 m, BIRCH 1200 m": {"uav.coverage_m": 1500.0, "clustering.threshold_m": 1200.0},
    "P_LoS in radians": {"channel.los_angle_unit": "radians"},
    "far UAVs silent": {"channel.out_of_range_uavs": "silent"},
    "two-ray crossover": {"channel.g2g_model": "two_ray_crossover"},
    "rate_th 4.75 kbit/s": {"channel.rate_threshold_bps": 4750.0},
}
UE_SEEDS = (0, 4)
"""The two of the first ten UE layouts on which BIRCH gives the paper's 8 clusters."""
START_SEEDS = tuple(range(5))
RANDOM_STARTS = 2000


def fig10_arms(scenario: Any) -> dict[str, Any]:
    """The Fig. 10 ablation split into its three changes, each alone, and all three together.

    ``with BIRCH``: cluster areas, cluster association, M_total_n = cluster size. ``area only``:
    every UAV roams its crashed TBS's whole region; ``association only``: every UE takes the
    nearest UAV in range; ``M_total only``: M_total_n is an equal share of the region's UEs;
    ``all three``: ``clustering.method = region`` (the ablation as the code reads it).
    """
    import dataclasses

    birch = plan_deployment(scenario)
    region = plan_deployment(
        dataclasses.replace(scenario, config=scenario.config.with_overrides({"clustering.method": "region"}))
    )
    circle = {int(j): (region.area_xy_m[k], region.area_radius_m[k]) for k, j in enumerate(region.uav_region)}
    share = {int(j): region.m_total[k] for k, j in enumerate(region.uav_region)}
    j = birch.uav_region
    return {
        "with BIRCH": birch,
        "area only": dataclasses.replace(
            birch,
            area_xy_m=np.array([circle[int(r)][0] for r in j]),
            area_radius_m=np.array([circle[int(r)][1] for r in j]),
        ),
        "association only": dataclasses.replace(
            birch, association="nearest", target_owner=np.full(birch.n_targets, -1, dtype=np.int64)
        ),
        "M_total only": dataclasses.replace(birch, m_total=np.array([share[int(r)] for r in j])),
        "all three (no BIRCH)": region,
    }


def random_start_cover_probability(
    sim: Simulator, starts: int = RANDOM_STARTS, seed: int = 0
) -> dict[str, float]:
    """Monte Carlo over random deployments: P(a given UAV serves its whole cluster), P(any does)."""
    rng = np.random.default_rng(seed)
    whole = np.zeros(sim.n_uavs)
    any_whole = 0
    for _ in range(starts):
        served = sim.set_positions(sim.sample_start(rng)).served
        full = served >= sim.m_total
        whole += full
        any_whole += bool(full.any())
    return {"per_uav_mean": float(whole.mean() / starts), "any": any_whole / starts}


ARMS_READINGS = ("as read (docs/fidelity.md)",)
"""Readings on which the Fig. 10 arms are searched (five plans each per UE seed)."""


def planner_checks(uav_counts: dict[str, int], restarts: int = 0) -> dict[str, Any]:
    """Every reading x UE seed: clusters, coverable clusters, deployment cover, planner, arms;
    ``uav_counts`` (the UAVs each reproduction scenario deploys) is recorded beside them."""
    from uavrl.tasks import planner

    out: dict[str, Any] = {"readings": {}, "arms": {}, "random_start": {}}
    for name, overrides in READINGS_CHECKED.items():
        cfg = preset("paper").with_overrides(overrides)
        for ue in UE_SEEDS:
            scenario = make_scenario(cfg, ue)
            sim = Simulator(scenario=scenario, record_trajectory=False)
            plan = planner.plan(sim, restarts=restarts)
            covered = []
            for s in START_SEEDS:
                sim_s = Simulator(
                    scenario=make_scenario(cfg.with_overrides({"uav.start_seed": s}), ue),
                    record_trajectory=False,
                )
                covered.append(int((sim_s.set_positions(sim_s.fixed_start).served >= sim_s.m_total).sum()))
            arms = {}
            for arm, dep in fig10_arms(scenario).items() if name in ARMS_READINGS else ():
                asim = Simulator(deployment=dep, record_trajectory=False)
                ap = planner.plan(asim, restarts=restarts)
                arms[arm] = {
                    "n_uavs": asim.n_uavs,
                    "coverage": ap.coverage,
                    "mean_r": ap.system_reward / asim.n_uavs,
                }
            out["readings"][f"{name}|{ue}"] = {
                "clusters": len(sim.deployment.circles),
                "n_uavs": sim.n_uavs,
                "oversized": len(sim.deployment.oversized),
                "circle": plan.start_coverage,
                "planner": plan.coverage,
                "bound": planner.interference_free_bound(sim),
                "covered_at_deployment": covered,
                "arms": arms,
            }
            print(f"planner checks: {name} seed {ue}: planner {plan.coverage:.3f}", flush=True)
    for ue in UE_SEEDS:
        sim = Simulator(scenario=make_scenario(preset("paper"), ue), record_trajectory=False)
        out["random_start"][str(ue)] = random_start_cover_probability(sim)
    out["uav_counts"] = dict(uav_counts)
    return out


def render_planner_checks(checks: dict[str, Any]) -> str:
    """The report section of :func:`planner_checks`, with the verdict rules stated."""
    r = checks["readings"]

    def ok(x: bool) -> str:
        return "yes" if x else "no"

    lines = [
        "## Which reading reproduces which figure (reference planner, no training)",
        "",
        "Generated by `uavrl reproduce --mode planner`. Each reading changes one open choice of the "
        "paper (docs/fidelity.md); UE seeds 0 and 4 are the two of the first ten layouts on which "
        "BIRCH gives the paper's 8 clusters. Rules: **Fig. 7** reproduces when BIRCH gives 8 "
        "clusters. **Fig. 8** (some UAVs serve all their UEs at their random deployment) when at least "
        f"one UAV does at the fixed deployment of some start seed in {list(START_SEEDS)}. **Fig. 9** "
        "(steps fall below the battery) needs a placement serving every UE: it is *reachable* when the "
        "planner serves all of them (necessary, not sufficient: a learner must still find it). "
        "**Fig. 10** (BIRCH above no BIRCH) when the planner's best placement with BIRCH serves more "
        "UEs than the best without (the same 8 UAVs, so coverage and the mean r_n are on one scale).",
        "",
        "| reading | UE seed | clusters (Fig. 7) | UAVs covering their cluster at the deployment, "
        "start seeds 0-4 (Fig. 8) | circle centres | planner | bound | Fig. 9 reachable | "
        "BIRCH vs no BIRCH, planner coverage (Fig. 10) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, v in r.items():
        name, ue = key.split("|")
        a = v["arms"]
        if a:
            b, nb = a["with BIRCH"]["coverage"], a["all three (no BIRCH)"]["coverage"]
            fig10 = f"{b:.3f} vs {nb:.3f} ({ok(b > nb)})"
        else:
            fig10 = "not searched"
        lines.append(
            f"| {name} | {ue} | {v['clusters']} ({ok(v['clusters'] == 8)}) | {v['covered_at_deployment']} "
            f"({ok(max(v['covered_at_deployment']) > 0)}) | {v['circle']:.3f} | {v['planner']:.3f} | "
            f"{v['bound']:.3f} | {ok(v['planner'] >= 1.0)} | {fig10} |"
        )
    lines += [
        "",
        "### Fig. 10 split into its three changes",
        "",
        "The ablation changes three things at once. Each arm changes one (planner coverage / mean "
        "r_n at the planner's placement; 8 UAVs in every arm):",
        "",
        "| reading | UE seed | " + " | ".join(next(iter(r.values()))["arms"]) + " |",
        "|---|---|" + "---|" * len(next(iter(r.values()))["arms"]),
    ]
    for key, v in r.items():
        name, ue = key.split("|")
        if not v["arms"]:
            continue
        cells = [f"{x['coverage']:.3f} / {x['mean_r']:+.3f}" for x in v["arms"].values()]
        lines.append(f"| {name} | {ue} | " + " | ".join(cells) + " |")
    rs = checks["random_start"]
    lines += [
        "",
        "### The fixed start, revisited",
        "",
        f"Over {RANDOM_STARTS} random deployments (`paper`), the chance that a given UAV serves its "
        "whole cluster from where it is dropped: "
        + "; ".join(
            f"UE seed {k}: {x['per_uav_mean']:.4f} per UAV, {x['any']:.3f} that any does"
            for k, x in rs.items()
        )
        + ". So a random deployment almost never covers a whole cluster: neither a fixed nor a fresh "
        "random start explains Fig. 8's UAVs whose reward is 0 from the first episode. The fixed "
        "start is kept because it is what makes the tabular learner's task learnable "
        "(docs/analysis.md), not because it reproduces Fig. 8.",
        "",
        "UAV counts: "
        + ", ".join(f"`{k}` {n}" for k, n in checks["uav_counts"].items())
        + " (splitting the oversized clusters gives more UAVs than the paper's 8).",
        "",
    ]
    return "\n".join(lines)


def write_planner_checks(uav_counts: dict[str, int], docs: Path = Path("docs"), restarts: int = 0) -> Path:
    """Run :func:`planner_checks`; write ``<docs>/results/planner_checks.{json,md}``."""
    checks = planner_checks(uav_counts, restarts)
    folder = Path(docs) / "results"
    folder.mkdir(parents=True, exist_ok=True)
    atomic_write_text(folder / "planner_checks.json", strict_json(checks, indent=1))
    md = render_planner_checks(checks)
    atomic_write_text(folder / "planner_checks.md", md)
    print(md)
    return folder / "planner_checks.md"
