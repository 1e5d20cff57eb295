"""The multi-UAV simulator: one implementation under every face (gymnasium, PettingZoo, SB3, agents).

``reset(seed)`` places every UAV on a node of its area, uniformly at random (distinct nodes, a
uniformly random altitude level), and refills the battery. With ``uav.start_mode = "fixed"``
(the paper: UAVs are deployed once at random in their areas and every episode starts from that
deployment) the draw is made once, from ``uav.start_seed``; with ``"random"`` at every reset.
``step(actions)`` applies the 7 grid actions (one node per step; leaving the area or the altitude
bounds means hovering), the collision rule, evaluates the network and returns the paper's per-UAV
rewards.

Episode end, and why it is split this way (the gymnasium convention):

- ``terminated``: every discovered UE is served (for the paper's clustering this is "every UAV
  covers all its UEs", r_sys = 0). The task is done; nothing is left to earn, so learners must not
  bootstrap past it.
- ``truncated``: the battery is spent (``uav.battery_steps`` steps, every step costs one unit,
  hovering included) without success. The battery is not part of the paper's state (s_n is the
  position only), so to the agents this is a time limit: bootstrapping from the last state is
  correct.

Randomness comes only from ``reset(seed=...)``: a ``numpy.random.Generator`` owned by the
simulator; nothing touches a global RNG.

Two backends give the same results: ``"fast"`` (default, :mod:`uavrl.fastnet`) and
``"reference"`` (plain numpy, :mod:`uavrl.network`, readable).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
from numpy.typing import NDArray

from uavrl import fastnet
from uavrl.config import Config
from uavrl.deployment import Deployment, plan_deployment
from uavrl.errors import ConfigError
from uavrl.grid import ACTION_DELTAS, HOVER, AreaMasks, FlightGrid, area_masks
from uavrl.network import NetworkState, evaluate_network, tbs_power_w, tbs_rate_loss
from uavrl.scenario import Scenario, make_scenario

N_ACTIONS = 7
BACKENDS = ("fast", "reference")


@dataclass(slots=True)
class StepResult:
    """What one joint step returns.

    Attributes:
        rewards: (N,) r_n.
        system_reward: r_sys.
        served: (N,) M_n.
        associated: (N,) UEs associated with each UAV (its load M_b).
        terminated: every discovered UE is served.
        truncated: the battery is spent (and not terminated).
        moved: (N,) whether each UAV changed node.
    """

    rewards: NDArray[np.float64]
    system_reward: float
    served: NDArray[np.int64]
    associated: NDArray[np.int64]
    terminated: bool
    truncated: bool
    moved: NDArray[np.bool_]


@dataclass(frozen=True)
class EpisodeStats:
    """Totals of the current episode: the metrics every agent reports.

    Attributes:
        steps: steps taken.
        system_return: sum over steps of r_sys.
        uav_returns: (N,) sum over steps of r_n.
        coverage: fraction of the discovered unserved UEs served now.
        best_coverage: the largest coverage seen this episode (the start included).
        success: every discovered UE is served (the episode terminated).
    """

    steps: int
    system_return: float
    uav_returns: NDArray[np.float64]
    coverage: float
    best_coverage: float
    success: bool


@numba.njit(cache=True)
def _actions_valid(actions: NDArray[np.int64]) -> bool:
    for a in actions:
        if a < 0 or a >= N_ACTIONS:
            return False
    return True


def reference_moves(
    positions: NDArray[np.int64], actions: NDArray[np.int64], masks: AreaMasks, n_levels: int
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """The readable move rule (same as :func:`uavrl.fastnet.apply_moves`): new positions, moved."""
    pos = positions.copy()
    moved = np.zeros(len(pos), dtype=bool)
    for n, a in enumerate(actions):
        target = pos[n] + ACTION_DELTAS[a]
        if a == HOVER or not 0 <= target[2] < n_levels or not masks.allowed(n, target[0], target[1]):
            continue
        others = np.delete(pos, n, axis=0)  # earlier UAVs: already moved; later: not yet
        if (others == target).all(axis=1).any():
            continue
        pos[n] = target
        moved[n] = True
    return pos, moved


class Simulator:
    """The multi-UAV simulator over one deployment.

    Args:
        config: the configuration (the scenario's, when ``scenario`` is given).
        scenario_seed: seed of the UE point process (ignored when ``scenario`` is given).
        scenario: a prebuilt (e.g. loaded) scenario.
        backend: ``"fast"`` or ``"reference"``.
        record_trajectory: keep every visited joint position (for rendering).
    """

    def __init__(
        self,
        config: Config | None = None,
        scenario_seed: int = 0,
        scenario: Scenario | None = None,
        backend: str = "fast",
        record_trajectory: bool = True,
        deployment: Deployment | None = None,
    ) -> None:
        if backend not in BACKENDS:
            raise ConfigError("backend", backend, "one of: " + ", ".join(BACKENDS))
        if deployment is not None:
            scenario = deployment.scenario
        if scenario is None:
            scenario = make_scenario(config if config is not None else Config(), scenario_seed)
        self.scenario = scenario
        self.config = scenario.config
        self.deployment = deployment if deployment is not None else plan_deployment(scenario)
        self.grid = FlightGrid.from_config(self.config)
        self.masks = area_masks(self.grid, self.deployment.area_xy_m, self.deployment.area_radius_m)
        self.backend = backend
        self.record_trajectory = record_trajectory
        self.model = fastnet.build_fast_model(self.deployment, self.grid, self.masks)
        self.tbs_users = fastnet.build_tbs_users_model(self.deployment)
        n, t = self.n_uavs, self.deployment.n_targets
        self.positions = np.zeros((n, 3), dtype=np.int64)
        self._power = np.zeros((n, t))
        self._dist2 = np.zeros((n, t))
        self._ints, self._floats = fastnet.packed_buffers(n)
        (
            self._moved,
            self._served,
            self._associated,
            self._rewards,
            self._uav_returns,
            self._acc,
        ) = fastnet.unpack.py_func(self._ints, self._floats)  # numpy views of the buffers
        self._tbs_power = tbs_power_w(self.deployment) if backend == "reference" else None
        self.rng = np.random.default_rng()
        self.battery = 0
        self.trajectory: list[NDArray[np.int64]] = []
        self._cells = [self.masks.cells(k) for k in range(n)]
        self.fixed_start = self.sample_start(np.random.default_rng(self.config.uav.start_seed))
        self._step_kernel = fastnet.entry_point(
            fastnet.step_and_record,
            self.model,
            self.positions,
            self._power,
            self._dist2,
            np.zeros(n, dtype=np.int64),
            self._ints,
            self._floats,
        )
        self._needs_reset = True

    # -- properties ---------------------------------------------------------------------------
    @property
    def n_uavs(self) -> int:
        return self.deployment.n_uavs

    @property
    def m_total(self) -> NDArray[np.float64]:
        return self.deployment.m_total

    @property
    def n_targets(self) -> int:
        return self.deployment.n_targets

    def positions_m(self, positions: NDArray[np.int64] | None = None) -> NDArray[np.float64]:
        """(N, 3) UAV positions in metres (the current ones by default)."""
        return self.grid.position_m(self.positions if positions is None else positions)

    # -- episode ------------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> StepResult:
        """Start an episode; ``seed`` reseeds the simulator's generator (as gymnasium does)."""
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        return self.start_episode(self.episode_start(self.rng))

    def episode_start(self, rng: np.random.Generator) -> NDArray[np.int64]:
        """The start of the next episode: the fixed start, or a new draw from ``rng``."""
        if self.config.uav.start_mode == "fixed":
            return self.fixed_start.copy()
        return self.sample_start(rng)

    def start_episode(self, positions: NDArray[np.int64]) -> StepResult:
        """Start an episode from given start nodes (``reset`` draws them)."""
        self.positions = np.asarray(positions, dtype=np.int64).reshape(self.n_uavs, 3).copy()
        self.battery = self.config.uav.battery_steps
        self.trajectory = [self.positions.copy()] if self.record_trajectory else []
        self._needs_reset = False
        self._floats[:] = 0.0
        return self._evaluate(np.ones(self.n_uavs, dtype=bool))

    def kernel_buffers(self) -> tuple:
        """(model, positions, power, dist2, ints, floats): the state the compiled kernels drive.

        For agents whose whole episode loop is compiled (the tabular agent); call
        :meth:`start_episode` before and :meth:`finish_external_episode` after.
        """
        if self.backend != "fast":
            raise RuntimeError("compiled episode loops need the fast backend")
        return self.model, self.positions, self._power, self._dist2, self._ints, self._floats

    def finish_external_episode(self, steps: int) -> None:
        """Account for ``steps`` taken by a compiled loop on :meth:`kernel_buffers`."""
        self.battery -= steps
        self._needs_reset = True

    def sample_start(self, rng: np.random.Generator) -> NDArray[np.int64]:
        """Distinct start nodes, uniform over each UAV's area and altitude levels."""
        pos = np.zeros((self.n_uavs, 3), dtype=np.int64)
        taken: set[tuple[int, int, int]] = set()
        for n, cells in enumerate(self._cells):
            for _ in range(10_000):
                ix, iy = cells[rng.integers(len(cells))]
                cell = (int(ix), int(iy), int(rng.integers(self.grid.n_levels)))
                if cell not in taken:
                    break
            else:  # pragma: no cover - only with more UAVs than nodes
                raise RuntimeError(f"no free start node for UAV {n}")
            taken.add(cell)
            pos[n] = cell
        return pos

    def set_positions(self, positions: NDArray[np.int64]) -> StepResult:
        """Put the UAVs on given nodes (for baselines, tests and replays) and evaluate."""
        self.positions = np.asarray(positions, dtype=np.int64).reshape(self.n_uavs, 3).copy()
        return self._evaluate(np.ones(self.n_uavs, dtype=bool))

    def step(self, actions: NDArray[np.int64]) -> StepResult:
        """Apply one action per UAV (0 front, 1 back, 2 left, 3 right, 4 up, 5 down, 6 hover)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        if not (isinstance(actions, np.ndarray) and actions.dtype == np.int64 and actions.ndim == 1):
            actions = np.ascontiguousarray(actions, dtype=np.int64).reshape(-1)
        if self.backend == "fast":
            r_sys = self._step_kernel(
                self.model,
                self.positions,
                self._power,
                self._dist2,
                actions,
                self._ints,
                self._floats,
            )
            if r_sys != r_sys:  # NaN: the kernel refused the actions
                raise self._bad_actions(actions)
            result = self._result(r_sys, self._moved)
        else:
            if actions.shape != (self.n_uavs,) or not _actions_valid(actions):
                raise self._bad_actions(actions)
            self.positions, moved = reference_moves(self.positions, actions, self.masks, self.grid.n_levels)
            result = self._evaluate(moved, count_step=True)
        self.battery -= 1
        if self.record_trajectory:
            self.trajectory.append(self.positions.copy())
        result.truncated = self.battery <= 0 and not result.terminated
        self._needs_reset = result.terminated or result.truncated
        return result

    def _bad_actions(self, actions: NDArray) -> ConfigError:
        return ConfigError("actions", actions.tolist(), f"{self.n_uavs} integers in 0..{N_ACTIONS - 1}")

    @property
    def stats(self) -> EpisodeStats:
        """The current episode's totals."""
        acc = self._acc
        return EpisodeStats(
            steps=int(acc[fastnet.ACC_STEPS]),
            system_return=float(acc[fastnet.ACC_SYSTEM_RETURN]),
            uav_returns=self._uav_returns.copy(),
            coverage=float(acc[fastnet.ACC_COVERAGE]),
            best_coverage=float(acc[fastnet.ACC_BEST_COVERAGE]),
            success=bool(acc[fastnet.ACC_TERMINATED]),
        )

    @property
    def done(self) -> bool:
        """The episode has ended (reset before stepping again)."""
        return self._needs_reset

    def coverage(self, served: NDArray[np.int64]) -> float:
        """Fraction of the discovered unserved UEs that are served."""
        return float(served.sum()) / self.n_targets

    # -- evaluation ---------------------------------------------------------------------------
    def _evaluate(self, moved: NDArray[np.bool_], count_step: bool = False) -> StepResult:
        if self.backend == "fast":
            fastnet.refresh_rows(self.model, self.positions, self._power, self._dist2)
            r_sys = fastnet.evaluate(
                self.model, self._power, self._dist2, self._served, self._associated, self._rewards
            )
        else:
            state = evaluate_network(self.deployment, self.positions_m(), self._tbs_power)
            n = self.n_uavs
            serving = state.serving
            self._served[:] = state.uav_served
            self._associated[:] = np.bincount(serving[(serving >= 0) & (serving < n)], minlength=n)
            self._rewards[:] = state.rewards
            r_sys = state.system_reward
        fastnet.record(
            self.n_targets,
            self._served,
            self._rewards,
            r_sys,
            self._acc,
            self._uav_returns,
            count_step,
        )
        return self._result(r_sys, moved)

    def _result(self, r_sys: float, moved: NDArray) -> StepResult:
        ints = self._ints[1:].copy()  # one copy for served and associated
        return StepResult(
            rewards=self._rewards.copy(),
            system_reward=float(r_sys),
            served=ints[0],
            associated=ints[1],
            terminated=bool(self._acc[fastnet.ACC_TERMINATED]),
            truncated=False,
            moved=moved.astype(bool),
        )

    def network_state(self) -> NetworkState:
        """The full reference evaluation (every UE, every transmitter) at the current position."""
        return evaluate_network(self.deployment, self.positions_m(), self._tbs_power)

    def tbs_rate_loss(self) -> dict[str, float]:
        """The rate loss UAV interference causes to TBS-served UEs at the current position.

        ``mean_loss_fraction``: mean over those UEs of 1 - rate / rate without UAVs;
        ``sum_rate_loss_bps``; ``served_lost``: UEs the UAVs push below rate_th.
        """
        if self.backend == "reference":
            return tbs_rate_loss(self.deployment, self.positions_m())
        out = np.zeros(3)
        fastnet.tbs_rate_loss(self.model, self.tbs_users, self.positions, out)
        return {"mean_loss_fraction": out[0], "sum_rate_loss_bps": out[1], "served_lost": out[2]}

    def fast_target_sinr(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """(T,) serving UAV and SINR of every target, from the fast path (for tests)."""
        fastnet.refresh_rows(self.model, self.positions, self._power, self._dist2)
        owner = np.zeros(self.n_targets, dtype=np.int64)
        sinr = np.zeros(self.n_targets)
        fastnet.targets_sinr(self.model, self._power, self._dist2, owner, sinr)
        return owner, sinr

    def served_after_each_action(self, n: int) -> NDArray[np.int64]:
        """(7,) M_n if UAV n alone took each action now (-1 where the move is not allowed)."""
        out = np.zeros(N_ACTIONS, dtype=np.int64)
        if self.backend != "fast":
            fastnet.refresh_rows(self.model, self.positions, self._power, self._dist2)
        fastnet.served_after_each_action(self.model, self.positions, self._power, self._dist2, n, out)
        return out
