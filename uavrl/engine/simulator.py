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

The network lives behind a backend (:mod:`uavrl.engine.backend`); two give the same results:
``"fast"`` (default, :mod:`uavrl.engine.fast`) and ``"reference"`` (plain numpy,
:mod:`uavrl.engine.reference`, readable). The episode rules (battery, termination, truncation, the totals) are
:mod:`uavrl.engine.episode`'s, applied inside every backend's step; the simulator holds the episode
(start, trajectory, stats, whether a reset is due) and reads the outcome from the backend.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uavrl.core.config import Config
from uavrl.core.errors import ConfigError
from uavrl.core.guard import check_unsealed
from uavrl.engine import episode
from uavrl.engine.backend import NetworkBackend
from uavrl.engine.fast import FastBackend, FastState
from uavrl.engine.reference import NetworkState, evaluate_network
from uavrl.engine.registry import BACKENDS, BackendFactory, make_backend
from uavrl.radio.links import tbs_power_w
from uavrl.world.deployment import Deployment, plan_deployment
from uavrl.world.dynamics import world_for
from uavrl.world.grid import ACTION_DELTAS, HOVER, N_ACTIONS, FlightGrid, area_masks, reference_moves
from uavrl.world.hook import STATIC, World, WorldChange
from uavrl.world.scenario import Scenario, make_scenario

_TERMINATED, _TRUNCATED = episode.ACC_TERMINATED, episode.ACC_TRUNCATED  # read at every step

__all__ = [
    "BACKENDS",
    "N_ACTIONS",
    "EpisodeStats",
    "Simulator",
    "StepResult",
    "reference_moves",
]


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


