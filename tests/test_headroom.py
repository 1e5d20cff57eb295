"""Task tracks, the standard split, the held reference of the dynamic tasks and the headroom rule."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments.board import headroom as hr
from uavrl.experiments.board.held_reference import (
    NON_LEARNING,
    PLAYED_VERSIONS,
    held_reference,
    layout_values,
    played_key,
)
from uavrl.experiments.board.references import dynamic_reference_key, is_dynamic, read_references

from uavrl.core.errors import ConfigError
from uavrl.tasks.registry import MIN_RUNS_PER_CELL, TaskSpec, get_task, standard_split, tasks

DOCS = Path(__file__).resolve().parents[1] / "docs"
TABLE = DOCS / "headroom.json"


def test_the_track_is_checked_and_left_out_of_the_hash() -> None:
    task = get_task("paper-voice-v1")
    moved = dataclasses.replace(task, track="paper")
    assert moved.spec_hash() == task.spec_hash()  # ranked elsewhere, the same task
    assert dataclasses.replace(task, train_episodes=11).spec_hash() != task.spec_hash()
    with pytest.raises(ConfigError, match="track"):
        TaskSpec("x", 1, "bad track", track="learning")
    assert {get_task(t).track for t in ("paper-v1", "paper-1level-v1", "paper-1500-v1")} == {"paper"}


def test_the_standard_split_is_held_out_with_one_uav_count_and_enough_runs() -> None:
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.scenario import make_scenario

    task = get_task("paper-voice-v1")
    split = standard_split(task)
    assert not set(split.train_pool) & set(split.eval_layouts)
    assert len(split.eval_layouts) >= 10 and len(split.seeds) >= 3
    assert split.runs_per_cell(task.eval_episodes) >= MIN_RUNS_PER_CELL
    assert all(k < 1000 for k in split.train_pool) and all(k >= 1000 for k in split.eval_layouts)
    counts = {
        plan_deployment(make_scenario(task.config(0), k)).n_uavs
        for k in split.train_pool + split.eval_layouts
    }
    assert counts == {split.n_uavs}
    assert standard_split(task, fixed_n_uavs=False).eval_layouts == task.eval_layouts


def test_the_held_reference_is_the_best_policy() -> None:
    values = {name: 0.1 * i for i, name in enumerate(NON_LEARNING)}
    assert held_reference(values) == (max(values.values()), NON_LEARNING[-1])
    values = dict.fromkeys(NON_LEARNING, 0.5)
    assert held_reference(values) == (0.5, "planner")  # a tie goes to the re-planner


def _table() -> dict:
    if not TABLE.exists():
        pytest.fail(f"{TABLE} missing: write it with `uavrl headroom --all`")
    return json.loads(TABLE.read_text())


def test_on_every_evaluation_layout_of_every_dynamic_task_no_shipped_policy_beats_the_reference() -> None:
    dynamic = _table()["dynamic"]
    for tid, task in tasks().items():
        if not is_dynamic(task):
            continue
        rows = dynamic[tid]["rows"]
        assert sorted(r["layout"] for r in rows) == sorted(task.eval_layouts), tid
        for r in rows:
            assert all(r["held"] >= r[name] for name in NON_LEARNING), (tid, r["layout"])
            assert r["held"] - r["planner_static"] >= 0 and r["held"] - r["circle"] >= 0


def test_from_the_plan_cache_no_shipped_policy_beats_the_reference_on_any_evaluation_layout() -> None:
    """Every evaluation layout of every dynamic task, read from the committed plan cache under the
    current code's keys (the planner's, the re-planner's and each policy's version), not from the
    table: every shipped non-learning policy's value is the table's, the held reference is the
    best of them, and it is at least each (``planner_static`` and the circle centres included)."""
    from uavrl.experiments.board.held_reference import LOOKAHEAD

    cache = read_references(DOCS / "leaderboard" / "references.json")
    dynamic = _table()["dynamic"]
    played_as = {"circle": "mec_hover", "greedy": "greedy", "random_walk": "random_walk"}
    played_as |= {"hindsight": "hindsight", LOOKAHEAD: LOOKAHEAD}
    checked = 0
    for tid, task in tasks().items():
        if not is_dynamic(task):
            continue
        rows = {r["layout"]: r for r in dynamic[tid]["rows"]}
        assert sorted(rows) == sorted(task.eval_layouts), tid
        for layout, row in rows.items():
            key = dynamic_reference_key(task, layout, row["seed"])
            assert key in cache, (tid, layout, "re-planner not cached under the current key")
            values = {name: float(cache[key][name]) for name in ("planner", "planner_static", "hover")}
            for name, agent in played_as.items():
                key = played_key(task, agent, layout, row["seed"])
                if name == LOOKAHEAD and key not in cache and LOOKAHEAD not in row:
                    continue  # not measured on this task
                assert key in cache, (tid, layout, f"{name} not cached under the current key")
                values[name] = float(cache[key]["value"])
            for name, value in values.items():
                assert value == pytest.approx(row[name], abs=1e-12), (tid, layout, name)
            held = max(values.values())
            assert held == pytest.approx(row["held"], abs=1e-12), (tid, layout)
            assert all(held >= v for v in values.values())
            checked += 1
    assert checked >= 12 * 9  # the 9 dynamic tasks (disaster-v4 included) x 12 layouts


def test_a_sample_of_the_table_recomputes_exactly() -> None:
    """energy-v1's first evaluation layout played again (its plan from the committed cache)."""
    task = get_task("energy-v1")
    cache = read_references(DOCS / "leaderboard" / "references.json")
    layout = task.eval_layouts[0]
    cache.pop(dynamic_reference_key(task, layout, 0), None)  # roll the references out again
    for name in PLAYED_VERSIONS:  # and play every cached policy again
        cache.pop(played_key(task, name, layout, 0), None)
    values = layout_values(task, layout, 0, cache)
    row = next(r for r in _table()["dynamic"][task.id]["rows"] if r["layout"] == layout)
    for name in NON_LEARNING:
        assert values[name] == pytest.approx(row[name], abs=1e-12), name


