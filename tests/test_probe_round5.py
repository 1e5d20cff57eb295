"""Hostile inputs to this round's command-line surfaces: one clear ConfigError, nothing written."""

from __future__ import annotations

from pathlib import Path

import pytest
from uavrl.experiments import learner_results

from uavrl.core.errors import ConfigError

BASE = ["--task", "paper-v1", "--agent", "random_walk", "--episodes", "1"]


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--seeds", "a,b"], "--seeds"),
        (["--seeds", "0,,1"], "--seeds"),
        (["--layout-ids", "1000,x"], "--layout-ids"),
        (["--layouts", "0"], "--layouts"),
        (["--layouts", "-1"], "--layouts"),
        (["--layouts", "99"], "--layouts"),
    ],
)
def test_learner_results_refuses_bad_lists(tmp_path: Path, extra: list[str], field: str) -> None:
    out = tmp_path / "o.json"
    with pytest.raises(ConfigError) as err:
        learner_results.main([*BASE, "--out", str(out), *extra])
    text = str(err.value)
    assert field in text and "\n" not in text
    assert not out.exists()


def test_learner_results_save_onto_a_file_keeps_it(tmp_path: Path) -> None:
    keep = tmp_path / "keep.txt"
    keep.write_text("keep")
    with pytest.raises(ConfigError, match="--save"):
        learner_results.main([*BASE, "--out", str(tmp_path / "o.json"), "--save", str(keep)])
    assert keep.read_text() == "keep"
