"""Without ``--docs`` the leaderboard reads the repository's committed caches (the plan cache and
the bound cache under :data:`uavrl.experiments.plan_cache.COMMITTED_DOCS`, found from the
package), never a ``docs/`` folder that happens to be in the current directory: a run started
from another folder must score against the same references and bounds as one started from the
checkout. Each test runs from a folder holding a decoy ``docs/`` whose caches disagree with the
repository's."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from uavrl.experiments import leaderboard, plan_cache
from uavrl.experiments.board.certified import bound_key

from tests.test_board_bounds_on_page import _entry, _refs
from uavrl.tasks.registry import get_task

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = [1000, 1005]


def _write_bounds(docs: Path, served: dict[int, int]) -> None:
    task = get_task("paper-voice-v1")
    (docs / "leaderboard").mkdir(parents=True, exist_ok=True)
    bounds = {bound_key(task, L): _entry(n) for L, n in served.items()}
    (docs / "leaderboard" / "bounds.json").write_text(json.dumps(bounds))


@pytest.fixture
def repo_and_decoy(tmp_path: Path, monkeypatch) -> tuple[Path, Path]:
    """(the repository's docs, the decoy docs of the current folder); cwd is the decoy's parent."""
    repo = tmp_path / "repo" / "docs"
    decoy = tmp_path / "elsewhere" / "docs"
    _write_bounds(repo, {1000: 140, 1005: 130})  # coverage 0.70 and 0.65
    _write_bounds(decoy, {1000: 100, 1005: 100})  # coverage 0.50 and 0.50
    monkeypatch.setattr(plan_cache, "COMMITTED_DOCS", repo)
    monkeypatch.chdir(decoy.parent)
    return repo, decoy


def test_certified_bounds_without_docs_reads_the_repositorys_bound_cache(repo_and_decoy) -> None:
    task = get_task("paper-voice-v1")
    got = leaderboard.certified_bounds([task], {task.id: _refs(LAYOUTS)}, None)
    assert got[task.id] == pytest.approx((0.70 + 0.65) / 2, abs=1e-12)  # by hand; the decoy's is 0.50
    repo, decoy = repo_and_decoy
    assert leaderboard.certified_bounds([task], {task.id: _refs(LAYOUTS)}, decoy)[task.id] == 0.5
    (repo / "leaderboard" / "bounds.json").unlink()  # the repository has none: NaN, not the decoy's
    assert math.isnan(leaderboard.certified_bounds([task], {task.id: _refs(LAYOUTS)}, None)[task.id])


def test_certified_rows_without_docs_reads_the_repositorys_bound_cache(repo_and_decoy) -> None:
    task = get_task("paper-voice-v1")
    rows = leaderboard.certified_rows(task, _refs(LAYOUTS), None)
    # (0.70 - 0.40) / (0.60 - 0.40) = 1.5 and (0.65 - 0.40) / 0.20 = 1.25, by hand (the decoy: 0.5)
    assert [round(r["score"], 12) for r in rows] == [1.5, 1.5, 1.25, 1.25]
    _, decoy = repo_and_decoy
    assert {round(r["score"], 12) for r in leaderboard.certified_rows(task, _refs(LAYOUTS), decoy)} == {0.5}


def test_open_plan_cache_without_docs_starts_from_the_repositorys_plans(tmp_path, monkeypatch) -> None:
    committed = json.loads((ROOT / "docs" / "leaderboard" / "references.json").read_text())
    (key_a, a), (key_b, b) = [(k, v) for k, v in committed.items() if "positions" in v][:2]
    repo = tmp_path / "repo" / "docs"
    decoy = tmp_path / "elsewhere" / "docs"
    for docs, key, entry in ((repo, key_a, a), (decoy, key_b, b)):
        (docs / "leaderboard").mkdir(parents=True)
        (docs / "leaderboard" / "references.json").write_text(json.dumps({key: entry}))
    monkeypatch.setattr(plan_cache, "COMMITTED_DOCS", repo)
    monkeypatch.chdir(decoy.parent)
    out = tmp_path / "run"
    (out).mkdir()
    (out / leaderboard.RUN_CACHE).write_text("{}")
    cache, path = leaderboard.open_plan_cache(out, None)
    assert set(cache) == {key_a} and cache[key_a] == a  # the repository's plan, not the decoy's
    assert path == out / leaderboard.RUN_CACHE  # saved to the run directory, never to a docs folder
    cache, path = leaderboard.open_plan_cache(out, decoy)  # --docs names the cache to use and save
    assert set(cache) == {key_b} and path == decoy / "leaderboard" / "references.json"
