"""Tabular Q-learning, faithful to the paper (section IV, Algorithm 2, Table II).

One independent Q-table per UAV over its own grid node (x, y, z) and the 7 actions. Each step
every UAV picks an action epsilon-greedily (eq. 23: probability 1 - eps + eps / k for the greedy
action, ties broken at random), the simulator applies the moves and the collision rule, and every
UAV updates its own table with the standard Q-learning rule

    Q(s, a) <- Q(s, a) + lr [r + gamma max_a' Q(s', a') - Q(s, a)]

(the paper prints ``Q + lr {r + gamma max[Q(s', a') - Q(s, a)]}``, a misplaced bracket). A
successful episode ends in a terminal state (no bootstrap); a battery-out is a time limit
(bootstrap), because the battery is not in the state. Epsilon decays by ``decay`` per episode (the
text; ``decay_per: step`` follows Algorithm 2) down to ``epsilon_min``.

The episode loop is compiled (numba) and drives the simulator's own fast step, so one training
episode costs one call from Python. In a dynamic world (:mod:`uavrl.world.hook`) the same compiled
action choice and update run around :meth:`Simulator.step` instead. Where the world changes a
UAV's area (an aftershock's ``extend`` or ``recluster``, docs/dynamics.md), its table grows to
the bounding box of every area it has had (:func:`grown_layout`): the learned values stay at their
nodes, the new nodes start at ``q_init``, and the grown table is kept across episodes (an episode
starts in the first state's areas, inside it), saved and loaded with it. Random numbers come from a
``numpy.random.Generator`` seeded by the agent's seed, drawn per episode, so training is
bit-identical for a seed and can be resumed exactly from a checkpoint.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numba
import numpy as np
from numpy.typing import NDArray
from uavrl.agents.base import Agent
from uavrl.agents.env_view import EnvView
from uavrl.agents.view import TaskView

from uavrl.core.config import Choice, Number
from uavrl.core.errors import FileError
from uavrl.core.io import atomic_write_with
from uavrl.core.loaders import read_npz, set_rng_state
from uavrl.engine import loops
from uavrl.engine.simulator import N_ACTIONS, Simulator
from uavrl.world.grid import AreaMasks

# columns of the per-UAV table layout ``qbox``
_OFF, _OX, _OY, _SY, _L = 0, 1, 2, 3, 4
# hyperparameters as passed to the kernel
_LR, _GAMMA, _DECAY, _EPS_MIN, _PER_STEP = 0, 1, 2, 3, 4


@numba.njit(cache=True, nogil=True)
def state_index(qbox, n, ix, iy, iz):
    """Row of UAV n's node (ix, iy, iz) in the stacked Q-table."""
    return qbox[n, _OFF] + ((ix - qbox[n, _OX]) * qbox[n, _SY] + (iy - qbox[n, _OY])) * qbox[n, _L] + iz


@numba.njit(cache=True, nogil=True)
def greedy_action(q, s, u):
    """argmax_a Q(s, a), ties broken by the uniform number ``u`` in [0, 1)."""
    best = q[s, 0]
    count = 1
    for a in range(1, q.shape[1]):
        v = q[s, a]
        if v > best:
            best = v
            count = 1
        elif v == best:
            count += 1
    k = int(u * count)
    for a in range(q.shape[1]):
        if q[s, a] == best:
            if k == 0:
                return a
            k -= 1
    return q.shape[1] - 1  # unreachable


@numba.njit(cache=True, nogil=True)
def choose_actions(q, qbox, pos, u, epsilon, states, actions):
    """Every UAV's epsilon-greedy action at ``pos``; its state row into ``states``.

    ``u[n]`` holds UAV n's three uniform numbers: explore?, which random action, greedy tie-break.
    """
    for n in range(pos.shape[0]):
        s = state_index(qbox, n, pos[n, 0], pos[n, 1], pos[n, 2])
        states[n] = s
        if u[n, 0] < epsilon:
            actions[n] = int(u[n, 1] * N_ACTIONS)
        else:
            actions[n] = greedy_action(q, s, u[n, 2])


