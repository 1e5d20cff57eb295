"""Shared fixtures: small scenarios built once per session."""

from __future__ import annotations

import pytest

from uavrl.config import preset
from uavrl.simulator import Simulator


@pytest.fixture(scope="session")
def paper_sim() -> Simulator:
    """The paper preset, scenario seed 0, fast backend."""
    return Simulator(preset("paper"), 0, record_trajectory=False)


@pytest.fixture(scope="session")
def small_config():
    """A quick scenario: 120 UEs, same geometry as the paper."""
    return preset("paper").with_overrides({"users.n_users": 120})
