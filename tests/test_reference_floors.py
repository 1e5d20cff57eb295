"""A static task's reference is never below a placement the project has found, and never lowered.

Against the committed caches (``docs/leaderboard/references.json``, ``bounds.json``,
``reference_floors.json``): every placement a search stored is re-scored by the simulator and
compared with the reference of its layout, itself re-scored from its positions; every floor is
met. And on copies: a lowered or lost entry is caught, a better stored placement raises a plan.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
from uavrl.experiments.board import incumbents, references
from uavrl.experiments.board.certified import raise_references
from uavrl.experiments.board.references import config_hash, plan_key, single_layout_sim

from uavrl.tasks import planner
from uavrl.tasks.registry import get_task, tasks

DOCS = Path("docs")


def _static_tasks_by_digest() -> dict[str, object]:
    out = {}
    for task in tasks().values():
        if not references.is_dynamic(task):
            out.setdefault(config_hash(task, first_state=True), task)
    return out


def test_every_stored_placement_is_at_most_the_reference_of_its_layout() -> None:
    """For every static task and every layout whose plan is cached, each placement stored in the
    bound cache, re-scored by the simulator, covers no more than the reference; and the reference's
    coverage is its own positions' coverage re-scored (no number copied)."""
    cache = references.load_references(DOCS)
    by_digest = _static_tasks_by_digest()
    checked = 0
    for (digest, layout), placements in sorted(incumbents.read_placements(DOCS).items()):
        task = by_digest.get(digest)
        key = plan_key(digest, layout)
        if task is None or key not in cache:
            continue
        sim = single_layout_sim(task, layout)
        own = incumbents.rescored(sim, cache[key]["positions"])
        assert abs(own - cache[key]["planner"]) < 1e-12, key
        for pos in placements:
            assert incumbents.usable(pos, sim), key
            assert incumbents.rescored(sim, pos) <= cache[key]["planner"] + 1e-12, key
        checked += 1
    assert checked >= 14  # the layouts where the certified bound's search beat the planner


def test_every_reference_meets_its_floor() -> None:
    """No committed static reference is below the coverage it once reached, and none is lost."""
    floors = incumbents.read_floors(DOCS)
    assert len(floors) >= 100
    assert incumbents.floor_violations(DOCS) == []


def _copy_docs(tmp_path: Path) -> Path:
    (tmp_path / "leaderboard").mkdir()
    for name in ("references.json", "bounds.json", "reference_floors.json"):
        shutil.copy(DOCS / "leaderboard" / name, tmp_path / "leaderboard" / name)
    return tmp_path


def test_a_lowered_or_lost_reference_is_caught(tmp_path: Path) -> None:
    docs = _copy_docs(tmp_path)
    path = docs / "leaderboard" / "references.json"
    data = json.loads(path.read_text())
    task = get_task("highrise-urban-voice-v2")
    key = plan_key(config_hash(task, first_state=True), 1000)
    floor = incumbents.read_floors(docs)[key]
    data[key] = {**data[key], "planner": floor - 0.005}  # what a re-run of the planner would write
    path.write_text(json.dumps(data))
    assert [v.split(":")[0] for v in incumbents.floor_violations(docs)] == [key]
    del data[key]
    path.write_text(json.dumps(data))
    assert "missing" in incumbents.floor_violations(docs)[0]


def test_a_floor_is_never_lowered(tmp_path: Path) -> None:
    docs = _copy_docs(tmp_path)
    key = next(iter(incumbents.read_floors(docs)))
    before = incumbents.read_floors(docs)[key]
    incumbents.update_floors(docs, {key: before - 0.1, "0000000000000000/planner1/7": 0.5})
    after = incumbents.read_floors(docs)
    assert after[key] == before
    assert after["0000000000000000/planner1/7"] == 0.5


def _circle_entry(sim) -> dict:
    centres = planner.circle_centres(sim)
    cov = incumbents.rescored(sim, centres)
    return {
        "planner": cov,
        "circle": cov,
        "bound": 1.0,
        "positions": centres.tolist(),
        "n_uavs": sim.n_uavs,
        "levels_used": sorted({int(z) for z in centres[:, 2]}),
        "seconds": 0.0,
    }


def test_raised_entry_takes_the_best_placement_that_covers_more() -> None:
    """Served counts checked against the simulator's own per-UAV counts of each placement."""
    task = get_task("paper-v1")
    sim = single_layout_sim(task, 1001)
    entry = _circle_entry(sim)
    plan = references.load_references(DOCS)[plan_key(config_hash(task, first_state=True), 1001)]
    better = plan["positions"]
    served = int(sim.evaluate_at(np.asarray(better)).sum())
    assert served > round(entry["planner"] * sim.n_targets)
    wrong_shape = better[:-1]
    outside = [[10**5, 0, 0]] + better[1:]
    raised = incumbents.raised_entry(entry, sim, [entry["positions"], wrong_shape, outside, better])
    assert raised is not None and raised["positions"] == better
    assert raised["planner"] == served / sim.n_targets
    assert raised["levels_used"] == sorted({p[2] for p in better})
    assert raised["circle"] == entry["circle"]
    assert incumbents.raised_entry(raised, sim, [entry["positions"]]) is None  # never lowered