class Simulator:
    """The multi-UAV simulator over one deployment.

    Args:
        config: the configuration (the scenario's, when ``scenario`` is given).
        scenario_seed: seed of the UE point process (ignored when ``scenario`` is given).
        scenario: a prebuilt (e.g. loaded) scenario.
        backend: ``"fast"`` or ``"reference"``, or a factory ``(deployment, grid, masks) ->
            NetworkBackend``.
        record_trajectory: keep every visited joint position (for rendering).
        deployment: a prebuilt deployment (its scenario is used).
        world: the world's dynamics (:mod:`uavrl.world.hook`); default the one the config asks for
            (:func:`uavrl.world.dynamics.world_for`: the static world unless a dynamic is on).
    """

    def __init__(
        self,
        config: Config | None = None,
        scenario_seed: int = 0,
        scenario: Scenario | None = None,
        backend: str | BackendFactory = "fast",
        record_trajectory: bool = True,
        deployment: Deployment | None = None,
        world: World | None = None,
    ) -> None:
        check_unsealed("building a Simulator")  # a learning-track agent is handed its env view
        if not callable(backend) and backend not in BACKENDS:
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
        self.backend: NetworkBackend = make_backend(backend, self.deployment, self.grid, self.masks)
        self._backend_arg, self._world_arg = backend, world  # what a copy is built with
        self.record_trajectory = record_trajectory
        self.rng = np.random.default_rng()
        self.trajectory: list[NDArray[np.int64]] = []
        self._cells = [self.masks.cells(k) for k in range(self.n_uavs)]
        self._first_areas = (self.deployment, self.masks, self._cells)  # what a reset goes back to
        self.fixed_start = self.sample_start(np.random.default_rng(self.config.uav.start_seed))
        if world is None:  # the dynamics the config asks for (docs/dynamics.md); None: static
            world = world_for(self.config)
        ch = self.config.channel
        for name, value in (("a2g_shadowing", ch.a2g_shadowing), ("backhaul_model", ch.backhaul_model)):
            if world is not None and value != "off":
                raise ConfigError(
                    f"channel.{name}",
                    value,
                    "off in a world that changes during an episode (not supported yet)",
                )
        self.world = world if world is not None else STATIC
        self._dynamic = not self.world.static
        self._world_fresh = False  # a dynamic world's episode begun by episode_start, not yet started
        self._prices_steps = self._dynamic and self.world.prices_steps
        self._backend_step = self.backend.step
        self._acc = self.backend.accumulator
        self._needs_reset = True
        self.world_changed_step = 0  # the episode step of the world's last change (0: its start)

    def __deepcopy__(self, memo: dict[int, object]) -> Simulator:
        """Refused: the backend's compiled step is bound to this simulator's state arrays, so a deep
        copy would step the original. Use :meth:`copy` (a fresh simulator of the first deployment)
        and replay the episode's actions, or a batch's snapshot (:mod:`uavrl.engine.batched`)."""
        raise TypeError(
            "a Simulator cannot be deep-copied (its compiled step stays bound to the original's "
            "state): use Simulator.copy() and replay the actions, or a batch snapshot"
        )

    def copy(self) -> Simulator:
        """Another simulator of this one's first deployment, with its own state, generator and
        world (a fresh one of the kind the config asks for, or a copy of the world it was given);
        on the fast backend it shares the first deployment's model (the power table is not built
        twice). A batch's copies are made this way (:mod:`uavrl.engine.batched`)."""
        first = self._first_areas[0]
        backend = self._backend_arg
        if backend == "fast" and isinstance(self.backend, FastBackend):
            model = self.backend.first_model

            def backend(dep, grid, masks):  # noqa: ANN001, ANN202 (the backend factory's signature)
                return FastBackend(dep, grid, masks, model=model)

        world = None if self._world_arg is None else copy.deepcopy(self._world_arg)
        return Simulator(deployment=first, backend=backend, record_trajectory=False, world=world)

    @property
    def one_layout(self) -> bool:
        """Whether every episode is played on this one deployment (no new layout at a reset)."""
        return True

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

    @property
    def positions(self) -> NDArray[np.int64]:
        """(N, 3) the UAVs' grid nodes now (read-only; :meth:`set_positions` moves them)."""
        return self.backend.positions

    @property
    def served(self) -> NDArray[np.int64]:
        """(N,) M_n now (read-only)."""
        return self.backend.served

    @property
    def associated(self) -> NDArray[np.int64]:
        """(N,) the UEs associated with each UAV now, its load (read-only)."""
        return self.backend.associated

    @property
    def rewards(self) -> NDArray[np.float64]:
        """(N,) r_n of the last evaluation (read-only)."""
        return self.backend.rewards

    @property
    def battery(self) -> float:
        """Battery left in this episode, in the unit of :attr:`battery_capacity` (steps by default)."""
        return float(self._acc[episode.ACC_BATTERY])

    @property
    def battery_capacity(self) -> float:
        """The full battery (``uav.battery_steps`` steps, or what the world says, e.g. joules)."""
        if self._dynamic:
            return self.world.battery_capacity(self)
        return float(self.config.uav.battery_steps)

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
        """The start of the next episode: the fixed start, or a new draw from ``rng``.

        With a dynamic world, the world's ``on_reset`` first sets the world to start from.
        """
        if self._dynamic:
            self.apply_world_change(self.world.on_reset(self, rng))
            self._world_fresh = True  # the next start_episode begins this world's episode
        if self.config.uav.start_mode == "fixed":
            return self.fixed_start.copy()
        return self.sample_start(rng)

    def start_episode(self, positions: NDArray[np.int64]) -> StepResult:
        """Start an episode from given start nodes (``reset`` draws them).

        A dynamic world must have begun its episode first (:meth:`episode_start` or ``reset``):
        its clock, events and batteries are the episode's; starting again from the end of the
        last one would carry them over (an energy battery then never ran out).
        """
        if self._dynamic and not self._world_fresh:
            raise RuntimeError("a dynamic world's episode starts with reset() or episode_start()")
        self._world_fresh = False
        positions = self._as_positions(positions)
        step_cost = 0.0 if self._prices_steps else 1.0  # such a world charges after each step
        r_sys = self.backend.reset(positions, self.battery_capacity, step_cost)
        self.world_changed_step = 0
        self.trajectory = [positions.copy()] if self.record_trajectory else []
        self._needs_reset = False
        return self._result(r_sys)

    def start_compiled_episode(self, positions: NDArray[np.int64]) -> FastState:
        """Start an episode whose steps a compiled loop takes; returns the fast backend's state.

        The loop steps it with :func:`uavrl.engine.loops.step_state` until
        :func:`uavrl.engine.loops.state_over` (the same episode rules as :meth:`step`); afterwards
        :attr:`stats`, :attr:`positions` and :meth:`tbs_rate_loss` describe the episode it played,
        and :meth:`step` refuses until the next reset. The trajectory holds the start only.
        """
        if not isinstance(self.backend, FastBackend):
            raise RuntimeError("compiled episode loops need the fast backend")
        if self._dynamic:
            raise RuntimeError("compiled episode loops need the static world (step a dynamic one)")
        self.start_episode(positions)
        self._needs_reset = True
        return self.backend.state

    def sample_start(self, rng: np.random.Generator) -> NDArray[np.int64]:
        """Distinct start nodes, uniform over each UAV's area and altitude levels."""
        pos = np.zeros((self.n_uavs, 3), dtype=np.int64)
        taken: set[tuple[int, int, int]] = set()
        if self._cells is None:
            self._cells = [self.masks.cells(k) for k in range(self.n_uavs)]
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
        return self._result(self.backend.place(self._as_positions(positions)))

    def evaluate_at(self, positions: NDArray[np.int64]) -> NDArray[np.int64]:
        """(N,) M_n with the UAVs on ``positions``, changing nothing (what-if questions)."""
        return self.backend.evaluate(self._as_positions(positions))

    def served_if_alone(self, n: int) -> NDArray[np.int64]:
        """(7,) M_n if UAV n alone took each action now, the others holding (-1: move not allowed).

        On the fast backend one compiled call that recomputes only UAV n's row; on any other
        backend, one what-if evaluation per allowed action. Nothing changes.
        """
        if isinstance(self.backend, FastBackend):
            return self.backend.served_if_alone(n)
        out = np.full(N_ACTIONS, -1, dtype=np.int64)
        pos = self.positions
        for a in range(N_ACTIONS):
            target = pos[n] + ACTION_DELTAS[a]
            allowed = a == HOVER or (
                0 <= target[2] < self.grid.n_levels
                and self.masks.allowed(n, int(target[0]), int(target[1]))
                and not (np.delete(pos, n, axis=0) == target).all(axis=1).any()
            )
            if allowed:
                trial = pos.copy()
                trial[n] = target
                out[a] = self.evaluate_at(trial)[n]
        return out

    def step(self, actions: NDArray[np.int64]) -> StepResult:
        """Apply one action per UAV (0 front, 1 back, 2 left, 3 right, 4 up, 5 down, 6 hover)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and again after an episode ends")
        if not (isinstance(actions, np.ndarray) and actions.dtype == np.int64 and actions.ndim == 1):
            actions = np.ascontiguousarray(actions, dtype=np.int64).reshape(-1)
        if self._dynamic:
            return self._dynamic_step(actions)
        r_sys = self._backend_step(actions)
        if r_sys != r_sys:  # NaN: the backend refused the actions
            raise self._bad_actions(actions)
        return self._finish_step(r_sys)

    def _dynamic_step(self, actions: NDArray[np.int64]) -> StepResult:
        """:meth:`step` with the world's hooks: change the world, step, price the step."""
        if actions.shape != (self.n_uavs,) or ((actions < 0) | (actions >= N_ACTIONS)).any():
            raise self._bad_actions(actions)  # before the world changes
        self.apply_world_change(self.world.before_step(self, actions))
        r_sys = self._backend_step(actions)
        if self._prices_steps:
            self.backend.charge(self.world.step_cost(self))
        return self._finish_step(r_sys)

    def _finish_step(self, r_sys: float) -> StepResult:
        if self.record_trajectory:
            self.trajectory.append(self.positions.copy())
        result = self._result(r_sys)
        self._needs_reset = result.terminated or result.truncated
        return result

    def apply_world_change(self, change: WorldChange | None) -> None:
        """Take a changed world (``None``: nothing changed); the next step or evaluation sees it.

        The deployment (and scenario) become the change's; the UAVs' areas are rebuilt when they
        changed; the backend invalidates what the change names (see :mod:`uavrl.world.hook`).
        """
        if change is None or not change.any:
            return
        self.world_changed_step = int(self._acc[episode.ACC_STEPS])
        dep = change.deployment
        if dep.n_uavs != self.n_uavs:
            raise ValueError(f"a world change cannot change the number of UAVs ({self.n_uavs})")
        self.deployment = dep
        self.scenario = dep.scenario
        if change.areas_changed:
            first, masks, cells = self._first_areas
            if dep is first or (  # the first state's areas again (a reset): its masks
                np.array_equal(dep.area_xy_m, first.area_xy_m)
                and np.array_equal(dep.area_radius_m, first.area_radius_m)
            ):
                self.masks, self._cells = masks, cells
            else:
                self.masks = area_masks(self.grid, dep.area_xy_m, dep.area_radius_m)
                self._cells = None  # built when a start is drawn
        self.backend.update_world(change, self.masks)

    def _bad_actions(self, actions: NDArray[np.int64]) -> ConfigError:
        return ConfigError(
            "actions", np.asarray(actions).tolist(), f"{self.n_uavs} integers in 0..{N_ACTIONS - 1}"
        )

    @property
    def stats(self) -> EpisodeStats:
        """The current episode's totals."""
        acc = self._acc
        return EpisodeStats(
            steps=int(acc[episode.ACC_STEPS]),
            system_return=float(acc[episode.ACC_SYSTEM_RETURN]),
            uav_returns=self.backend.uav_returns.copy(),
            coverage=float(acc[episode.ACC_COVERAGE]),
            best_coverage=float(acc[episode.ACC_BEST_COVERAGE]),
            success=bool(acc[episode.ACC_TERMINATED]),
        )

    @property
    def done(self) -> bool:
        """The episode has ended (reset before stepping again)."""
        return self._needs_reset

    def coverage(self, served: NDArray[np.int64]) -> float:
        """Fraction of the discovered unserved UEs that are served."""
        return float(served.sum()) / self.n_targets

    # -- evaluation ---------------------------------------------------------------------------
    def _as_positions(self, positions: NDArray[np.int64]) -> NDArray[np.int64]:
        return np.asarray(positions, dtype=np.int64).reshape(self.n_uavs, 3).copy()

    def _result(self, r_sys: float) -> StepResult:
        b = self.backend
        acc = self._acc
        # positional, in StepResult's field order (rewards, system_reward, served, associated,
        # terminated, truncated, moved): at every step, about 0.4 us less than by keyword
        return StepResult(
            b.rewards.copy(),
            float(r_sys),
            b.served.copy(),
            b.associated.copy(),
            bool(acc[_TERMINATED]),
            bool(acc[_TRUNCATED]),
            b.moved.astype(bool),
        )

    def network_state(self) -> NetworkState:
        """The full reference evaluation (every UE, every transmitter) at the current position."""
        return evaluate_network(self.deployment, self.positions_m(), tbs_power_w(self.scenario))

    def tbs_rate_loss(self) -> dict[str, float]:
        """The rate loss UAV interference causes to TBS-served UEs at the current position.

        ``mean_loss_fraction``: mean over those UEs of 1 - rate / rate without UAVs;
        ``sum_rate_loss_bps``; ``served_lost``: UEs the UAVs push below rate_th.
        """
        return self.backend.tbs_rate_loss()