def test_the_headroom_verdict_applies_each_part_of_the_rule() -> None:
    task = get_task("paper-voice-v1")
    good = {
        "planner": 0.8,
        "hover": 0.4,
        "best_baseline": 0.6,
        "targets": 150,
        "circle_at_threshold": 0.5,
        "circle_at_1bps": 0.7,
    }
    assert hr.verdict(task, [good])["ranked"]
    for change, part in (
        ({"hover": 0.65}, "planner - hover"),
        ({"best_baseline": 0.75}, "planner - best baseline"),
        ({"targets": 99}, "targets"),
        ({"circle_at_1bps": 0.55}, "radio does not bind"),
    ):
        v = hr.verdict(task, [{**good, **change}])
        assert not v["ranked"] and part in v["fails"], part
    paper = get_task("paper-v1")  # 1 kbit/s: the radio is not said to bind there
    assert hr.verdict(paper, [{**good, "circle_at_1bps": 0.5}])["ranked"]
    assert np.isclose(hr.verdict(task, [good])["radio_gap"], 0.2)


def test_every_task_on_the_standard_track_meets_the_headroom_rule() -> None:
    """The committed table (``uavrl headroom``) says so for every standard-track task, on its own
    evaluation layouts and on its standard split's held-out ones (``--split standard``), and the
    paper-track ones are those it finds below the rule on either or a newer version supersedes."""
    from uavrl.tasks.registry import SUPERSEDED

    table = _table()
    static = {r["task"]: r for r in table["static"]}
    on_split = hr.measured_verdicts(TABLE, split="standard")
    for tid, task in tasks().items():
        if is_dynamic(task):
            verdict = table["dynamic"][tid]["verdict"]
        else:
            assert tid in static and static[tid]["rows"], (
                f"{tid} not measured: `uavrl headroom --tasks {tid} --first 3`"
            )
            verdict = static[tid]["verdict"]
        if tid in SUPERSEDED:
            assert task.track == "paper", tid
            continue
        if task.track == "standard":
            assert tid in on_split, f"{tid} not measured: `uavrl headroom --split standard --tasks {tid}`"
        # standard: meets the rule on both; a task not measured on the split yet stays on the paper's
        ranked = verdict["ranked"] and on_split.get(tid, (False, []))[0]
        assert ranked == (task.track == "standard"), (tid, verdict, on_split.get(tid))


