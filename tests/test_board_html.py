"""The static HTML leaderboard, loaded in a headless browser and its tables read back."""

from __future__ import annotations

import math
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from uavrl.experiments.board.html import curve_svg, render_html

from uavrl.tasks.registry import get_task


def _browser() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class _Tables(HTMLParser):
    """Every ``table.board``: its attributes and, per body row, each cell's text and data-value."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[dict] = []
        self.svgs: list[dict] = []
        self._cell: dict | None = None
        self._in_body = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table" and "board" in (a.get("class") or ""):
            self.tables.append({"attrs": a, "rows": []})
        elif tag == "tbody" and self.tables:
            self._in_body = True
        elif tag == "tr" and self._in_body:
            self.tables[-1]["rows"].append({"attrs": a, "cells": []})
        elif tag == "td" and self._in_body:
            self._cell = {"value": a.get("data-value"), "text": ""}
        elif tag == "polyline" and "curve" in (a.get("class") or ""):
            self.svgs.append(a)

    def handle_endtag(self, tag):
        if tag == "td" and self._cell is not None:
            self.tables[-1]["rows"][-1]["cells"].append(self._cell)
            self._cell = None
        elif tag == "tbody":
            self._in_body = False

    def handle_data(self, data):
        if self._cell is not None:
            self._cell["text"] += data


def _summary(iqm: float, runs: int = 3) -> dict:
    return {"iqm": iqm, "low": iqm - 0.1, "high": iqm + 0.1, "runs": runs}


def _page(tmp_path: Path) -> tuple[Path, dict]:
    paper, standard = get_task("paper-1level"), get_task("paper-voice")
    summaries = {
        paper.id: {"mec_hover": _summary(0.7), "random_walk": _summary(0.05), "planner": _summary(1.0)},
        standard.id: {"mec_hover": _summary(0.4), "ppo": _summary(0.55), "planner": _summary(1.0)},
    }
    curve = [
        {
            "budget": b,
            "unit": "uav_steps",
            "uav_steps": b,
            "joint_steps": b / 8,
            "iqm": y,
            "low": y - 0.1,
            "high": y + 0.1,
        }
        for b, y in ((1000, 0.1), (10000, 0.3), (100000, 0.55))
    ]
    curves = {standard.id: {"ppo": curve}}
    absolute = {standard.id: {"ppo": _summary(0.6)}}
    text = render_html(
        [paper, standard],
        ["mec_hover", "random_walk", "ppo"],
        summaries,
        absolute,
        curves,
        "uavrl leaderboard --tasks x",
        {"runs": 9, "runs_digest": "abc", "wall_time_s": 60.0, "machine": "a CPU"},
    )
    path = tmp_path / "leaderboard.html"
    path.write_text(text)
    return path, summaries


def test_the_page_holds_a_table_per_track_and_a_curve_per_learner(tmp_path):
    path, summaries = _page(tmp_path)
    parsed = _Tables()
    parsed.feed(path.read_text())
    assert [t["attrs"]["data-track"] for t in parsed.tables] == ["paper", "standard"]
    assert [s["data-agent"] for s in parsed.svgs] == ["ppo"]
    assert "http" not in path.read_text().replace('xmlns="http://www.w3.org/2000/svg"', "")  # nothing fetched
    assert curve_svg("t", {"mec_hover": [{"uav_steps": 1, "iqm": 0.5, "low": 0.4, "high": 0.6}]}) == ""


def test_a_headless_browser_loads_the_page_sorts_it_and_reads_the_tables_back(tmp_path):
    browser = _browser()
    if browser is None:
        pytest.skip("no chromium on this machine (apt-get install -y chromium)")
    path, summaries = _page(tmp_path)
    profile = tmp_path / "profile"
    argv = [
        browser,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={profile}",
        "--dump-dom",
        path.resolve().as_uri(),
    ]
    dom = subprocess.run(argv, capture_output=True, text=True, timeout=300, check=True).stdout
    parsed = _Tables()
    parsed.feed(dom)
    assert len(parsed.tables) == 2
    for table in parsed.tables:
        assert table["attrs"].get("data-sorted") == "2:desc"  # the page's script ran on load
        got, missing = {}, []
        for row in table["rows"]:
            task, agent = row["attrs"]["data-task"], row["attrs"]["data-agent"]
            if row["cells"][2]["value"] == "":  # an agent without runs on this task: last
                assert row["cells"][2]["text"] == "n/a" and agent not in summaries[task]
                missing.append(row)
                continue
            assert not missing
            got[(task, agent)] = float(row["cells"][2]["value"])
            assert row["cells"][2]["text"].startswith(f"{got[(task, agent)]:.2f}")
        want = {(t, a): s["iqm"] for t, agents in summaries.items() for a, s in agents.items()}
        tasks = {r["attrs"]["data-task"] for r in table["rows"]}
        assert got == {k: v for k, v in want.items() if k[0] in tasks} and got
        values = list(got.values())
        assert values == sorted(values, reverse=True) and all(math.isfinite(v) for v in values)
    assert [s["data-agent"] for s in parsed.svgs] == ["ppo"]