@numba.njit(cache=True, nogil=True)
def q_update(q, qbox, pos, states, actions, rewards, terminal, lr, gamma):
    """Q(s, a) += lr [r + gamma max_a' Q(s', a') - Q(s, a)] for every UAV; no bootstrap if terminal."""
    for n in range(pos.shape[0]):
        s, a = states[n], actions[n]
        target = rewards[n]
        if not terminal:
            s2 = state_index(qbox, n, pos[n, 0], pos[n, 1], pos[n, 2])
            best = q[s2, 0]
            for b in range(1, q.shape[1]):
                if q[s2, b] > best:
                    best = q[s2, b]
            target += gamma * best
        q[s, a] += lr * (target - q[s, a])


@numba.njit(cache=True, nogil=True)
def q_learning_episode(state, q, qbox, uniforms, hp, epsilon):
    """One training episode of the fast backend's ``state`` (its start already set).

    Steps until the episode rules end the episode (:func:`uavrl.engine.loops.state_over`); returns
    (steps, epsilon). ``uniforms[t]`` holds the numbers of :func:`choose_actions` for step t;
    it has one row per unit of battery.
    """
    pos = state.positions
    n_uav = pos.shape[0]
    states = np.empty(n_uav, dtype=np.int64)
    actions = np.empty(n_uav, dtype=np.int64)
    lr, gamma = hp[_LR], hp[_GAMMA]
    steps = 0
    while steps < uniforms.shape[0]:
        choose_actions(q, qbox, pos, uniforms[steps], epsilon, states, actions)
        loops.step_state(state, actions)
        q_update(
            q,
            qbox,
            pos,
            states,
            actions,
            loops.state_rewards(state),
            loops.state_terminated(state),
            lr,
            gamma,
        )
        steps += 1
        if hp[_PER_STEP] != 0.0:
            epsilon = max(epsilon * hp[_DECAY], hp[_EPS_MIN])
        if loops.state_over(state):
            break
    return steps, epsilon


@numba.njit(cache=True, nogil=True)
def greedy_joint_action(q, qbox, pos, uniforms, out):
    """Greedy action of every UAV (ties broken by ``uniforms``)."""
    for n in range(pos.shape[0]):
        out[n] = greedy_action(q, state_index(qbox, n, pos[n, 0], pos[n, 1], pos[n, 2]), uniforms[n])


def _same_areas(a: AreaMasks, b: AreaMasks) -> bool:
    return (
        a.mask.shape == b.mask.shape
        and np.array_equal(a.origin, b.origin)
        and np.array_equal(a.size, b.size)
        and np.array_equal(a.mask, b.mask)
    )


def table_layout(sim: Simulator) -> NDArray[np.int64]:
    """(N, 5) per-UAV layout of the stacked Q-table: row offset, box origin x, y, box size y, levels.

    UAV n's table covers the bounding box of its area (sx * sy nodes) times the altitude levels.
    """
    origin, size = sim.masks.origin, sim.masks.size
    levels = sim.grid.n_levels
    sizes = size[:, 0] * size[:, 1] * levels
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    return np.stack([offsets, origin[:, 0], origin[:, 1], size[:, 1], np.full(len(size), levels)], 1).astype(
        np.int64
    )


def table_boxes(qbox: NDArray[np.int64], n_rows: int) -> NDArray[np.int64]:
    """(N, 4) each UAV's table box: origin x, y, size x, y (``n_rows``: rows of the whole table)."""
    ends = np.append(qbox[1:, _OFF], n_rows)
    sx = (ends - qbox[:, _OFF]) // (qbox[:, _SY] * qbox[:, _L])
    return np.stack([qbox[:, _OX], qbox[:, _OY], sx, qbox[:, _SY]], 1).astype(np.int64)


