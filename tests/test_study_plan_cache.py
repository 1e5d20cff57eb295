"""The studies read the committed plan cache wherever they are run from.

``learner_results``, ``placement_offsets`` and ``dynamic_probe`` looked for ``docs/`` under the
current folder; run from anywhere else they found no cache and planned every reference again,
silently. They now read :data:`uavrl.experiments.plan_cache.COMMITTED_DOCS` (found from the
package), and say in one line where they looked when it holds no cache.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from uavrl.experiments import dynamic_probe, learner_results, placement_offsets, plan_cache
from uavrl.experiments.board import references

ROOT = Path(__file__).resolve().parents[1]


class Reached(Exception):
    """Raised by a stub where the study would start its work, the cache in hand."""


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Run from a folder with no docs/ and fail the test if any reference is planned."""
    monkeypatch.chdir(tmp_path)

    def planned(*a: object, **k: object) -> None:
        pytest.fail("a reference was planned: the committed plan cache was not found")

    monkeypatch.setattr(references, "plan_entry", planned)
    return tmp_path


def _committed() -> dict:
    cache = references.load_references(ROOT / "docs")
    assert cache, "the repository's plan cache is empty"
    return cache


def test_the_committed_docs_are_the_repositorys() -> None:
    assert plan_cache.COMMITTED_DOCS == ROOT / "docs"
    assert (plan_cache.COMMITTED_DOCS / "leaderboard" / "references.json").is_file()


def test_a_missing_cache_is_named_in_one_line(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.setattr(plan_cache, "COMMITTED_DOCS", tmp_path / "docs")
    assert plan_cache.committed_docs() == tmp_path / "docs"
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "docs" / "leaderboard" / "references.json") in err[0]
    monkeypatch.setattr(plan_cache, "COMMITTED_DOCS", ROOT / "docs")  # present: no line
    plan_cache.committed_docs()
    assert capsys.readouterr().err == ""


def test_placement_offsets_from_elsewhere_reads_the_committed_plans(elsewhere, monkeypatch) -> None:
    seen = {}

    def reference(task, layout, cache, *a, **k):
        seen["cache"] = cache
        raise Reached

    monkeypatch.setattr(placement_offsets, "reference", reference)
    with pytest.raises(Reached):
        placement_offsets.measure("paper-voice-v1", layouts=1)
    assert seen["cache"] == _committed()


def test_learner_results_from_elsewhere_normalises_with_the_committed_cache(elsewhere, monkeypatch) -> None:
    def run_seed(task, name, params, seed, episodes, eval_every, layouts, *a, **k):
        point = {"episodes": 1, "uav_transitions": 10, "train_seconds": 0.1, "mean": 0.5}
        point["layouts"] = {str(layouts[0]): 0.5}
        run = {"seed": seed, "trained_on": None, "curve": [point], "agent": {layouts[0]: 0.5}}
        return run | {"circle": {layouts[0]: 0.4}, "baseline": {layouts[0]: 0.4}}

    seen = {}

    def normalise(task, runs, cache):
        seen["cache"] = cache
        raise Reached

    monkeypatch.setattr(learner_results, "run_seed", run_seed)
    monkeypatch.setattr(learner_results, "normalise", normalise)
    argv = ["--task", "paper-voice-v1", "--seeds", "0", "--layouts", "1", "--episodes", "1"]
    with pytest.raises(Reached):
        learner_results.main([*argv, "--normalise", "--out", str(elsewhere / "r.json")])
    assert seen["cache"] == _committed()


def test_dynamic_probe_from_elsewhere_probes_with_the_committed_cache(elsewhere, monkeypatch) -> None:
    seen = {}

    def probe_layout(task, layout, seed, shifts, cache, agent, freeze):
        seen["cache"] = cache
        raise Reached

    monkeypatch.setattr(dynamic_probe, "probe_layout", probe_layout)
    with pytest.raises(Reached):
        dynamic_probe.main(["--task", "mobile-v1", "--layouts", "1", "--out", str(elsewhere / "p.json")])
    assert seen["cache"] == _committed()
