"""The reproduction end to end at a tiny budget: every scenario runs, the report names them all."""

from __future__ import annotations

from pathlib import Path

import pytest
from uavrl.experiments import reproduce as rp


@pytest.fixture()
def tiny_modes(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(rp.MODES, "quick", {"episodes": 3, "seeds": [0]})
    monkeypatch.setattr(rp, "EVAL_EPISODES", 1)


def test_the_1500_m_reading_runs_on_ue_layout_4_with_eight_uavs(tiny_modes: None, tmp_path: Path) -> None:
    exp = rp.experiment("quick", tmp_path, fig9=True)
    assert [s["scenario_seed"] for s in exp["scenarios"]] == [4]
    assert rp.uav_counts()["paper-1500"] == 8  # BIRCH gives the paper's 8 clusters on layout 4


@pytest.mark.slow
def test_quick_report_covers_every_scenario_and_the_fig9_reading(tiny_modes: None, tmp_path: Path) -> None:
    report = rp.reproduce("quick", out=tmp_path / "runs", jobs=1)
    text = report.read_text()
    for scenario, agent in [
        ("paper", "tabular"),
        ("paper-split", "mec_hover"),
        ("paper-1500", "tabular_100m"),
    ]:
        assert f"| {scenario} | " in text and f" | {agent} | 1 | " in text
    assert "`paper-1500`" in text and "UE layout 4: 8 UAVs" in text
    assert (report.parent / "fig9_steps.png").stat().st_size > 0
    runs = sorted(
        p.parent.relative_to(tmp_path / "runs").as_posix() for p in (tmp_path / "runs").rglob("run.json")
    )
    assert "paper-1500/tabular_100m/seed0" in runs and len(runs) == 3 * 3 + 3
