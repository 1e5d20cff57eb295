"""New UE layouts: a scenario and its deployment (sweep, BIRCH, areas) drawn for a UE seed.

A layout is fixed by the config and its UE seed. Building one costs a zigzag sweep and a BIRCH
clustering (tens of ms, measured by ``uavrl bench``); :class:`LayoutCache` keeps the most recent
ones, so a training loop over a finite set of layouts pays each build once.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from uavrl.config import Config
from uavrl.deployment import Deployment, plan_deployment
from uavrl.scenario import make_scenario


def draw_layout(config: Config, seed: int) -> Deployment:
    """The deployment of the UE layout of ``seed`` under ``config``."""
    return plan_deployment(make_scenario(config, int(seed)))


def next_layout_seed(config: Config, rng: np.random.Generator) -> int:
    """The UE seed of the next episode's layout: uniform over ``world.layout_seeds``, else any."""
    seeds = config.world.layout_seeds
    if seeds:
        return int(seeds[int(rng.integers(len(seeds)))])
    return int(rng.integers(2**31 - 1))


class LayoutCache:
    """The last ``size`` deployments built, by UE seed (one config)."""

    def __init__(self, config: Config, size: int = 64) -> None:
        self.config = config
        self.size = size
        self._items: OrderedDict[int, Deployment] = OrderedDict()

    def get(self, seed: int) -> Deployment:
        """The deployment of layout ``seed``, built on first use."""
        seed = int(seed)
        if seed in self._items:
            self._items.move_to_end(seed)
            return self._items[seed]
        dep = draw_layout(self.config, seed)
        self._items[seed] = dep
        if len(self._items) > self.size:
            self._items.popitem(last=False)
        return dep
