"""What a ``uavrl tune`` study writes about itself: the trials as CSV, the study's page (its
header, the machines, the trials and the chosen point) and the shipped configuration's record."""

from __future__ import annotations

import datetime
from typing import Any


def rung_stops(episodes: int, rungs: int) -> list[int]:
    """The training episodes after which a trial reports (and may be pruned): ``rungs`` even steps."""
    return sorted({max(1, round(episodes * (k + 1) / rungs)) for k in range(rungs)})


def trials_csv(study: Any) -> str:
    """Every trial of ``study`` as CSV: number, state, value, duration, parameters, the
    intermediate values (``rung_<episodes>``) and the wall-clock it took."""
    import csv
    import io

    params = sorted({k for t in study.trials for k in t.params})
    rungs = sorted({k for t in study.trials for k in t.intermediate_values})
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(["number", "state", "value", "wall_s", *params, *(f"rung_{k}" for k in rungs)])
    for t in study.trials:
        writer.writerow(
            [t.number, t.state.name, t.value, t.user_attrs.get("wall_s")]
            + [t.params.get(k) for k in params]
            + [t.intermediate_values.get(k) for k in rungs]
        )
    return buf.getvalue()


def _machines(study: Any) -> str:
    """Where the trials ran, as they recorded it: ", on machines with 2 CPUs" (or nothing known)."""
    cpus = sorted({int(t.user_attrs["cpus"]) for t in study.trials if "cpus" in t.user_attrs})
    return f", on machines with {' or '.join(map(str, cpus))} CPUs" if cpus else ""


def study_header(budget: dict, study: Any, commands: list[str], study_dir: str) -> str:
    """The shipped file's header: the study's stored budget and its trials, as they ran."""
    best = study.best_trial
    wall = sum(float(t.user_attrs.get("wall_s", 0.0)) for t in study.trials)
    states = [t.state.name for t in study.trials]
    n_done, n_running = states.count("COMPLETE"), states.count("RUNNING")
    layouts, pool = budget["layouts"], budget["pool"]
    on = f"{budget['kind']} '{budget['target']}'"
    if pool is None:
        what = f"({'training ' if budget['kind'] == 'task' else ''}layouts {layouts} only).\n"
        per = f"{budget['episodes']} training episodes x {len(layouts)} layout(s) x "
    else:
        what = (
            f"(trained on its training layouts {pool}, a new one every episode;\n# scored on "
            f"validation layouts {layouts}, training layouts held out of the pool).\n"
        )
        per = f"{budget['episodes']} training episodes on the pool, scored on {len(layouts)} layout(s), x "
    return (
        f"# {budget['agent']} tuned with Optuna on {on} {what}"
        f"# Budget per trial: {per}"
        f"{len(budget['seeds'])} seed(s) {budget['seeds']}, scored by {budget['eval_episodes']} greedy "
        f"evaluation episode(s) each.\n"
        f"# Trials: {len(states)} ({len(states) - n_done - n_running} pruned or failed"
        + (f", {n_running} unfinished (running or killed)" if n_running else "")
        + f"); TPE sampler (seed {budget['sampler_seed']}), median pruner over "
        f"{len(rung_stops(budget['episodes'], budget['rungs']))} rungs.\n"
        f"# Best trial {best.number}: mean evaluation coverage {best.value:.3f}. The best of "
        f"{len(states)} short trials,\n# not converged values.\n"
        f"# Date: {datetime.date.today().isoformat()}. Study: {study_dir} (trials.csv, command.txt).\n"
        f"# Wall-clock of the trials: {wall:.0f} s in all{_machines(study)}.\n"
        + (f"# Fixed in every trial (not searched): {budget['params']}\n" if budget.get("params") else "")
        + "".join(f"# Command: {c}\n" for c in commands)
    )


def study_page(budget: dict, study: Any, commands: list[str], study_dir: str) -> str:
    """The study as a Markdown page: its budget (the shipped file's header), every trial (state,
    value, wall-clock, parameters, the rungs) best first, and the best trial's parameters."""
    header = [
        line.removeprefix("#").strip()
        for line in study_header(budget, study, commands, study_dir).splitlines()
    ]
    prose = " ".join(line for line in header if line and not line.startswith("Command: "))
    params = sorted({k for t in study.trials for k in t.params})
    rungs = sorted({k for t in study.trials for k in t.intermediate_values})
    head = ["trial", "state", "value", "wall s", *params, *(f"after {k} ep." for k in rungs)]

    def cell(value: Any) -> str:
        return f"{value:.3g}" if isinstance(value, float) else str(value)

    def order(t: Any) -> tuple[int, float]:
        return (0 if t.state.name == "COMPLETE" else 1, -(t.value or 0.0))

    rows = []
    for t in sorted(study.trials, key=order):
        value = "" if t.value is None else f"{t.value:.3f}"
        wall = t.user_attrs.get("wall_s")
        cells = [str(t.number), t.state.name.lower(), value, "" if wall is None else f"{wall:.0f}"]
        cells += [cell(t.params.get(k, "")) for k in params]
        cells += ["" if k not in t.intermediate_values else f"{t.intermediate_values[k]:.3f}" for k in rungs]
        rows.append("| " + " | ".join(cells) + " |")
    best = study.best_trial
    chosen = ", ".join(f"{k}: {cell(v)}" for k, v in best.params.items())
    return "\n".join(
        [
            f"# Tuning study: `{budget['agent']}` on {budget['kind']} `{budget['target']}`",
            "",
            "Written by `uavrl tune ... --md` (the commands below); the value is the mean greedy final "
            "coverage on the scored layouts, never the task's evaluation layouts.",
            "",
            prose,
            "",
            *(f"- `{c}`" for c in commands),
            "",
            "| " + " | ".join(head) + " |",
            "|" + "---|" * len(head),
            *rows,
            "",
            f"Best trial {best.number} ({best.value:.3f}): {chosen}.",
            "",
        ]
    )


def shipped_variant(budget: dict) -> dict[str, str]:
    """The ``variant`` block of a shipped file (:mod:`uavrl.agents.variants`): put in
    ``agents/configs/``, the file is a named configuration of the agent tuned, paired on the
    leaderboard with that agent; elsewhere it is a parameter file (``NAME@FILE``)."""
    agent = str(budget["agent"]).partition("@")[0]
    on = f"{budget['kind']} '{budget['target']}'"
    out = {
        "agent": agent,
        "summary": f"`{agent}` tuned with Optuna on {on} (the file's header states the study).",
        "untuned": agent,
    }
    if budget["kind"] != "preset":  # made for one task: not among the leaderboard's default agents
        out["tuned_for"] = str(budget["target"])
    return out