def test_the_static_table_states_the_certified_bound() -> None:
    """A row with a bound shows it, its ratio to the planner and the interference-free bound."""
    task = get_task("paper-voice-v1")
    row = {
        "planner": 0.75,
        "bound": 0.78,
        "interference_free": 0.82,
        "hover": 0.4,
        "best_baseline": 0.6,
        "targets": 200,
        "circle_at_threshold": 0.5,
        "circle_at_1bps": 0.7,
    }
    result = {"task": task.id, "rows": [row], "mean": row, "verdict": hr.verdict(task, [row])}
    page = hr.markdown([result], "uavrl headroom")
    header = next(line for line in page.splitlines() if line.startswith("| task |"))
    line = next(line for line in page.splitlines() if line.startswith("| paper-voice-v1 |"))
    cells = dict(zip([c.strip() for c in header.split("|")], [c.strip() for c in line.split("|")]))
    assert cells["bound"] == "0.780"
    assert cells["bound / planner"] == "1.040"
    assert cells["interference-free"] == "0.820"
    no_bound = {**result, "mean": {k: v for k, v in row.items() if k not in ("bound", "interference_free")}}
    line = hr.markdown([no_bound], "uavrl headroom").splitlines()[-1]
    assert line.count("|") == header.count("|")


def test_committed_bounds_are_above_the_planner_on_every_static_row() -> None:
    """Every static row of the committed table with a certified bound: the planner, the circle
    centres and every played baseline (each ends on a placement) <= bound <= interference-free bound."""
    rows = [r for t in _table()["static"] for r in t["rows"] if "bound" in r]
    for r in rows:
        for name in ("planner", "circle_at_threshold", "circle", "greedy", "random_walk", "best_baseline"):
            assert r[name] <= r["bound"] + 1e-12, (r["task"], r["layout"], name)
        assert r["bound"] <= r["interference_free"] + 1e-12, (r["task"], r["layout"])


def test_where_the_look_ahead_reference_was_measured_it_holds_the_static_plan_and_the_circle():
    """By construction (a rollout comparison in a copy of the world) on every measured layout."""
    dynamic = _table()["dynamic"]
    measured = [r for h in dynamic.values() for r in h["rows"] if "lookahead" in r]
    for r in measured:
        assert r["lookahead"] >= r["planner_static"] - 1e-12, (r["task"], r["layout"])
        assert r["lookahead"] >= r["circle"] - 1e-12, (r["task"], r["layout"])
        assert r["held"] >= r["lookahead"]


def test_measured_verdicts_read_the_table_and_nothing_else(tmp_path):
    verdicts = hr.measured_verdicts(TABLE)
    assert verdicts["paper-voice-v1"] == (True, [])
    ranked, fails = verdicts["highrise-urban-voice-v1"]
    assert not ranked and "planner - hover" in fails
    assert hr.measured_verdicts(tmp_path / "missing.json") == {}
    (tmp_path / "bad.json").write_text("[1, 2]")
    assert hr.measured_verdicts(tmp_path / "bad.json") == {}


def test_the_standard_split_section_is_measured_on_the_layouts_the_standard_track_scores() -> None:
    """``uavrl headroom --split standard``: every row is a held-out evaluation layout of the task's
    standard split, the task is on the standard track, and each static row's planner is the plan
    cache's reference of that layout; a dynamic row's held reference is its best policy."""
    from uavrl.experiments.board.references import reference_key

    from uavrl.tasks.registry import held_out_split

    section = _table()["standard"]
    cache = read_references(DOCS / "leaderboard" / "references.json")
    assert section["commands"] and all(
        c.startswith("uavrl headroom --split standard") for c in section["commands"]
    )
    assert len(section["static"]) >= 10 and len(section["dynamic"]) >= 3
    for r in section["static"]:
        task = get_task(r["task"])
        # a task measured there is on the standard track, or was moved off it by that measurement
        assert r["rows"] and (task.track == "standard") == r["verdict"]["ranked"], task.id
        split = set(held_out_split(task).eval_layouts)
        for row in r["rows"]:
            assert row["layout"] in split, (task.id, row["layout"])
            assert row["planner"] == cache[reference_key(task, row["layout"])]["planner"]
        assert r["verdict"] == hr.verdict(task, r["rows"])
    for tid, h in section["dynamic"].items():
        assert (get_task(tid).track == "standard") == h["verdict"]["ranked"], tid
        split = set(held_out_split(get_task(tid)).eval_layouts)
        for row in h["rows"]:
            names = [*NON_LEARNING, *(["lookahead"] if "lookahead" in row else [])]
            assert row["layout"] in split and row["held"] == max(row[n] for n in names)


