"""A parameter-file learner (``NAME@FILE``) ranked by the leaderboard as its own row: the row is
named with the file, every run's manifest records the file's parameters resolved over the
agent's defaults, and the page's own command (``scores.json``'s ``command``) names the file so
that it re-renders the page from the stored runs."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

from uavrl.agents import registry
from uavrl.experiments.cli import main

ARGS = ["--tasks", "paper-1level", "--layouts", "1", "--no-sensitivity"]


def _manifests(out: Path) -> dict[str, list[dict]]:
    by_label: dict[str, list[dict]] = {}
    for p in sorted((out / "runs").rglob("manifest.json")):
        m = json.loads(p.read_text())
        by_label.setdefault(m["spec"]["label"], []).append(m)
    return by_label


def test_a_parameter_file_learner_is_its_own_row_named_with_its_file(tmp_path, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    own = tmp_path / "params" / "coarse_half.yaml"
    own.parent.mkdir()
    own.write_text("# a learner's parameters\ngamma: 0.5\nepsilon: 0.3\n")
    agents = f"tabular_coarse,tabular_coarse@{own}"
    episodes = ["--agent-episodes", "tabular_coarse=1", "--agent-episodes", "tabular_coarse@coarse_half=1"]
    out = tmp_path / "run"
    assert main(["leaderboard", *ARGS, "--agents", agents, *episodes, "--out", str(out)]) == 0
    runs = _manifests(out)
    assert set(runs) == {"tabular_coarse", "tabular_coarse@coarse_half"}  # two rows, one per label
    defaults = dict(registry.get("tabular_coarse").defaults)
    assert defaults["gamma"] != 0.5 and defaults["epsilon"] != 0.3  # the file changes both
    for m in runs["tabular_coarse@coarse_half"]:
        assert m["spec"]["params"] == {"gamma": 0.5, "epsilon": 0.3}
        assert m["agent"]["resolved_params"] == {**defaults, "gamma": 0.5, "epsilon": 0.3}
    for m in runs["tabular_coarse"]:
        assert m["spec"]["params"] == {} and m["agent"]["resolved_params"] == defaults
    page = (out / "report" / "leaderboard.md").read_text()
    assert "tabular_coarse@coarse_half" in page
    scores = json.loads((out / "report" / "leaderboard" / "scores.json").read_text())
    command = shlex.split(scores["command"])
    assert command[command.index("--agents") + 1] == agents  # the file as given, so it is found again
    # the page's own command, read-only, re-renders the same rows from the stored runs (only the
    # Provenance, which times this invocation, differs)
    again = [*command[1:], "--out", str(out), "--read-only", "--resume"]
    (out / "report" / "leaderboard.md").unlink()
    assert main(again) == 0
    rows = page.split("## Provenance")[0]
    assert "tabular_coarse@coarse_half |" in rows or "`tabular_coarse@coarse_half`" in rows
    assert (out / "report" / "leaderboard.md").read_text().split("## Provenance")[0] == rows
    again_scores = json.loads((out / "report" / "leaderboard" / "scores.json").read_text())
    assert again_scores["command"] == scores["command"]
    assert again_scores["provenance"]["runs_digest"] == scores["provenance"]["runs_digest"]


def test_two_files_of_one_stem_are_refused_before_anything_runs(tmp_path, capsys) -> None:
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "same.yaml").write_text(f"gamma: {0.5 if folder == 'a' else 0.6}\n")
    agents = f"tabular_coarse@{tmp_path / 'a' / 'same.yaml'},tabular_coarse@{tmp_path / 'b' / 'same.yaml'}"
    out = tmp_path / "run"
    assert main(["leaderboard", *ARGS, "--agents", agents, "--out", str(out)]) != 0
    err = capsys.readouterr().err
    assert "--agents" in err and "tabular_coarse@same" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