def test_raise_references_raises_a_cached_plan_to_a_stored_placement(tmp_path: Path) -> None:
    docs = _copy_docs(tmp_path)
    task = get_task("paper-v1")
    key = plan_key(config_hash(task, first_state=True), 1001)
    path = docs / "leaderboard" / "references.json"
    data = json.loads(path.read_text())
    sim = single_layout_sim(task, 1001)
    data[key] = {**_circle_entry(sim), "bound": data[key]["bound"]}  # as if the planner had stopped there
    path.write_text(json.dumps(data))
    rows = raise_references([task], docs)
    expected = int(
        sim.evaluate_at(
            np.asarray(json.loads((DOCS / "leaderboard/references.json").read_text())[key]["positions"])
        ).sum()
    )
    assert [(r["layout"], r["after"]) for r in rows] == [(1001, expected)]
    assert round(references.load_references(docs)[key]["planner"] * 200) == expected
    assert raise_references([task], docs) == []  # idempotent


def test_a_plan_computed_later_is_raised_to_a_stored_placement(tmp_path: Path, monkeypatch) -> None:
    """:func:`reference` on a cache miss: the planner's entry (here the circle centres, standing in
    for a planner that stopped short) is raised to the placement stored in the bound cache."""
    docs = _copy_docs(tmp_path)
    task = get_task("paper-v1")
    monkeypatch.setattr(references, "plan_entry", lambda sim, restarts=3: _circle_entry(sim))
    cache: dict = {}
    got = references.reference(task, 1001, cache, stored=docs)
    stored = incumbents.read_placements(docs)[(config_hash(task, first_state=True), 1001)]
    sim = single_layout_sim(task, 1001)
    assert got["planner"] == max(incumbents.rescored(sim, p) for p in stored)
    assert references.reference(task, 1001, {}, stored=None)["planner"] < got["planner"]


def test_a_plan_computed_elsewhere_is_raised_from_the_repositorys_bound_cache(tmp_path, monkeypatch) -> None:
    """Run from a folder without ``docs/`` (or with another ``docs/``), a cache miss reads the
    repository's bound cache, not the current folder's: the plan is raised exactly as it is from
    the repository's root."""
    repo_docs = Path(__file__).resolve().parents[1] / "docs"
    task = get_task("paper-v1")
    monkeypatch.setattr(references, "plan_entry", lambda sim, restarts=3: _circle_entry(sim))
    want = references.reference(task, 1001, {}, stored=repo_docs)["planner"]
    assert want > references.reference(task, 1001, {}, stored=None)["planner"]
    (tmp_path / "docs" / "leaderboard").mkdir(parents=True)
    (tmp_path / "docs" / "leaderboard" / "bounds.json").write_text("{}")  # a folder's own, empty
    monkeypatch.chdir(tmp_path)
    assert references.reference(task, 1001, {})["planner"] == want


def _dynamic_tasks() -> list:
    return [t for t in tasks().values() if references.is_dynamic(t)]


def test_every_dynamic_held_reference_meets_its_floor_and_is_the_tables() -> None:
    """Every evaluation layout of every dynamic task has a floor on its held reference, the plan
    cache meets it, and the held reference read from the cache alone is the table's
    (``docs/headroom.json``: the best of the shipped non-learning policies played there)."""
    from uavrl.experiments.board.held_reference import cached_held, held_floor_key, held_floor_violations

    cache = references.load_references(DOCS)
    floors = incumbents.read_floors(DOCS)
    table = json.loads((DOCS / "headroom.json").read_text())["dynamic"]
    checked = 0
    for task in _dynamic_tasks():
        for row in table[task.id]["rows"]:
            key = held_floor_key(task, row["layout"], row["seed"])
            assert key in floors, (task.id, row["layout"])
            assert cached_held(task, row["layout"], row["seed"], cache) == row["held"]
            checked += 1
    assert checked >= 12 * 9
    assert held_floor_violations(_dynamic_tasks(), cache, floors) == []
    assert all(incumbents.STATIC_FLOOR_KEY.match(k) or "-held/" in k for k in floors)


def test_a_lost_look_ahead_entry_lowers_a_held_reference_and_is_caught() -> None:
    """Where the look-ahead reference is a layout's best policy, dropping its cache entry (what
    an overwritten cache would do) leaves a held reference below the floor; dropping another
    policy's entry leaves a policy missing."""
    from uavrl.experiments.board.held_reference import (
        LOOKAHEAD,
        NON_LEARNING,
        held_floor_violations,
        played_key,
    )

    cache = references.load_references(DOCS)
    floors = incumbents.read_floors(DOCS)
    task = get_task("aftershock-v2")
    rows = json.loads((DOCS / "headroom.json").read_text())["dynamic"][task.id]["rows"]
    row = next(r for r in rows if r[LOOKAHEAD] > max(r[n] for n in NON_LEARNING) + 1e-9)
    lost = dict(cache)
    del lost[played_key(task, LOOKAHEAD, row["layout"], 0)]
    got = held_floor_violations([task], lost, floors)
    assert len(got) == 1 and f"{task.id} {row['layout']}" in got[0] and "below its floor" in got[0]
    lost = dict(cache)
    del lost[played_key(task, "greedy", row["layout"], 0)]
    assert "missing" in held_floor_violations([task], lost, floors)[0]
