"""The paper reproduction: Fig. 7, 8, 9, 10 and a table, regenerated from runs.

Three scenarios, all the ``paper`` preset:

- ``paper``: the paper as read in docs/fidelity.md (BIRCH areas, fixed random deployment);
- ``paper-no-birch``: the Fig. 10 ablation, ``clustering.method: region`` (the same UAVs per
  crashed TBS roam its whole area, UEs take the nearest UAV);
- ``paper-split``: ``clustering.split_oversized: true``, the one change that makes every cluster
  coverable, so that full coverage (and Fig. 9's steps below the battery) is possible at all;
- ``paper-1500``: the text's other range (a UAV serves within 1500 m, BIRCH at 1200 m) on UE
  layout 4, where BIRCH gives the paper's 8 clusters and every one is coverable: Fig. 9 with the
  paper's 8 UAVs. The paper's learner also runs there on 100 m cells (``tabular_100m``).

Agents: the tabular Q-learner (Table II) and, as yardsticks, random walk and the enclosing-circle
baseline (they learn nothing, so they play ``BASELINE_EPISODES`` training episodes).

``quick`` (the default) trains 2000 episodes on 3 seeds and finishes in minutes on 2 cores;
``full`` trains the paper's 10000 episodes on 5 seeds; ``planner`` trains nothing: it checks,
with the reference planner, what each open reading of the paper makes reachable (Fig. 7-10), on
UE seeds 0 and 4, and splits Fig. 10's ablation into its three changes. The report (``results.md`` and the
figures) states, from the measured numbers, where the reproduction agrees with the paper.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from uavrl.experiments import records  # noqa: E402
from uavrl.experiments.launch import launch  # noqa: E402
from uavrl.experiments.planner_checks import write_planner_checks  # noqa: E402
from uavrl.experiments.plots import MAX_POINTS, band, line_style, save_figure  # noqa: E402
from uavrl.experiments.runner import check_run_dir  # noqa: E402
from uavrl.experiments.spec import parse_experiment  # noqa: E402
from uavrl.experiments.stats import iqm_ci, paired_difference, poi_ci  # noqa: E402
from uavrl.experiments.summary import RunResult, find_runs  # noqa: E402

from uavrl.core.config import preset  # noqa: E402
from uavrl.core.io import atomic_write_text  # noqa: E402
from uavrl.engine.simulator import Simulator  # noqa: E402
from uavrl.viz.render import save_map  # noqa: E402
from uavrl.world.deployment import plan_deployment  # noqa: E402
from uavrl.world.scenario import make_scenario  # noqa: E402

MODES = {
    "quick": {"episodes": 2000, "seeds": [0, 1, 2]},
    "full": {"episodes": 10000, "seeds": [0, 1, 2, 3, 4]},
}
BASELINE_EPISODES = 50
EVAL_EPISODES = 5
SCENARIOS = [
    {"name": "paper", "preset": "paper"},
    {"name": "paper-no-birch", "preset": "paper", "overrides": {"clustering.method": "region"}},
    {"name": "paper-split", "preset": "paper", "overrides": {"clustering.split_oversized": True}},
]
AGENTS = ["tabular", "random_walk", "mec_hover"]
FIG9_SCENARIO = {
    "name": "paper-1500",
    "preset": "paper",
    "overrides": {"uav.coverage_m": 1500.0, "clustering.threshold_m": 1200.0},
    "scenario_seed": 4,
}
"""The reading on which Fig. 9 is reachable with 8 UAVs (``uavrl reproduce --mode planner``)."""
FIG9_AGENTS = ["tabular", "tabular_100m", "mec_hover"]
ALL_SCENARIOS = [*SCENARIOS, FIG9_SCENARIO]


def _agents(names: list[str], episodes: int) -> list[dict[str, Any]]:
    learners = {"tabular", "tabular_100m"}
    return [
        {"name": a} if a in learners else {"name": a, "episodes": min(BASELINE_EPISODES, episodes)}
        for a in names
    ]


def experiment(mode: str, out: Path, seeds: list[int] | None = None, fig9: bool = False) -> dict[str, Any]:
    """The experiment mapping of a mode (``fig9``: the 1500 m reading's runs instead)."""
    m = MODES[mode]
    episodes = m["episodes"]
    return {
        "name": f"reproduce-{mode}" + ("-fig9" if fig9 else ""),
        "output": str(out),
        "seeds": seeds or m["seeds"],
        "budget": {
            "episodes": episodes,
            "eval_episodes": EVAL_EPISODES,
            "eval_every": 0,
            "checkpoint_every": max(episodes // 4, 1),
        },
        "scenarios": [FIG9_SCENARIO] if fig9 else SCENARIOS,
        "agents": _agents(FIG9_AGENTS if fig9 else AGENTS, episodes),
    }


def reproduce(
    mode: str = "quick",
    out: Path | None = None,
    jobs: int = 2,
    seeds: list[int] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    docs: Path | None = None,
) -> Path:
    """Run (or resume) the reproduction and write the report; returns the report's path.

    Defaults: runs under ``runs/reproduce-<mode>``; the report at ``<runs>/report/results.md``
    (quick) or ``docs/results.md`` with its figures in ``docs/results/`` (full).
    """
    if mode == "planner":  # the placement checks per reading: no training, no run directories
        return write_planner_checks(uav_counts(), Path(docs) if docs else Path("docs"))
    out = Path(out) if out else Path(f"runs/reproduce-{mode}")
    if docs is None:
        report = out / "report" / "results.md" if mode == "quick" else Path("docs/results.md")
    else:
        report = Path(docs) / "results.md"
    exps = [parse_experiment(experiment(mode, out, seeds, fig9)) for fig9 in (False, True)]
    runs = [r for exp in exps for r in exp.runs(resume=resume, overwrite=overwrite)]
    exp = exps[0]
    print(f"reproduce ({mode}): {len(runs)} runs -> {out}; report -> {report}")
    left = [r for r in runs if check_run_dir(r) != "skip"]
    if left:
        print(f"stage 1/2: training {len(left)} of {len(runs)} runs, {jobs} at a time", flush=True)
        launch(runs, jobs=jobs)
    else:
        print(f"stage 1/2: all {len(runs)} runs finished already: nothing to train", flush=True)
    print("stage 2/2: figures and the report", flush=True)
    return write_report(out, report, mode, exp.budget.episodes, list(exp.seeds))


# ----------------------------------------------------------------------------- figures
def _runs(all_runs: list[RunResult], scenario: str, agent: str) -> list[RunResult]:
    return [r for r in all_runs if r.scenario == scenario and r.agent == agent and r.finished]


def _uav_curves(run: RunResult) -> dict[int, np.ndarray]:
    cols = records.read_columns(run.path / records.EPISODES_FILE)
    return {int(k.rsplit("_", 1)[1]): v for k, v in cols.items() if k.startswith("uav_reward_")}


def fig7(docs: Path) -> dict[str, Any]:
    dep = plan_deployment(make_scenario(preset("paper"), 0))
    save_map(
        dep, docs / "fig7_clusters.png", title=f"Fig. 7: {len(dep.circles)} BIRCH clusters (paper, seed 0)"
    )
    return {
        "clusters": len(dep.circles),
        "oversized": len(dep.oversized),
        "targets": dep.n_targets,
        "radii": dep.area_radius_m.round(0).tolist(),
        "reach": dep.reach_m,
    }


def covered_at_deployment(seeds: list[int]) -> list[int]:
    """Per seed, how many UAVs serve all their UEs right at their random deployment."""
    out = []
    for seed in seeds:
        sim = Simulator(preset("paper").with_overrides({"uav.start_seed": seed}), 0, record_trajectory=False)
        start = sim.reset()
        out.append(int((start.served >= sim.m_total).sum()))
    return out


def fig8(runs: list[RunResult], docs: Path) -> dict[str, Any]:
    tab = _runs(runs, "paper", "tabular")
    per_uav = [_uav_curves(r) for r in tab]
    n_uav = max((max(c) + 1 for c in per_uav if c), default=0)
    cols = 4
    rows = max(1, math.ceil(n_uav / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    zero_at_start = 0
    for n in range(rows * cols):
        ax = axes[n // cols][n % cols]
        if n >= n_uav:
            ax.axis("off")
            continue
        curves = [c[n] for c in per_uav if n in c]
        window = max(1, min(len(c) for c in curves) // 50)
        band(ax, curves, f"UAV {n}", window)
        ax.set_title(f"UAV {n}", fontsize=9)
        ax.set_ylim(top=1)
        ax.grid(alpha=0.3)
        zero_at_start += int(np.median([c[0] for c in curves]) == 0.0)
    fig.suptitle("Fig. 8: reward per UAV per episode (tabular, paper; IQM over seeds, 95% band)", fontsize=10)
    fig.supxlabel("training episode", fontsize=9)
    fig.supylabel("r_n summed over the episode", fontsize=9)
    fig.tight_layout()
    save_figure(fig, docs / "fig8_reward_per_uav.png")
    first = [float(np.mean([c[n][0] for c in per_uav])) for n in range(n_uav)]
    last = [float(np.mean([c[n][-max(1, len(c[n]) // 10) :].mean() for c in per_uav])) for n in range(n_uav)]
    covered = covered_at_deployment(sorted(r.seed for r in tab))
    return {"n_uav": n_uav, "zero_at_start": zero_at_start, "first": first, "last": last, "covered": covered}


def _curve_figure(
    series: list[tuple[str, list[np.ndarray]]],
    path: Path,
    title: str,
    ylabel: str,
    hline: float | None = None,
) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for k, (label, curves) in enumerate(series):
        if curves:
            points = min(len(c) for c in curves)
            style = line_style(k, min(points, MAX_POINTS), len(series))
            band(ax, curves, label, max(1, points // 50), style)
    if hline is not None:
        ax.axhline(hline, color="grey", ls="--", lw=0.8, label="battery")
    ax.set_xlabel("training episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure(fig, path)


def fig10(runs: list[RunResult], docs: Path) -> None:
    _curve_figure(
        [
            ("with BIRCH (paper)", [r.curves["system_reward"] for r in _runs(runs, "paper", "tabular")]),
            (
                "without BIRCH (region ablation)",
                [r.curves["system_reward"] for r in _runs(runs, "paper-no-birch", "tabular")],
            ),
            (
                "with BIRCH, oversized clusters split",
                [r.curves["system_reward"] for r in _runs(runs, "paper-split", "tabular")],
            ),
        ],
        docs / "fig10_system_reward.png",
        "Fig. 10: system reward per episode (tabular)",
        "r_sys summed over the episode",
    )


def fig9(runs: list[RunResult], docs: Path, battery: int) -> None:
    _curve_figure(
        [
            (f"{sc} ({agent})", [r.curves["steps"] for r in _runs(runs, sc, agent)])
            for sc, agent in (
                ("paper", "tabular"),
                ("paper-no-birch", "tabular"),
                ("paper-split", "tabular"),
                ("paper-1500", "tabular"),
                ("paper-1500", "tabular_100m"),
            )
        ],
        docs / "fig9_steps.png",
        "Fig. 9: steps per episode",
        "steps",
        hline=battery,
    )


# ----------------------------------------------------------------------------- report
def uav_counts() -> dict[str, int]:
    """UAVs each reproduction scenario deploys on its own UE layout."""
    out = {}
    for sc in ALL_SCENARIOS:
        cfg = preset(sc["preset"]).with_overrides(sc.get("overrides", {}))
        out[sc["name"]] = plan_deployment(make_scenario(cfg, sc.get("scenario_seed", 0))).n_uavs
    return out


def _tail_mean(x: np.ndarray) -> float:
    return float(np.mean(x[-max(1, len(x) // 10) :]))


def _fmt(t: tuple[float, float, float], f: str = "{:.3f}") -> str:
    p, lo, hi = t
    if not math.isfinite(p):
        return "n/a"
    return f.format(p) + (f" [{f.format(lo)}, {f.format(hi)}]" if math.isfinite(lo) else "")


def write_report(out: Path, report: Path, mode: str, episodes: int, seeds: list[int]) -> Path:
    """The report ``report`` (Markdown) and its figures from the runs under ``out``.

    The figures go beside the report, in a folder named after it when it is ``docs/results.md``.
    """
    docs = (
        report.parent / "results"
        if report.name == "results.md" and report.parent.name == "docs"
        else report.parent
    )
    rel = "" if docs == report.parent else f"{docs.name}/"
    docs.mkdir(parents=True, exist_ok=True)
    runs = find_runs(out)
    battery = preset("paper").uav.battery_steps
    f7 = fig7(docs)
    f8 = fig8(runs, docs)
    fig10(runs, docs)
    fig9(runs, docs, battery)

    n_uavs = uav_counts()
    table = [
        "| scenario | UAVs | agent | runs | final coverage (eval) | steps (eval) | success (eval) | "
        "system reward, last 10% of training | training episodes with success, last 10% |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    cov: dict[tuple[str, str], list[float]] = {}
    for sc, agents in [*((s["name"], AGENTS) for s in SCENARIOS), (FIG9_SCENARIO["name"], FIG9_AGENTS)]:
        for ag in agents:
            rs = _runs(runs, sc, ag)
            cov[(sc, ag)] = [r.metrics.get("eval_coverage", math.nan) for r in rs]
            succ_tail = [
                _tail_mean(records.read_columns(r.path / records.EPISODES_FILE)["success"]) for r in rs
            ]
            table.append(
                f"| {sc} | {n_uavs[sc]} | {ag} | {len(rs)} | {_fmt(iqm_ci([cov[(sc, ag)]]))} | "
                f"{_fmt(iqm_ci([[r.metrics.get('eval_steps', math.nan) for r in rs]]), '{:.0f}')} | "
                f"{_fmt(iqm_ci([[r.metrics.get('eval_success', math.nan) for r in rs]]), '{:.2f}')} | "
                f"{_fmt(iqm_ci([[r.metrics.get('train_system_reward', math.nan) for r in rs]]), '{:.0f}')} | "
                f"{_fmt(iqm_ci([succ_tail]), '{:.2f}')} |"
            )

    def tail(sc: str, key: str, agent: str = "tabular") -> list[float]:
        return [_tail_mean(r.curves[key]) for r in _runs(runs, sc, agent)]

    birch, region = tail("paper", "system_reward"), tail("paper-no-birch", "system_reward")
    # verdicts are decided by the greedy evaluation, never by a training tail
    p_birch = poi_ci([cov[("paper", "tabular")]], [cov[("paper-no-birch", "tabular")]])
    fig10_ok = iqm_ci([cov[("paper", "tabular")]])[0] > iqm_ci([cov[("paper-no-birch", "tabular")]])[0]

    def eval_success(sc: str, agent: str = "tabular") -> list[float]:
        return [r.metrics.get("eval_success", math.nan) for r in _runs(runs, sc, agent)]

    def fig9_ok(sc: str, agent: str = "tabular") -> bool:  # ends before the battery on most seeds
        succ = eval_success(sc, agent)
        return bool(succ) and sum(x > 0.5 for x in succ) * 2 > len(succ)

    steps_split = tail("paper-split", "steps")
    steps_paper = tail("paper", "steps")

    def paired(sc: str, a: str, b: str) -> dict[str, Any]:
        xa = {r.seed: r.metrics.get("eval_coverage", math.nan) for r in _runs(runs, sc, a)}
        xb = {r.seed: r.metrics.get("eval_coverage", math.nan) for r in _runs(runs, sc, b)}
        common = sorted(set(xa) & set(xb))
        return paired_difference([xa[k] for k in common], [xb[k] for k in common])

    def paired_text(sc: str, a: str, b: str) -> str:
        d = paired(sc, a, b)
        return (
            f"`{sc}` {_fmt((d['mean'], d['low'], d['high']), '{:+.3f}')} "
            f"(better on {d['wins']} of {d['n']} seeds)"
        )

    beats = {sc: paired(sc, "tabular", "random_walk") for sc in ("paper", "paper-split")}

    def verdict(ok: bool) -> str:
        return "**agrees**" if ok else "**does not agree**"

    lines = [
        f"# Reproduction of Zhao, Ota and Dong ({mode} mode)",
        "",
        f"Generated by `uavrl reproduce --mode {mode}`: tabular Q-learning (Table II) for {episodes} "
        f"training episodes on seeds {seeds}; random walk and the enclosing-circle baseline as "
        f"yardsticks ({min(BASELINE_EPISODES, episodes)} episodes each, they learn nothing); "
        f"{EVAL_EPISODES} greedy evaluation episodes per run. Numbers are IQM over seeds with 95% "
        "stratified-bootstrap intervals. The interpretations behind every number are in `docs/fidelity.md`.",
        "",
        "## What the paper says, and what we measure",
        "",
        f"- **Fig. 7, eight clusters.** The paper's BIRCH gives 8 clusters; on the `paper` preset "
        f"(UE seed 0) we get {f7['clusters']} {verdict(f7['clusters'] == 8)}. But {f7['oversized']} of them "
        f"have an enclosing radius above a UAV's reach ({f7['reach']:.0f} m at the lowest altitude; "
        f"radii {f7['radii']} m): scikit-learn's threshold bounds a cluster's RMS radius, not its "
        "extent, so no position of their UAV can serve all their UEs.",
        f"- **Fig. 8, some UAVs cover all their UEs from their random deployment, the others learn to.** "
        f"UAVs serving all their UEs at the deployment, per seed: {f8['covered']} of {f8['n_uav']} "
        f"{verdict(max(f8['covered'], default=0) > 0)}: only the {f8['n_uav'] - f7['oversized']} "
        "clusters that fit a UAV's reach can be covered at all. Per-UAV return, first episode -> "
        "last 10% (mean over seeds): "
        + ", ".join(f"UAV{n} {a:.0f} -> {b:.0f}" for n, (a, b) in enumerate(zip(f8["first"], f8["last"])))
        + f"; it rises for every UAV {verdict(all(b > a for a, b in zip(f8['first'], f8['last'])))}, "
        "but no curve reaches 0, which needs every UE of the cluster served.",
        f"- **Fig. 10, BIRCH above no BIRCH.** Rule: agrees when the IQM over seeds of the greedy "
        "evaluation's final coverage of the tabular agent is higher with BIRCH than without. "
        f"P(with > without) = {_fmt(p_birch, '{:.2f}')}; "
        f"{verdict(fig10_ok)} "
        "(final coverage "
        f"{_fmt(iqm_ci([cov[('paper', 'tabular')]]))} with, "
        f"{_fmt(iqm_ci([cov[('paper-no-birch', 'tabular')]]))} without; both {n_uavs['paper']} UAVs). "
        f"The system reward in the last 10% of training, with {_fmt(iqm_ci([birch]), '{:.0f}')} vs "
        f"without {_fmt(iqm_ci([region]), '{:.0f}')}, is not on one scale: without clusters a "
        "UAV's M_total_n is an equal share of its region. The ablation changes three things at "
        "once; `uavrl reproduce --mode planner` splits it into its arms.",
        f"- **Fig. 9, steps fall below the battery ({battery}).** Rule: agrees when the greedy policy "
        "serves every UE before the battery runs out (success) on more than half of the seeds. Greedy "
        f"evaluation success: `paper` {_fmt(iqm_ci([eval_success('paper')]), '{:.2f}')} "
        f"{verdict(fig9_ok('paper'))}, `paper-split` ({n_uavs['paper-split']} UAVs, not the paper's "
        f"8) {_fmt(iqm_ci([eval_success('paper-split')]), '{:.2f}')} {verdict(fig9_ok('paper-split'))}. "
        f"Training steps in the last 10% (not the verdict): `paper` {_fmt(iqm_ci([steps_paper]), '{:.0f}')}, "
        f"`paper-split` {_fmt(iqm_ci([steps_split]), '{:.0f}')}. "
        "On the paper's own clusters full coverage is impossible (oversized clusters), so every "
        "episode runs the battery out. On the text's other range, `paper-1500` (a UAV serves "
        f"within 1500 m, BIRCH at 1200 m, UE layout 4: {n_uavs['paper-1500']} UAVs, every cluster "
        "coverable), greedy evaluation success: tabular on the paper's 20 m cells "
        f"{_fmt(iqm_ci([eval_success('paper-1500')]), '{:.2f}')} {verdict(fig9_ok('paper-1500'))}, "
        "the same learner on 100 m cells (`tabular_100m`) "
        f"{_fmt(iqm_ci([eval_success('paper-1500', 'tabular_100m')]), '{:.2f}')} "
        f"{verdict(fig9_ok('paper-1500', 'tabular_100m'))}; training steps in the last 10%: "
        f"{_fmt(iqm_ci([tail('paper-1500', 'steps')]), '{:.0f}')} (20 m), "
        f"{_fmt(iqm_ci([tail('paper-1500', 'steps', 'tabular_100m')]), '{:.0f}')} "
        "(100 m).",
        "- **Learning beats not learning** (not a claim of the paper; the first check of any learner). "
        "Greedy tabular minus random walk, final coverage, paired by seed (the same deployment "
        "and evaluation episodes): "
        + paired_text("paper", "tabular", "random_walk")
        + "; "
        + paired_text("paper-split", "tabular", "random_walk")
        + ". "
        + (
            "The tabular agent beats random walk on every seed. "
            if all(d["n"] and d["wins"] == d["n"] for d in beats.values())
            else ""
        )
        + "Minus the enclosing-circle baseline: "
        + paired_text("paper", "tabular", "mec_hover")
        + "; "
        + paired_text("paper-split", "tabular", "mec_hover")
        + ": the geometric answer, which "
        "needs no training, is far ahead (why: docs/analysis.md).",
        "",
        "## Table",
        "",
        *table,
        "",
        "## Figures",
        "",
        f"![Fig. 7]({rel}fig7_clusters.png)",
        "",
        f"![Fig. 8]({rel}fig8_reward_per_uav.png)",
        "",
        f"![Fig. 9]({rel}fig9_steps.png)",
        "",
        f"![Fig. 10]({rel}fig10_system_reward.png)",
        "",
    ]
    atomic_write_text(report, "\n".join(lines))
    verdicts = {
        "Fig. 7 (8 clusters)": f7["clusters"] == 8,
        "Fig. 8 (some UAVs covered at deployment)": max(f8["covered"], default=0) > 0,
        "Fig. 9 (steps below the battery, paper-1500)": fig9_ok("paper-1500"),
        "Fig. 10 (BIRCH above no BIRCH)": fig10_ok,
    }
    print("\n".join(headline(mode, episodes, seeds, verdicts, report, docs, out)))
    return report


def headline(
    mode: str,
    episodes: int,
    seeds: list[int],
    verdicts: dict[str, bool],
    report: Path,
    figures: Path,
    out: Path,
) -> list[str]:
    """What ``uavrl reproduce`` says at the end: each figure's verdict, and where the files are."""
    agree = sum(verdicts.values())
    lines = [
        f"reproduced the paper ({mode}: tabular Q-learning, {episodes} episodes, seeds {seeds}): "
        f"{agree} of {len(verdicts)} checked claims agree"
    ]
    lines += [f"  {'agrees        ' if ok else 'does not agree'}  {claim}" for claim, ok in verdicts.items()]
    lines += [
        f"report: {report} (why each verdict, the table); figures: {figures}/fig*.png; runs: {out}",
    ]
    return lines