def test_the_two_sections_merge_apart(tmp_path) -> None:
    """A run on one split replaces its own section's rows only; the page renders both."""
    from uavrl.experiments.commands import headroom as cmd

    table = _table()
    path = tmp_path / "headroom.json"
    path.write_text(json.dumps(table))
    row = next(r for r in table["standard"]["static"] if r["task"] == "paper-voice-v1")
    changed = {**row, "rows": row["rows"][:1]}
    changed["verdict"] = hr.verdict(get_task("paper-voice-v1"), changed["rows"])
    merged = cmd._merge(
        path, [changed], {}, "standard", "uavrl headroom --split standard --tasks paper-voice-v1"
    )
    assert merged["static"] == table["static"] and merged["dynamic"] == table["dynamic"]
    got = next(r for r in merged["standard"]["static"] if r["task"] == "paper-voice-v1")
    assert len(got["rows"]) == 1
    assert len(merged["standard"]["static"]) == len(table["standard"]["static"])
    page = cmd.render(merged)
    assert page.count("| paper-voice-v1 |") == 2 and cmd.STANDARD_TITLE in page
    assert hr.measured_verdicts(path, split="standard")["generalize-v1"][0] is False


def test_a_named_paper_track_task_is_measured_on_the_layouts_the_standard_track_would_score() -> None:
    """``--split standard --tasks T`` on a paper-track task measures its held-out split (how a move
    to the standard track is decided); a standard-track task's layouts are its standard split's."""
    from uavrl.experiments.commands.headroom import split_layouts

    from uavrl.tasks.registry import held_out_split

    paper = get_task("mobile-v1")
    assert paper.track == "paper"
    with pytest.raises(ConfigError):
        standard_split(paper)
    assert split_layouts(paper, "standard") == list(held_out_split(paper).eval_layouts)
    assert split_layouts(paper, "eval") == list(paper.eval_layouts)
    ranked = get_task("paper-voice-v1")
    assert split_layouts(ranked, "standard") == list(standard_split(ranked).eval_layouts)


def test_the_bound_table_takes_the_standard_split_layouts(tmp_path) -> None:
    """``uavrl headroom --bounds-only --split standard`` bounds the split's held-out layouts: the
    table's row is over exactly the layouts handed, each its tightest cached entry (nothing is
    searched for where every one is cached)."""
    import shutil

    from uavrl.experiments.board.certified import bound_table, read_bounds, tightest_entry

    (tmp_path / "leaderboard").mkdir()
    for name in ("references.json", "bounds.json"):
        shutil.copy(DOCS / "leaderboard" / name, tmp_path / "leaderboard" / name)
    task = get_task("dense-urban-voice-v1")
    bounds = read_bounds(tmp_path / "leaderboard" / "bounds.json")
    beyond = [L for L in standard_split(task).eval_layouts if L not in task.eval_layouts]
    chosen = [L for L in beyond if tightest_entry(task, L, bounds)][:3]
    assert len(chosen) == 3, (
        "no bound on the split's own layouts: uavrl headroom --bounds-only --split standard"
    )
    (row,) = bound_table([task], tmp_path, report=lambda r: None, layouts_of=lambda t: chosen)
    assert row["layouts"] == 3
    expected = np.mean([tightest_entry(task, L, bounds)["coverage"] for L in chosen])
    assert row["bound"] == pytest.approx(expected, abs=1e-12)


def test_a_run_stopped_after_its_first_task_keeps_what_that_task_computed(tmp_path, monkeypatch) -> None:
    """``uavrl headroom`` saves the plan cache after every task: a run stopped in its second task
    (a look-ahead takes minutes a layout) keeps the first task's new entries; the tables, written
    at the end, are not written, and nothing already cached is lost."""
    import shutil

    from uavrl.experiments.cli import main

    (tmp_path / "leaderboard").mkdir()
    for name in ("references.json", "bounds.json"):
        shutil.copy(DOCS / "leaderboard" / name, tmp_path / "leaderboard" / name)
    before = read_references(tmp_path / "leaderboard" / "references.json")
    old_key = next(iter(before))
    new_key = "f" * 16 + old_key[16:]  # an entry no cache holds, shaped as the old one
    assert new_key not in before
    calls: list[str] = []

    def one_task_then_stopped(task, cache, layouts, **_kwargs):
        calls.append(task.id)
        if len(calls) == 2:
            raise KeyboardInterrupt  # the user's Ctrl-C in the second task
        cache[new_key] = dict(before[old_key])
        return {"task": task.id, "verdict": {}}

    monkeypatch.setattr(hr, "task_headroom", one_task_then_stopped)
    code = main(["headroom", "--docs", str(tmp_path), "--tasks", "paper-voice-v1", "urban-voice-v1"])
    assert code != 0  # "uavrl headroom: interrupted"
    assert calls == ["paper-voice-v1", "urban-voice-v1"]
    after = read_references(tmp_path / "leaderboard" / "references.json")
    assert after[new_key] == before[old_key]
    assert all(after[k] == v for k, v in before.items())
    assert not (tmp_path / "headroom.md").exists()


