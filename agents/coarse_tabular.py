"""The paper's tabular Q-learner on a coarse grid, flown on the task's grid.

At the paper's 20 m grid the Q-tables hold 210000-580000 reachable states per UAV and 10000
episodes visit each state-action about once (``docs/analysis.md``); on 50 m or 100 m cells the same
learner, with Table II's hyperparameters, converges and beats the enclosing circles. This agent is
that finding as a named, registered configuration, so it runs on any task unchanged:

- **training**: the tabular agent (:class:`uavrl.agents.tabular.TabularQAgent`, the same update, the same
  hyperparameters) learns on a copy of the task's simulator whose only change is
  ``uav.grid_cell_m = cell_m`` (same UEs, same clusters, same areas, same battery of
  ``battery_steps`` moves, each one node of the coarse grid). The fine deployment's start is mapped
  to the nearest coarse node of each area, so both grids start from the same place. The training
  records (curves, env steps) are the coarse simulator's;
- **acting**: at the start of every episode on the task's grid, the greedy coarse policy is rolled
  out on the coarse copy from the (mapped) start, and the joint position where that rollout's
  coverage was best becomes each UAV's target; the UAV then flies to the nearest node of its
  area on the task's grid (one node per step, like ``mec_hover``) and hovers there.

Three registered configurations (the coarse plan is scored on the task's own grid and network,
like every agent); the first two are parameter files of this one (``agents/configs/``,
:mod:`uavrl.agents.variants`):

- ``tabular_50m``: 50 m cells (9 altitude levels on ``paper``), Table II's hyperparameters; it
  needs ~5600 episodes to converge (``docs/analysis.md``);
- ``tabular_100m``: 100 m cells (5 levels), Table II's hyperparameters; ~1760 episodes;
- ``tabular_coarse``: 200 m cells (3 levels) and an epsilon decay of 0.98 per episode instead of
  0.999 (epsilon reaches its minimum of 0.01 after ~220 episodes instead of ~4500), the paper's
  learner otherwise: the configuration for a budget of a few hundred episodes. Measured on
  ``paper`` layout 0 (seeds 0 and 1, one greedy evaluation): 0.885 on both seeds after 400
  episodes, the enclosing circles 0.840; after 100 episodes 0.81 and 0.64.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.base import Agent, Finished, check_range
from uavrl.agents.baselines import towards
from uavrl.agents.tabular import TabularQAgent
from uavrl.agents.tracks import Track

from uavrl.core.config import Number
from uavrl.engine.simulator import Simulator


def nearest_nodes(sim: Simulator, positions_m: NDArray[np.float64]) -> NDArray[np.int64]:
    """(N, 3) for each UAV n, the node of its area on ``sim``'s grid nearest ``positions_m[n]``
    (horizontal distance, then the nearest altitude level)."""
    out = np.zeros((sim.n_uavs, 3), dtype=np.int64)
    for n in range(sim.n_uavs):
        cells = sim.masks.cells(n)
        d = np.hypot(*(cells * sim.grid.cell_m - positions_m[n, :2]).T)
        out[n, :2] = cells[np.argmin(d)]
        out[n, 2] = int(np.argmin(np.abs(sim.grid.z_levels_m - positions_m[n, 2])))
    return out


class CoarseTabularAgent(Agent):
    """The paper's tabular Q-learner on 200 m cells with a fast epsilon decay, flown on the task's grid."""

    name = "tabular_coarse"
    track = Track.PLANNING  # evaluation rolls its greedy policy out in a copy of the simulator
    observation_mode = "position"
    file_suffix = ".npz"
    defaults: ClassVar[dict[str, Any]] = {**TabularQAgent.defaults, "decay": 0.98, "cell_m": 200.0}
    # the cell is also checked against the task's own grid when the agent is built (no finer)
    param_checks: ClassVar[dict[str, Any]] = {
        **TabularQAgent.param_checks,
        "cell_m": Number(0.0, 1000.0, low_open=True),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        check_range(self.name, self.params, "cell_m", simulator.grid.cell_m, 1000.0)
        cfg = simulator.config.with_overrides({"uav.grid_cell_m": float(self.params["cell_m"])})
        deployment = dataclasses.replace(
            simulator.deployment, scenario=dataclasses.replace(simulator.scenario, config=cfg)
        )
        self.coarse = Simulator(deployment=deployment, record_trajectory=False)
        self.coarse.fixed_start = nearest_nodes(self.coarse, simulator.positions_m(simulator.fixed_start))
        tabular = {k: v for k, v in self.params.items() if k != "cell_m"}
        self.learner = TabularQAgent(self.coarse, tabular, seed)
        self.targets = np.zeros((simulator.n_uavs, 3), dtype=np.int64)

    def collect(self) -> list[Finished]:
        """One episode of the coarse learner on the coarse simulator (the records are its
        episodes; the counters are this agent's, as for every agent)."""
        return self.learner.collect()

    def plan_targets(self, simulator: Simulator) -> NDArray[np.int64]:
        """(N, 3) nodes of ``simulator``'s grid: where the greedy coarse rollout from its current
        position served the most UEs."""
        coarse = self.coarse
        if not coarse.world.static:  # begin the world's episode (its own draw: training's stays)
            coarse.episode_start(np.random.default_rng([self.seed, 2]))
        coarse.start_episode(nearest_nodes(coarse, simulator.positions_m()))
        best, best_pos = coarse.stats.coverage, coarse.positions.copy()
        while not coarse.done:
            coarse.step(self.learner.act(None, coarse))  # type: ignore[arg-type]
            if coarse.stats.coverage > best:
                best, best_pos = coarse.stats.coverage, coarse.positions.copy()
        return nearest_nodes(simulator, coarse.positions_m(best_pos))

    def reset_episode(self, simulator: Simulator) -> None:
        self.targets = self.plan_targets(simulator)

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        return towards(simulator.positions, self.targets)

    def save(self, path: str | Path) -> None:
        self.learner.save(path)

    def load(self, path: str | Path) -> None:
        self.learner.load(path)

    def checkpoint(self, path: str | Path) -> None:
        """The coarse learner's checkpoint, holding this agent's counters."""
        self.learner.restore_counters(self.counters())
        self.learner.checkpoint(path)

    def restore(self, path: str | Path) -> None:
        self.learner.restore(path)
        self.restore_counters(self.learner.counters())
