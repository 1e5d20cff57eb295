"""Shared fixtures: small scenarios built once per session."""

from __future__ import annotations

import os
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import pytest

from uavrl.core.config import Config, preset
from uavrl.engine.simulator import Simulator
from uavrl.world.scenario import make_scenario


@pytest.fixture(scope="session", autouse=True)
def _plan_cache_in_a_temporary_folder(tmp_path_factory):
    """``uavrl train``'s plan cache goes to a folder of the session, not the user's cache."""
    old = os.environ.get("UAVRL_CACHE_DIR")
    os.environ["UAVRL_CACHE_DIR"] = str(tmp_path_factory.mktemp("plan-cache"))
    yield
    if old is None:
        os.environ.pop("UAVRL_CACHE_DIR", None)
    else:
        os.environ["UAVRL_CACHE_DIR"] = old


@pytest.fixture(scope="session")
def paper_sim() -> Simulator:
    """The paper preset, scenario seed 0, fast backend."""
    return Simulator(preset("paper"), 0, record_trajectory=False)


@pytest.fixture(scope="session")
def small_config():
    """A quick scenario: 120 UEs, same geometry as the paper."""
    return preset("paper").with_overrides({"users.n_users": 120})


SMALL_URBAN: Mapping[str, Any] = MappingProxyType(
    {
        "tbs.cell_size_m": 1200.0,
        "tbs.coverage_m": 700.0,
        "users.n_users": 60,
        "uav.coverage_m": 500.0,
        "uav.grid_cell_m": 100.0,
        "uav.altitude_max_m": 300.0,
    }
)
"""The urban preset shrunk to 1200 m cells and 60 UEs on a 100 m grid up to 300 m: a layout whose
planner, re-planner and tabular tests run in seconds."""


class SmallUrban:
    """Builds the small urban world: ``small_urban(*layers, seed=3, **overrides)`` is a simulator of
    the urban preset with :data:`SMALL_URBAN`, then each mapping of ``layers``, then ``overrides``
    (later keys win), on the scenario of ``seed``, without a recorded trajectory."""

    overrides = SMALL_URBAN

    def config(self, *layers: Mapping[str, Any], **overrides: Any) -> Config:
        """The configuration the call would build (the same layers)."""
        merged: dict[str, Any] = dict(SMALL_URBAN)
        for layer in layers:
            merged.update(layer)
        merged.update(overrides)
        return preset("urban").with_overrides(merged)

    def __call__(self, *layers: Mapping[str, Any], seed: int = 3, **overrides: Any) -> Simulator:
        cfg = self.config(*layers, **overrides)
        return Simulator(scenario=make_scenario(cfg, seed), record_trajectory=False)


@pytest.fixture(scope="session")
def small_urban() -> SmallUrban:
    """The small urban world's builder (:class:`SmallUrban`)."""
    return SmallUrban()


class SeedRuns:
    """What :func:`seed_runs` saw: ``calls``, the ``every`` and keyword arguments of each
    ``learner_results.run_seed`` call, and ``specs``, each spec ``write_finished`` stored."""

    def __init__(self) -> None:
        self.calls: list[tuple[Any, dict[str, Any]]] = []
        self.specs: list[dict[str, Any]] = []


@pytest.fixture
def seed_runs(monkeypatch) -> SeedRuns:
    """``learner_results`` with each seed's run faked (``test_learner_resume.fake_run``: no
    training, a curve row every 2 episodes whatever the study asked) and the specs it stores
    recorded."""
    from uavrl.experiments import learner_results as lr

    from tests.test_learner_resume import fake_run

    seen = SeedRuns()
    real_write = lr.write_finished

    def run_seed(task, name, params, seed, episodes, every, layouts, train_on=None, **kwargs):
        seen.calls.append((every, kwargs))
        return fake_run(task, name, params, seed, episodes, 2, layouts, train_on)

    def write_finished(path, spec, run):
        seen.specs.append(spec)
        real_write(path, spec, run)

    monkeypatch.setattr(lr, "run_seed", run_seed)
    monkeypatch.setattr(lr, "write_finished", write_finished)
    return seen
