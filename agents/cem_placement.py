"""Cross-entropy policy search over placements: learn where to hover from whole-episode outcomes.

The policy is open-loop and has 3 numbers per UAV: an offset (x, y in grid nodes, altitude in
levels) from the circle-centre placement that ``mec_hover`` plans for the current deployment.
Each UAV flies to the node of its area nearest its centre plus offset (one node per step, like
``mec_hover``) and hovers there for the rest of the episode.

Training is the cross-entropy method (Rubinstein 1999; as policy search: Mannor, Rubinstein and
Gat 2003, Szita and Lorincz 2006), one episode per candidate:

1. a generation draws ``population`` offset vectors from a diagonal Gaussian (mean 0 and a standard
   deviation of ``sigma_init`` times each area's half-width, and of the altitude range, at first);
2. each candidate is played for one whole training episode; its fitness is that episode's final
   coverage (``fitness: coverage_final``, the metric of every built-in task but ``energy`` and
   ``disaster``) or its service time (``fitness: service_time``, theirs), ties broken by the
   episode's return (sum of r_sys);
3. the ``elite_frac`` best candidates of the generation give the new mean and standard deviation,
   blended with the old ones by ``smoothing`` (1: the elites' alone), the deviation never below
   ``sigma_min``.

What it learns from: only the episodes it plays, as every learner does. What it is not told: the
radio model, the UEs' positions beyond what ``mec_hover`` uses to plan the centres (the warm
start shared with ``ppo_from_centres``), or any what-if evaluation; the reference planner
(:mod:`uavrl.tasks.planner`) evaluates placements without flying there, about a million per layout.
It is sample-hungry: a candidate costs a whole episode, so it needs thousands of episodes where
PPO is given a hundred, but an episode costs milliseconds and no network update. It is the
reference point for what direct search over this policy class reaches, not an agent that reacts:
on tasks where the world moves (``mobile``, ``aftershock``, ``disaster``) its placement is fixed for
the episode, and on ``generalize`` (a new layout every episode) it learns one offset shared by
every layout.

``act`` flies to the best candidate played in training (``act_on: best``; on a static task the
fitness of a candidate is exact, so this is the best placement found) or to the current mean
(``act_on: mean``, which does not chase one lucky episode where the world is random: on
``generalize`` every candidate meets another layout, and the best is the one that met the easiest).
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.base import Agent
from uavrl.agents.baselines import MECHoverAgent, towards
from uavrl.agents.coarse_tabular import nearest_nodes
from uavrl.agents.tracks import Track

from uavrl.core.config import Choice, Number
from uavrl.core.errors import FileError
from uavrl.core.io import atomic_write_with
from uavrl.core.loaders import read_npz, set_rng_state
from uavrl.engine.episode import service_time
from uavrl.engine.simulator import Simulator


def snap_targets(
    sim: Simulator, centres: NDArray[np.int64], offsets: NDArray[np.float64]
) -> NDArray[np.int64]:
    """(N, 3) target nodes: for each UAV, the node of its area nearest ``centres + offsets``.

    ``offsets`` is (N, 3): x and y in grid nodes, altitude in levels. Horizontally the nearest
    allowed node, then the nearest altitude level (:func:`uavrl.agents.coarse_tabular.nearest_nodes`;
    a level beyond the grid's is its top or bottom one).
    """
    want = centres.astype(np.float64) + offsets
    levels = np.arange(sim.grid.n_levels, dtype=np.float64)
    positions_m = np.column_stack(
        [want[:, :2] * sim.grid.cell_m, np.interp(want[:, 2], levels, sim.grid.z_levels_m)]
    )
    return nearest_nodes(sim, positions_m)


def initial_sigma(sim: Simulator, fraction: float) -> NDArray[np.float64]:
    """(N, 3) the first generation's deviations: ``fraction`` of each area's half-width (nodes)
    in x and y, and of half the altitude range (levels)."""
    sigma = np.zeros((sim.n_uavs, 3))
    for n in range(sim.n_uavs):
        half = np.ptp(sim.masks.cells(n), axis=0) / 2.0
        sigma[n, :2] = fraction * max(float(half.max()), 1.0)
    sigma[:, 2] = fraction * max((sim.grid.n_levels - 1) / 2.0, 1.0)
    return sigma


def elite_update(
    samples: NDArray[np.float64],
    fitness: NDArray[np.float64],
    mean: NDArray[np.float64],
    sigma: NDArray[np.float64],
    elite_frac: float,
    smoothing: float,
    sigma_min: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The cross-entropy update: the new (mean, sigma) from one generation.

    ``samples`` (P, N, 3) and ``fitness`` (P, 2): coverage, then return. The ``ceil(elite_frac * P)``
    best (at least one; by coverage, then return, then the earlier candidate) give the elite mean
    and standard deviation, blended as ``smoothing * elite + (1 - smoothing) * old``; sigma is
    floored at ``sigma_min``.
    """
    k = max(1, int(np.ceil(elite_frac * len(fitness) - 1e-9)))
    elite = samples[ranking(fitness)[:k]]
    new_mean = smoothing * elite.mean(axis=0) + (1.0 - smoothing) * mean
    new_sigma = smoothing * elite.std(axis=0) + (1.0 - smoothing) * sigma
    return new_mean, np.maximum(new_sigma, sigma_min)


def ranking(fitness: NDArray[np.float64]) -> NDArray[np.int64]:
    """Indices of ``fitness`` (P, 2) best first: by column 0, then column 1, then index."""
    return np.lexsort((-fitness[:, 1], -fitness[:, 0])).astype(np.int64)


class CEMPlacementAgent(Agent):
    """Cross-entropy policy search: where to hover, one training episode per candidate placement."""

    name = "cem_placement"
    track = Track.PLANNING  # searches offsets from the circle centres, read from the simulator
    observation_mode = "position"
    untuned = None  # not a tuned variant of another agent
    defaults = {
        "population": 100,
        "elite_frac": 0.05,
        "sigma_init": 0.5,
        "sigma_min": 0.5,
        "smoothing": 0.7,
        "act_on": "best",
        "fitness": "coverage_final",
    }
    param_checks = {
        "population": Number(2, 100_000, integer=True),
        "elite_frac": Number(0.0, 1.0, low_open=True),
        "sigma_init": Number(0.0, 10.0, low_open=True),
        "sigma_min": Number(0.0, 100.0),
        "smoothing": Number(0.0, 1.0, low_open=True),
        "act_on": Choice(("best", "mean")),
        "fitness": Choice(("coverage_final", "service_time")),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        self.rng = np.random.default_rng(self.seed)
        n = simulator.n_uavs
        self.mean = np.zeros((n, 3))
        self.sigma = initial_sigma(simulator, float(self.params["sigma_init"]))
        self.samples = np.zeros((0, n, 3))  # this generation's candidates ...
        self.fitness = np.zeros((0, 2))  # ... and (coverage, return) of those played so far
        self.best = np.zeros((n, 3))  # the best candidate played (offsets)
        self.best_fitness = np.array([-np.inf, -np.inf])  # (coverage, return)
        self.generation = 0
        self._centres = MECHoverAgent(simulator)  # plans the centres again for a new deployment
        self._targets: NDArray[np.int64] | None = None

    # -- the policy ---------------------------------------------------------------------------
    def targets(self, sim: Simulator, offsets: NDArray[np.float64]) -> NDArray[np.int64]:
        """(N, 3) the nodes the UAVs fly to on ``sim``'s deployment with ``offsets``."""
        self._centres.reset_episode(sim)
        return snap_targets(sim, self._centres.targets, offsets)

    def policy_offsets(self) -> NDArray[np.float64]:
        """(N, 3) the offsets ``act`` flies to (``act_on``)."""
        if self.params["act_on"] == "mean" or not np.isfinite(self.best_fitness[0]):
            return self.mean
        return self.best

    def reset_episode(self, simulator: Simulator) -> None:
        """Plan this episode's targets (the centres again if the deployment changed)."""
        self._targets = self.targets(simulator, self.policy_offsets())

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        """Towards the policy's targets, then hover (the first step of an episode plans them)."""
        if self._targets is None or simulator.stats.steps == 0:
            self.reset_episode(simulator)
        assert self._targets is not None
        return towards(simulator.positions, self._targets)

    # -- training -----------------------------------------------------------------------------
    def episode_metric(self, sim: Simulator) -> float:
        """The fitness of the episode ``sim`` has just played (``fitness``).

        ``coverage_final``: the fraction of the discovered UEs served at the last step;
        ``service_time``: :func:`uavrl.engine.episode.service_time`, the metric of ``energy`` and
        ``disaster``.
        """
        s = sim.stats
        if self.params["fitness"] == "service_time":
            return service_time(s.system_return, s.steps, sim.n_uavs, sim.config.uav.battery_steps)
        return float(s.coverage)

    def train_episode(self, simulator: Simulator) -> float:
        """Play the generation's next candidate for one episode; update after the last one.

        Returns the generation's mean deviation (in nodes and levels), CEM's exploration.
        """
        population = int(self.params["population"])
        if len(self.fitness) == len(self.samples):  # a new generation
            noise = self.rng.standard_normal((population, *self.mean.shape))
            self.samples = self.mean + self.sigma * noise
            self.fitness = np.zeros((0, 2))
        offsets = self.samples[len(self.fitness)]
        simulator.reset(seed=int(self.rng.integers(2**63 - 1)))
        targets = self.targets(simulator, offsets)
        while not simulator.done:
            simulator.step(towards(simulator.positions, targets))
        score = np.array([self.episode_metric(simulator), simulator.stats.system_return])
        self.fitness = np.vstack([self.fitness, score])
        if tuple(score) > tuple(self.best_fitness):
            self.best, self.best_fitness = offsets.copy(), score
        if len(self.fitness) == population:
            p = self.params
            self.mean, self.sigma = elite_update(
                self.samples,
                self.fitness,
                self.mean,
                self.sigma,
                p["elite_frac"],
                p["smoothing"],
                p["sigma_min"],
            )
            self.generation += 1
        self._targets = None
        return float(self.sigma.mean())

    # -- files --------------------------------------------------------------------------------
    def _policy_arrays(self) -> dict[str, np.ndarray]:
        return {"mean": self.mean, "best": self.best, "best_fitness": self.best_fitness}

    def save(self, path: str | Path) -> None:
        """The offsets ``act`` may use: the mean, the best candidate and its fitness."""
        atomic_write_with(path, lambda fh: np.savez(fh, **self._policy_arrays()))

    def load(self, path: str | Path) -> None:
        """Read :meth:`save`'s file (no pickles); a missing, corrupt or foreign file is one line."""
        self._set_policy(self._read_policy(read_npz(path, "agent file"), path, "agent file"))

    def _read_policy(
        self, data: dict[str, np.ndarray], path: str | Path, field: str
    ) -> dict[str, np.ndarray]:
        """The policy's arrays of a file, checked (shapes, float dtypes, finite offsets, a fitness
        that is finite or the untrained (-inf, -inf)); nothing is changed yet."""
        shape = self.mean.shape
        out = {}
        for key, want in (("mean", shape), ("best", shape), ("best_fitness", (2,))):
            value = data.get(key)
            if value is None or value.shape != want or not np.issubdtype(value.dtype, np.floating):
                raise FileError(
                    field, path, f"no {key} of shape {want}", f"a {self.name} file of {shape[0]} UAVs"
                )
            out[key] = np.array(value, dtype=np.float64)
        if not (np.isfinite(out["mean"]).all() and np.isfinite(out["best"]).all()):
            raise FileError(field, path, "offsets with NaN or infinity", "finite offsets")
        fit = out["best_fitness"]
        if not (np.isfinite(fit).all() or (fit == -np.inf).all()):
            raise FileError(
                field, path, f"best_fitness {fit.tolist()}", "finite numbers, or -inf twice (untrained)"
            )
        return out

    def _set_policy(self, arrays: dict[str, np.ndarray]) -> None:
        self.mean, self.best, self.best_fitness = arrays["mean"], arrays["best"], arrays["best_fitness"]
        self._targets = None

    def checkpoint(self, path: str | Path) -> None:
        """Everything to resume exactly: the search's state, the generation so far, the RNG."""
        extra = {
            "sigma": self.sigma,
            "samples": self.samples,
            "fitness": self.fitness,
            "generation": np.array(self.generation),
            **{k: np.array(v) for k, v in self.counters().items()},
            "rng": np.array(json.dumps(self.rng.bit_generator.state)),
        }
        atomic_write_with(path, lambda fh: np.savez(fh, **self._policy_arrays(), **extra))

    def restore(self, path: str | Path) -> None:
        """Read :meth:`checkpoint`'s file; a refused file changes nothing."""
        data = read_npz(path, "checkpoint file")
        policy = self._read_policy(data, path, "checkpoint file")
        population = int(self.params["population"])
        try:
            arrays = {k: data[k] for k in ("sigma", "samples", "fitness")}
            if not all(np.issubdtype(a.dtype, np.floating) for a in arrays.values()):
                raise TypeError("not floats")
            sigma, samples, fitness = (
                np.array(arrays[k], dtype=np.float64) for k in ("sigma", "samples", "fitness")
            )
            if (
                sigma.shape != self.mean.shape
                or samples.ndim != 3
                or samples.shape[1:] != self.mean.shape
                or len(samples) not in (0, population)  # a generation of this population, or none yet
                or fitness.ndim != 2
                or fitness.shape[1] != 2
                or len(fitness) > len(samples)
                or not (
                    np.isfinite(sigma).all() and np.isfinite(samples).all() and np.isfinite(fitness).all()
                )
                or (sigma < 0).any()
            ):
                raise ValueError("shapes or values")
            generation = _count(data["generation"])
            counters = {"episode": _count(data["episode"]), "env_steps": _count(data["env_steps"])}
            if "uav_steps" in data:  # counted since the base class owns it
                counters["uav_steps"] = _count(data["uav_steps"])
            elapsed = data["elapsed"]
            if (
                elapsed.shape != ()
                or not np.issubdtype(elapsed.dtype, np.floating)
                or not 0 <= float(elapsed) < np.inf
            ):
                raise ValueError("elapsed")
            counters["elapsed"] = float(elapsed)
            checked = SimpleNamespace(simulator=self.simulator)
            Agent.restore_counters(checked, counters)  # type: ignore[arg-type]  # checked, nothing set
            rng_state = data["rng"]
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise FileError(
                "checkpoint file",
                path,
                f"incomplete or damaged ({type(exc).__name__})",
                f"a {self.name} checkpoint of population {population}",
            ) from None
        set_rng_state(
            np.random.default_rng().bit_generator, rng_state, path, "checkpoint file"
        )  # refused here
        self._set_policy(policy)
        self.sigma, self.samples, self.fitness, self.generation = sigma, samples, fitness, generation
        self.restore_counters(counters)
        set_rng_state(self.rng.bit_generator, rng_state, path, "checkpoint file")


def _count(value: np.ndarray) -> int:
    """A 0-d non-negative integer array's value (ValueError otherwise)."""
    if value.shape != () or not np.issubdtype(value.dtype, np.integer) or int(value) < 0:
        raise ValueError("not a count")
    return int(value)
