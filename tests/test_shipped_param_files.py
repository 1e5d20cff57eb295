"""Every plain parameter file of ``agents/configs/`` (no ``variant:`` block) is a valid set of
hyperparameters of the agent its name starts with, and every learner page run on ``NAME@FILE``
without ``-p`` overrides records exactly that file's parameters, so a file edited after its
scored run is caught."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from uavrl.agents import registry, variants
from uavrl.agents.base import merge_params

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted(variants.CONFIG_DIR.glob("*.yaml"))
PLAIN = [p.stem for p in FILES if "variant" not in (yaml.safe_load(p.read_text()) or {})]


def agent_of(stem: str) -> str:
    """The longest registered agent name that ``stem`` is or starts with (``ppo_batch_x``: ``ppo_batch``)."""
    names = [n for n in registry.available() if stem == n or stem.startswith(n + "_")]
    assert names, f"{stem}.yaml names no agent"
    return max(names, key=len)


def test_the_plain_files_are_found():
    assert {"ppo_batch_centre_dynamic", "ppo_batch_fine_dynamic", "ppo_batch_fine_battery"} <= set(PLAIN)


@pytest.mark.parametrize("stem", PLAIN)
def test_a_plain_parameter_file_passes_its_agents_checks(stem):
    cls = registry.get(agent_of(stem))
    params = variants.read_params(variants.CONFIG_DIR / f"{stem}.yaml", "test")
    assert params  # a file that sets nothing ships nothing
    merged = merge_params(cls.name, cls.defaults, params, cls.param_checks)
    assert {k: merged[k] for k in params} == params


def learner_pages() -> list[Path]:
    """The learner pages' JSON run on ``NAME@FILE`` with no ``-p`` override."""
    out = []
    for path in sorted((ROOT / "docs" / "learners").glob("*.json")):
        data = json.loads(path.read_text())
        if not isinstance(data, dict) or not isinstance(data.get("agent"), str) or "params" not in data:
            continue
        if not isinstance(data["params"], dict):  # a dynamic_probe record: its -p overrides, a list
            continue
        command = data.get("command", "")
        if "@" in data["agent"] and " -p " not in command and " --param " not in command:
            out.append(path)
    return out


def test_the_dynamic_pages_are_among_the_learner_pages():
    names = {p.name for p in learner_pages()}
    assert {"mobile-v1-ppo_batch_centre_dynamic.json", "disaster-v4-ppo_batch_fine_battery.json"} <= names


@pytest.mark.parametrize("page", learner_pages(), ids=lambda p: p.stem)
def test_a_learner_page_records_its_parameter_files_values(page):
    data = json.loads(page.read_text())
    stem = data["agent"].split("@", 1)[1]
    assert variants.read_params(variants.shipped_file(stem, "test"), "test") == data["params"]