def grown_layout(qbox: NDArray[np.int64], n_rows: int, sim: Simulator) -> tuple[NDArray[np.int64], int]:
    """The table layout (and its row count) covering ``qbox``'s boxes and ``sim``'s area boxes."""
    box = table_boxes(qbox, n_rows)
    lo = np.minimum(box[:, :2], sim.masks.origin)
    hi = np.maximum(box[:, :2] + box[:, 2:], sim.masks.origin + sim.masks.size)
    size = hi - lo
    levels = qbox[:, _L]
    sizes = size[:, 0] * size[:, 1] * levels
    offsets = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    layout = np.stack([offsets, lo[:, 0], lo[:, 1], size[:, 1], levels], 1).astype(np.int64)
    return layout, int(sizes.sum())


def regrid_table(
    q: NDArray[np.float32], qbox: NDArray[np.int64], new: NDArray[np.int64], n_rows: int, fill: float
) -> NDArray[np.float32]:
    """``q`` (layout ``qbox``) in layout ``new`` of ``n_rows`` rows (its boxes contain ``qbox``'s):
    every value at its node, ``fill`` at the nodes ``qbox`` lacks."""
    old_box, new_box = table_boxes(qbox, q.shape[0]), table_boxes(new, n_rows)
    out = np.full((n_rows, q.shape[1]), fill, dtype=q.dtype)
    for n in range(len(new)):
        lv = int(qbox[n, _L])
        ox, oy, sx, sy = (int(v) for v in old_box[n])
        nx_, ny_, nsx, nsy = (int(v) for v in new_box[n])
        block = q[qbox[n, _OFF] : qbox[n, _OFF] + sx * sy * lv].reshape(sx, sy, lv, q.shape[1])
        target = out[new[n, _OFF] : new[n, _OFF] + nsx * nsy * lv].reshape(nsx, nsy, lv, q.shape[1])
        target[ox - nx_ : ox - nx_ + sx, oy - ny_ : oy - ny_ + sy] = block
    return out


def covers(outer: NDArray[np.int64], inner: NDArray[np.int64]) -> bool:
    """Whether every box of ``outer`` ((N, 4) origin, size) contains the same UAV's box of ``inner``."""
    return bool(
        (outer[:, :2] <= inner[:, :2]).all()
        and (outer[:, :2] + outer[:, 2:] >= inner[:, :2] + inner[:, 2:]).all()
    )