_STOPPABLE_RUN = '''
import json, sys, time
from pathlib import Path
from uavrl.experiments.board import headroom as hr
from uavrl.experiments.board.references import reference_key
from uavrl.experiments.cli import main

log, template, hang = Path(sys.argv[1]), json.loads(Path(sys.argv[2]).read_text()), sys.argv[3] == "hang"


def computed_or_read(task, layout, cache, bounds=None, compute_bounds=True):
    """The contract of the real layout_headroom at no cost: a cached plan is read, a missing one is
    computed (logged) and put into the cache; the second computed layout of a hanging run never ends."""
    key = reference_key(task, layout)
    if key not in cache:
        done = log.read_text().split() if log.exists() else []
        with log.open("a") as f:
            f.write(f"{layout}\\n")
        if hang and len(done) == 1:
            while True:  # killed here, inside the task, after its first layout
                time.sleep(0.05)
        cache[key] = dict(template)
    row = {k: 0.5 for k in ("planner", "hover", "circle", "greedy", "random_walk", "best_baseline")}
    row.update(task=task.id, layout=int(layout), targets=200, circle_at_threshold=0.5, circle_at_1bps=0.5)
    return row


hr.layout_headroom = computed_or_read
sys.exit(main(["headroom", *sys.argv[4:]]))
'''


def test_a_run_killed_inside_a_task_keeps_every_layout_it_finished(tmp_path) -> None:
    """``uavrl headroom`` merges the plan cache after every layout: a run SIGKILLed in its second
    new layout of one task keeps the first (never computed again by the rerun) and every entry the
    cache held; the rerun computes only the layouts still missing."""
    import os
    import shutil
    import signal
    import subprocess
    import sys
    import time

    from uavrl.experiments.board.references import reference_key

    from uavrl.tasks.registry import held_out_split

    task = get_task("paper-voice-v1")
    split = list(held_out_split(task).eval_layouts)
    (tmp_path / "leaderboard").mkdir()
    for name in ("references.json", "bounds.json"):
        shutil.copy(DOCS / "leaderboard" / name, tmp_path / "leaderboard" / name)
    path = tmp_path / "leaderboard" / "references.json"
    cache = json.loads(path.read_text())
    cached = [L for L in split if reference_key(task, L) in cache]
    missing = cached[-3:]
    assert len(missing) == 3
    template = cache[reference_key(task, cached[0])]
    for L in missing:  # three layouts of the task to plan again
        del cache[reference_key(task, L)]
    path.write_text(json.dumps(cache))
    before = read_references(path)
    (tmp_path / "template.json").write_text(json.dumps(template))
    script = tmp_path / "run.py"
    script.write_text(_STOPPABLE_RUN)
    log = tmp_path / "computed.txt"
    args = [
        "--docs",
        str(tmp_path),
        "--split",
        "standard",
        "--tasks",
        task.id,
        "--layouts",
        *map(str, missing),
    ]
    cmd = [sys.executable, str(script), str(log), str(tmp_path / "template.json")]
    proc = subprocess.Popen([*cmd, "hang", *args], start_new_session=True)
    try:
        while proc.poll() is None and len(log.read_text().split() if log.exists() else []) < 2:
            time.sleep(0.05)  # until the second new layout has started
        assert proc.poll() is None, "the run ended before it was killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
    first, second = (int(x) for x in log.read_text().split())
    assert [first, second] == missing[:2]  # the split's order
    kept = read_references(path)
    assert kept[reference_key(task, first)] == template  # the finished layout survived the kill
    assert reference_key(task, second) not in kept
    assert all(kept[k] == v for k, v in before.items())  # nothing cached before is lost
    assert not (tmp_path / "headroom.md").exists()

    log.write_text("")
    rerun = subprocess.run([*cmd, "finish", *args], capture_output=True, text=True)
    assert rerun.returncode == 0, rerun.stderr
    assert [int(x) for x in log.read_text().split()] == missing[1:]  # the killed layout and the last only
    after = read_references(path)
    assert all(after[reference_key(task, L)] == template for L in missing)
    assert all(after[k] == v for k, v in before.items())
    table = json.loads((tmp_path / "headroom.json").read_text())["standard"]["static"]
    assert [r["layout"] for r in table[0]["rows"]] == [L for L in split if reference_key(task, L) in after]