class TabularQAgent(Agent):
    """Independent tabular Q-learners, one per UAV (the paper's agent).

    Hyperparameters (Table II): ``learning_rate`` 0.5, ``gamma`` 0.9, ``epsilon`` 0.9,
    ``decay`` 0.999, ``epsilon_min`` 0.01, ``decay_per`` "episode" (or "step").
    """

    name = "tabular"
    observation_mode = "position"
    defaults = {
        "learning_rate": 0.5,
        "gamma": 0.9,
        "epsilon": 0.9,
        "decay": 0.999,
        "epsilon_min": 0.01,
        "decay_per": "episode",
        "q_init": 0.0,
    }

    param_checks = {
        "learning_rate": Number(0.0, 1.0, low_open=True),
        "gamma": Number(0.0, 1.0),
        "epsilon": Number(0.0, 1.0),
        "decay": Number(0.0, 1.0, low_open=True),
        "epsilon_min": Number(0.0, 1.0),
        "decay_per": Choice(("episode", "step")),
        "q_init": Number(-1e6, 1e6),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)  # checks every hyperparameter (param_checks)
        p = self.params
        self.qbox = table_layout(simulator)
        n_states = int((simulator.masks.size[:, 0] * simulator.masks.size[:, 1]).sum())
        self.q = np.full((n_states * simulator.grid.n_levels, N_ACTIONS), p["q_init"], dtype=np.float32)
        self.rng = np.random.default_rng(self.seed)
        self.epsilon = float(p["epsilon"])
        self._hp = np.array(
            [p["learning_rate"], p["gamma"], p["decay"], p["epsilon_min"], float(p["decay_per"] == "step")]
        )
        self._act_rng = np.random.default_rng([self.seed, 1])
        self._act_buf = np.zeros(simulator.n_uavs, dtype=np.int64)
        self._masks_seen = simulator.masks

    def cover_areas(self, sim: Simulator | TaskView) -> bool:
        """Grow the tables to cover the areas of ``sim`` (a simulator in training, the published
        TaskView in evaluation) now (a world that changed them); True if grown."""
        if sim.masks is self._masks_seen or _same_areas(sim.masks, self._masks_seen):
            return False
        self._masks_seen = sim.masks
        areas = np.concatenate([sim.masks.origin, sim.masks.size], axis=1).astype(np.int64)
        if covers(table_boxes(self.qbox, self.q.shape[0]), areas):
            return False
        layout, rows = grown_layout(self.qbox, self.q.shape[0], sim)
        self.q = regrid_table(self.q, self.qbox, layout, rows, self.params["q_init"])
        self.qbox = layout
        return True

    @property
    def table_bytes(self) -> int:
        """Memory of all the Q-tables (bytes)."""
        return int(self.q.nbytes)

    # -- training -----------------------------------------------------------------------------
    def train_episode(self, simulator: Simulator) -> float:
        """One episode of Q-learning (compiled whole in the static world); epsilon after it."""
        if isinstance(simulator, EnvView) and simulator.static:  # the kernel beside the world
            eps = simulator.q_learning_episode(self.rng, self.q, self.qbox, self._hp, self.epsilon)
        elif not isinstance(simulator, EnvView) and simulator.world.static:
            state = simulator.start_compiled_episode(simulator.episode_start(self.rng))
            uniforms = self.rng.random((simulator.config.uav.battery_steps, simulator.n_uavs, 3))
            _, eps = q_learning_episode(state, self.q, self.qbox, uniforms, self._hp, self.epsilon)
        else:
            eps = self._stepped_episode(simulator)
        if self.params["decay_per"] == "episode":
            eps = max(eps * self.params["decay"], self.params["epsilon_min"])
        self.epsilon = float(eps)
        return self.epsilon

    def _stepped_episode(self, sim: Simulator) -> float:
        """The episode through :meth:`Simulator.step` (a dynamic world); returns epsilon."""
        if isinstance(sim, EnvView):
            sim.start_episode_drawn(self.rng)
        else:
            sim.start_episode(sim.episode_start(self.rng))
        self.cover_areas(sim)
        n = sim.n_uavs
        states, actions = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        lr, gamma = self._hp[_LR], self._hp[_GAMMA]
        eps = self.epsilon
        while not sim.done:
            before = sim.positions.copy()
            choose_actions(self.q, self.qbox, before, self.rng.random((n, 3)), eps, states, actions)
            result = sim.step(actions)
            if self.cover_areas(sim):  # the table grew: the states' rows moved
                for k in range(n):
                    states[k] = state_index(self.qbox, k, before[k, 0], before[k, 1], before[k, 2])
            q_update(
                self.q,
                self.qbox,
                sim.positions,
                states,
                actions,
                result.rewards,
                result.terminated,
                lr,
                gamma,
            )
            if self._hp[_PER_STEP] != 0.0:
                eps = max(eps * self._hp[_DECAY], self._hp[_EPS_MIN])
        return eps

    # -- acting -------------------------------------------------------------------------------
    def act(self, observation: NDArray[np.float32], simulator: TaskView) -> NDArray[np.int64]:
        """The greedy joint action at the UAVs' nodes (``simulator``: the published TaskView)."""
        self.cover_areas(simulator)
        greedy_joint_action(
            self.q, self.qbox, simulator.positions, self._act_rng.random(simulator.n_uavs), self._act_buf
        )
        return self._act_buf.copy()

    # -- files --------------------------------------------------------------------------------
    def _arrays(self) -> dict[str, np.ndarray]:
        return {"q": self.q, "qbox": self.qbox}

    def save(self, path: str | Path) -> None:
        """The Q-tables and their layout, compressed (mostly zeros away from visited nodes)."""
        atomic_write_with(path, lambda fh: np.savez_compressed(fh, **self._arrays()))

    def load(self, path: str | Path) -> None:
        """Read :meth:`save`'s file (no pickles); a missing, corrupt or foreign file is one line."""
        self._load_tables(read_npz(path, "agent file"), path)

    def _load_tables(self, data: dict[str, np.ndarray], path: str | Path) -> None:
        q, qbox = data.get("q"), data.get("qbox")
        if q is None or qbox is None or q.shape[1:] != self.q.shape[1:] or not self._same_or_grown(q, qbox):
            raise FileError("agent file", path, "Q-tables of another deployment", f"shape {self.q.shape}")
        if not np.issubdtype(q.dtype, np.floating) or not np.isfinite(q).all():
            raise FileError("agent file", path, "Q-tables with NaN, infinity or no numbers", "finite floats")
        if q.shape == self.q.shape and np.array_equal(qbox, self.qbox):
            self.q[:] = q
        else:  # tables grown by a world that changed the areas
            self.q = np.array(q, dtype=self.q.dtype)
            self.qbox = np.array(qbox, dtype=np.int64)

    def _same_or_grown(self, q: np.ndarray, qbox: np.ndarray) -> bool:
        """Whether a saved layout is this one, or one grown from it (every box containing this one's)."""
        if q.shape == self.q.shape and np.array_equal(qbox, self.qbox):
            return True
        if qbox.shape != self.qbox.shape or not np.array_equal(qbox[:, _L], self.qbox[:, _L]):
            return False
        qbox = qbox.astype(np.int64)
        if (qbox[:, _SY] <= 0).any():
            return False
        box = table_boxes(qbox, q.shape[0])
        if (box[:, 2:] <= 0).any() or int(qbox[-1, _OFF] + box[-1, 2] * box[-1, 3] * qbox[-1, _L]) != q.shape[
            0
        ]:
            return False
        return covers(box, table_boxes(self.qbox, self.q.shape[0]))

    def checkpoint(self, path: str | Path) -> None:
        """Everything to resume exactly: tables, epsilon, counters, the RNG state."""
        extra = {
            "epsilon": np.array(self.epsilon),
            **{k: np.array(v) for k, v in self.counters().items()},
            "rng": np.array(json.dumps(self.rng.bit_generator.state)),
            "act_rng": np.array(json.dumps(self._act_rng.bit_generator.state)),
        }
        atomic_write_with(path, lambda fh: np.savez_compressed(fh, **self._arrays(), **extra))

    def restore(self, path: str | Path) -> None:
        """Read :meth:`checkpoint`'s file; every value is checked before the tables change."""
        data = read_npz(path, "checkpoint file")
        try:
            epsilon = data["epsilon"]
            if epsilon.shape != () or epsilon.dtype.kind != "f" or not 0.0 <= float(epsilon) <= 1.0:
                raise ValueError("epsilon")
            counters = {k: data[k] for k in self.counters() if k in data or k != "uav_steps"}
            checked = SimpleNamespace(simulator=self.simulator)
            Agent.restore_counters(checked, counters)  # type: ignore[arg-type]  # checked, nothing set
            rng, act_rng = data["rng"], data["act_rng"]
        except (KeyError, TypeError, ValueError) as exc:
            raise FileError(
                "checkpoint file",
                path,
                f"incomplete or damaged ({type(exc).__name__})",
                "a tabular checkpoint",
            ) from None
        set_rng_state(np.random.default_rng().bit_generator, rng, path, "checkpoint file", "rng")
        set_rng_state(np.random.default_rng().bit_generator, act_rng, path, "checkpoint file", "act_rng")
        self._load_tables(data, path)
        self.epsilon = float(epsilon)
        self.restore_counters(counters)
        set_rng_state(self.rng.bit_generator, rng, path, "checkpoint file", "rng")
        set_rng_state(self._act_rng.bit_generator, act_rng, path, "checkpoint file", "act_rng")