def test_first_past_the_layout_count_and_an_unknown_layout_are_refused(tmp_path, capsys) -> None:
    """``--first K`` beyond the layouts a chosen task has, and a ``--layouts`` entry of none of
    them, are refused in one line naming the argument, its value and the allowed range, before
    anything is measured or written."""
    from uavrl.experiments.cli import main

    from uavrl.tasks.registry import held_out_split

    task = get_task("paper-voice-v1")
    n_eval, n_split = len(task.eval_layouts), len(held_out_split(task).eval_layouts)
    for argv, field, value, allowed in [
        (["--first", str(n_eval + 1)], "--first", n_eval + 1, f"0 to {n_eval} "),
        (["--split", "standard", "--first", str(n_split + 1)], "--first", n_split + 1, f"0 to {n_split} "),
        (["--layouts", "999999"], "--layouts", 999999, "an evaluation layout of the eval split"),
    ]:
        code = main(["headroom", "--docs", str(tmp_path), "--tasks", task.id, *argv])
        err = capsys.readouterr().err.strip()
        assert code != 0
        assert len(err.splitlines()) == 1, err
        assert f"{field} = {value}" in err and allowed in err, err
    assert list(tmp_path.iterdir()) == []


def test_the_held_reference_table_hands_each_layout_to_its_caller_as_it_is_done(monkeypatch) -> None:
    """``reference_table(after_layout=...)`` is called after each layout's rows (where ``uavrl
    headroom`` merges the plan cache), with the layout's entries already in the cache."""
    from uavrl.experiments.board import held_reference as held

    task = get_task("aftershock-v2")
    names = (*NON_LEARNING, "hindsight_lead")
    seen: list[tuple[int, bool]] = []

    def values(task, layout, seed, cache, with_lookahead=False):
        cache[f"k{layout}"] = {"value": 0.5}
        return {n: 0.1 * (i + 1) for i, n in enumerate(names)}

    monkeypatch.setattr(held, "layout_values", values)
    cache: dict = {}
    rows = held.reference_table(
        task, cache, [5, 3, 9], after_layout=lambda L: seen.append((L, f"k{L}" in cache))
    )
    assert seen == [(5, True), (3, True), (9, True)]
    assert [r["layout"] for r in rows] == [5, 3, 9]


def test_no_bounds_searches_for_no_bound_on_the_own_layouts(tmp_path, monkeypatch) -> None:
    """``--no-bounds`` hands the table ``compute_bounds=False`` on the own layouts (the default
    searches there), records itself in the command, and is refused beside ``--bounds-only``."""
    import shutil

    from uavrl.experiments.cli import main

    (tmp_path / "leaderboard").mkdir()
    for name in ("references.json", "bounds.json"):
        shutil.copy(DOCS / "leaderboard" / name, tmp_path / "leaderboard" / name)
    seen: list[bool] = []
    row = {
        "task": "paper-voice-v1",
        "layout": 1000,
        "planner": 0.75,
        "hover": 0.4,
        "circle": 0.6,
        "greedy": 0.5,
        "random_walk": 0.4,
        "best_baseline": 0.6,
        "targets": 200,
        "circle_at_threshold": 0.6,
        "circle_at_1bps": 0.8,
    }

    def table(task, cache, layouts, **kwargs):
        seen.append(kwargs["compute_bounds"])
        return {
            "task": task.id,
            "layouts": [1000],
            "rows": [row],
            "mean": row,
            "verdict": hr.verdict(task, [row]),
        }

    monkeypatch.setattr(hr, "task_headroom", table)
    base = ["headroom", "--docs", str(tmp_path), "--tasks", "paper-voice-v1", "--out", str(tmp_path / "out")]
    assert main(base) == 0
    assert main([*base, "--no-bounds"]) == 0
    assert seen == [True, False]
    assert "--no-bounds" in (tmp_path / "out" / "headroom.json").read_text()
    assert main([*base, "--no-bounds", "--bounds-only"]) != 0
    assert seen == [True, False]
