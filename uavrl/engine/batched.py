"""The simulator with a batch axis: B deployments stepped in one call, every world, every backend.

A :class:`BatchedSimulator` holds B :class:`~uavrl.engine.simulator.Simulator` objects, its
copies: copies of one deployment (sharing one :class:`~uavrl.engine.fast.FastModel` and its power
table), different layouts, or copies that draw a new layout every episode
(:class:`~uavrl.tasks.layouts.LayoutPerEpisode`). Each copy keeps its own state, its own
generator and its own world (:mod:`uavrl.world.hook`: walking users, aftershocks, an energy
battery, ...), so copy b of a batch steps exactly as a lone simulator would, and B = 1 over a
lone simulator is that simulator, stepped through the same door (the faces do this for one
deployment). One :meth:`step` moves every copy:

- the copies on the fast backend are stepped by one compiled call, :func:`step_batch`: a numba
  ``prange`` over them around the per-deployment kernel
  :func:`uavrl.engine.fast.episode_step_at` (moves, collisions, network, reward, the episode
  rules of :mod:`uavrl.engine.episode`). It evaluates without power rows (the same served counts
  bit for bit), so the copies' rows are stale while the batch steps them:
  :meth:`BatchedSimulator.sync_rows` brings them back (the observations that read them call it);
- a dynamic world acts per copy, where a lone simulator's step calls it: its ``before_step``
  before the compiled call, its step price (``step_cost``, an energy battery) after it;
- the copies on another backend (the reference, the spatial one) are stepped one by one by
  :meth:`Simulator.step <uavrl.engine.simulator.Simulator.step>` in the same call.

Per-copy auto-reset (gymnasium's "same step" convention): when copy b's episode ends (terminated
or truncated) inside a batched step, the step returns, for b, the first observation of its next
episode; what the ended episode left (its last nodes, counts, returns, observation) is in the
``final_*`` fields and methods. A copy in a static world restarts inside the compiled call from
its next start (the fixed start, or the next draw of its generator, drawn ahead); every other
copy (a world that changes, a new layout per episode, a warm-start phase, or a final observation
that needs the deployment as it ended) restarts in Python after the call, by its own
:meth:`Simulator.reset <uavrl.engine.simulator.Simulator.reset>`, so its generator is drawn in
a lone simulator's order.

Different layouts are padded only at the faces: the kernel steps every copy with its own N and T;
actions, rewards and observations travel as (B, N_max, ...) arrays, and ``mask`` (B, N_max)
tells the real UAVs.

Threads: ``numba.set_num_threads`` sets how many cores share the batch, cut into one contiguous
share per thread; with one thread (or one compiled copy) a serial twin of the kernel runs on the
calling thread, so a small batch pays no parallel launch. Each copy gets a model record of its
own (views of the shared arrays, :func:`own_references`): the threads then never update one
reference count together (with one shared record, 2 threads ran the kernel at 1.1x and 1.4x one
thread in two idle runs of ``uavrl bench --batched``). The threading layer is
:mod:`uavrl.core.threads`' (numba's fork-safe ``tbb`` where it loads, else ``workqueue``, unless
``NUMBA_THREADING_LAYER`` says otherwise); workqueue is not thread-safe, so step batches from one
Python thread at a time where TBB is missing.

Numba caches these kernels on disk keyed on this file alone: a change in :mod:`uavrl.engine.fast`
that they inline is not seen, so after editing it delete ``uavrl/engine/__pycache__/batched.*.nb[ci]``
(or every ``*.nbi``/``*.nbc``) before timing.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numba.typed import List
from numpy.typing import NDArray

from uavrl.core import threads  # noqa: F401  (threads: the fork-safe layer)
from uavrl.core.config import Config
from uavrl.core.errors import ConfigError
from uavrl.engine import batch_world, difference, ego, episode
from uavrl.engine.ego_batches import ego_batch
from uavrl.engine.fast import FastBackend, episode_place_at, episode_step_at
from uavrl.engine.fast_model import FastModel, refresh_rows
from uavrl.engine.observation import FEATURES, check_mode, observe, rich_features
from uavrl.engine.packing import ListSetter, entry_point
from uavrl.engine.simulator import N_ACTIONS, EpisodeStats, Simulator
from uavrl.world.deployment import Deployment
from uavrl.world.scenario import Scenario

# Columns of the per-deployment outcome ``out`` (B, N_OUT) of step_batch: the step's r_sys and
# end flags, and the episode's totals after the step (before an auto-reset).
OUT_R_SYS = 0
OUT_TERMINATED = 1
OUT_TRUNCATED = 2
OUT_STEPS = 3
OUT_SYSTEM_RETURN = 4
OUT_COVERAGE = 5
OUT_BEST_COVERAGE = 6
OUT_BATTERY = 7
N_OUT = 8


@numba.njit(cache=True, nogil=True)
def step_one(k, models, rows, states, worlds, actions, bufs):
    """One joint step of kernel copy k (batch row ``rows[k]``) with its auto-reset (the arguments
    are :func:`step_batch`'s)."""
    starts, battery_steps, kernel_reset, scale, rewards, final_positions, final_returns = bufs[:7]
    final_counts, obs, out, now, active, m_total_now, world_mode, kept_ok, kept = bufs[7:]
    b = rows[k]
    if not active[b]:
        return
    model = models[k]
    pos, counts, fl = states[k]
    n = pos.shape[0]
    mode = world_mode[b]  # (a static copy never touches its world tuple)
    if mode != 0:  # the world changes before the UAVs move (uavrl.engine.batch_world)
        world_before(worlds[k], b, fl, n, m_total_now)
    keep = kept[k]
    fits = keep.shape[1] == model.targets_xy.shape[0]  # (a world that swapped its targets: not kept)
    if fits:
        r_sys = episode_step_at(model, pos, actions[b, :n], counts, fl, keep)
    else:
        r_sys = episode_step_at(model, pos, actions[b, :n], counts, fl)
    acc = fl[2 * n :]
    if mode & batch_world.ENERGY:  # the world's price of the step, after it
        episode.spend(acc, batch_world.step_cost(worlds[k], actions[b, :n], counts[0]))
    for i in range(n):
        rewards[b, i] = fl[i]
    write_out(b, r_sys, acc, out)
    if acc[episode.ACC_TERMINATED] != 0.0 or acc[episode.ACC_TRUNCATED] != 0.0:
        for i in range(n):
            final_returns[b, i] = fl[n + i]
            final_counts[b, 0, i] = counts[1, i]
            final_counts[b, 1, i] = counts[2, i]
            for j in range(3):
                final_positions[b, i, j] = pos[i, j]
        if kernel_reset[b]:
            for i in range(n):
                for j in range(3):
                    pos[i, j] = starts[b, i, j]
            episode.begin(acc, fl[n : 2 * n], battery_steps[b], 1.0)
            if fits:
                episode_place_at(model, pos, counts, fl, keep)
            else:
                episode_place_at(model, pos, counts, fl)
    kept_ok[b] = fits  # kept[k]: the per-target service of the state the step leaves
    for i in range(n):
        for j in range(3):
            obs[b, i, j] = pos[i, j] * scale[b, j]
    write_now(b, counts, acc, now)


@numba.njit(cache=True, nogil=True)
def world_before(world, b, fl, n, m_total_now):
    """Copy b's world change before its UAVs move; its M_total_n row where its targets walk."""
    batch_world.before_step(world, np.int64(fl[2 * n + episode.ACC_STEPS]))
    if world[0][batch_world.F_MODE] & batch_world.WALK:
        for i in range(n):
            m_total_now[b, i] = max(world[11][i], 1.0)


@numba.njit(cache=True, nogil=True)
def write_out(b, r_sys, acc, out):
    """Row b of ``out``: the step's r_sys, its end flags and the episode's totals after it."""
    out[b, OUT_R_SYS] = r_sys
    out[b, OUT_TERMINATED] = 1.0 if acc[episode.ACC_TERMINATED] != 0.0 else 0.0
    out[b, OUT_TRUNCATED] = 1.0 if acc[episode.ACC_TRUNCATED] != 0.0 else 0.0
    out[b, OUT_STEPS] = acc[episode.ACC_STEPS]
    out[b, OUT_SYSTEM_RETURN] = acc[episode.ACC_SYSTEM_RETURN]
    out[b, OUT_COVERAGE] = acc[episode.ACC_COVERAGE]
    out[b, OUT_BEST_COVERAGE] = acc[episode.ACC_BEST_COVERAGE]
    out[b, OUT_BATTERY] = acc[episode.ACC_BATTERY]


@numba.njit(cache=True, nogil=True)
def write_now(b, counts, acc, now):
    """Row b of ``now``: battery left, coverage, then M_n and the loads (N_max each) of the state."""
    n_max = (now.shape[1] - 2) // 2
    now[b, 0] = acc[episode.ACC_BATTERY]
    now[b, 1] = acc[episode.ACC_COVERAGE]
    for i in range(counts.shape[1]):
        now[b, 2 + i] = counts[1, i]
        now[b, 2 + n_max + i] = counts[2, i]


@numba.njit(cache=True, nogil=True)
def bad_actions(actions, n_uavs):
    """Whether a real UAV's action (row b's first ``n_uavs[b]``) lies outside 0..N_ACTIONS - 1."""
    for b in range(actions.shape[0]):
        for i in range(n_uavs[b]):
            if actions[b, i] < 0 or actions[b, i] >= N_ACTIONS:
                return True
    return False


@numba.njit(parallel=True, cache=True, nogil=True)
def step_batch(models, rows, states, worlds, actions, bufs, n_chunks):
    """One joint step of every kernel copy k, in parallel over k, with per-copy auto-reset.

    The actions are checked before (:func:`bad_actions`). ``models`` and ``states`` (typed lists,
    one entry per kernel copy): copy k's :class:`~uavrl.engine.fast.FastModel` record and the
    tuple (positions, ints, floats) of its fast backend's state (see
    :class:`uavrl.engine.fast.FastState`; its power rows are not kept, see
    :func:`uavrl.engine.fast.episode_step_at`); ``rows`` (K,): the batch row of copy k.
    ``actions`` (B, N_max) int64. ``bufs``, a tuple of (B, ...) arrays indexed by batch row:
    ``starts`` (B, N_max, 3) the next episode's start; ``battery_steps`` (B,) full batteries
    (one unit a step); ``kernel_reset`` (B,) bool: restart an ended episode here (a static
    world; otherwise the batch restarts it in Python); ``scale`` (B, 3): node -> position
    observation. Written: ``rewards`` (B, N_max) r_n of the step; ``final_positions``
    (B, N_max, 3), ``final_returns`` (B, N_max) and ``final_counts`` (B, 2, N_max: served,
    associated) of the rows whose episode ended; ``obs`` (B, N_max, 3) the position observation
    after the step (after the reset where one happened); ``out`` (B, N_OUT); ``now``
    (B, 2 + 2 N_max) battery, coverage, M_n and loads after it (see :func:`write_now`).
    ``active`` (B,) bool: rows to step (the others are left alone); ``m_total_now`` (B, N_max)
    max(M_total_n, 1) of the walking copies, written; ``world_mode`` (B,) int64: the compiled
    world's mode bits (0: the copy's world tuple is not read); ``kept_ok`` (B,) bool, set for each
    row stepped, and ``kept`` (typed list, entry k (2, T_k) int64): the per-target service of the
    state the step leaves copy k in (:func:`uavrl.engine.fast.evaluate_at`'s ``kept``: after the
    auto-reset, the new episode's first state), which the ``ego`` observations of that state read
    instead of evaluating it again. ``worlds`` (typed list): copy k's compiled
    world (:func:`uavrl.engine.batch_world.world_arrays`; mode 0: none).

    The copies are cut into ``n_chunks`` contiguous shares (numba's thread count: one parallel
    iteration per thread), so the scheduler hands out as few chunks as there are threads.
    """
    n_env = rows.shape[0]
    n_chunks = max(1, min(n_chunks, n_env))
    for c in numba.prange(n_chunks):
        lo, hi = c * n_env // n_chunks, (c + 1) * n_env // n_chunks
        step_range(lo, hi, models, rows, states, worlds, actions, bufs)


@numba.njit(cache=True, nogil=True)
def step_range(lo, hi, models, rows, states, worlds, actions, bufs):
    """Kernel copies lo..hi - 1 stepped one after the other on the calling thread.

    The parallel step calls it once per thread's share, not :func:`step_one` once per copy:
    a call takes references to its array arguments, and from two threads at once the atomic
    reference counts of the shared arrays contend for one cache line.
    """
    for k in range(lo, hi):
        step_one(k, models, rows, states, worlds, actions, bufs)


@numba.njit(cache=True, nogil=True)
def step_batch_serial(models, rows, states, worlds, actions, bufs, n_chunks):
    """:func:`step_batch` on the calling thread (B = 1 or one thread: no parallel launch to pay)."""
    step_range(0, rows.shape[0], models, rows, states, worlds, actions, bufs)


@dataclass(slots=True)
class BatchStep:
    """What one batched step returns (arrays owned by the caller).

    Attributes:
        rewards: (B, N_max) r_n of the step (0 for padding).
        system_rewards: (B,) r_sys.
        terminated: (B,) every discovered UE of copy b served.
        truncated: (B,) copy b's battery spent without success.
        episode_steps: (B,) steps of b's episode so far (of the episode that ended, where one did).
        episode_returns: (B,) its sum of r_sys.
        coverage: (B,) fraction of b's discovered UEs served after the step.
        best_coverage: (B,) the largest coverage of b's episode.
        final_positions: (B, N_max, 3) where b's episode ended, the UAVs' last nodes (valid where
            ``terminated | truncated``; with auto-reset the copies have restarted).
        final_uav_returns: (B, N_max) the ended episodes' per-UAV returns (same validity).
        final_served: (B, N_max) M_n at the ended episodes' last step (same validity).
        final_associated: (B, N_max) the UAVs' loads there (same validity).
        battery: (B,) battery left after the step, in the unit of the copy's battery (steps, or
            joules with an energy battery; of the episode that ended, where one did).
    """

    rewards: NDArray[np.float64]
    system_rewards: NDArray[np.float64]
    terminated: NDArray[np.bool_]
    truncated: NDArray[np.bool_]
    episode_steps: NDArray[np.int64]
    episode_returns: NDArray[np.float64]
    coverage: NDArray[np.float64]
    best_coverage: NDArray[np.float64]
    final_positions: NDArray[np.int64]
    final_uav_returns: NDArray[np.float64]
    final_served: NDArray[np.int64]
    final_associated: NDArray[np.int64]
    battery: NDArray[np.float64]

    @property
    def done(self) -> NDArray[np.bool_]:
        """(B,) copy b's episode ended at this step."""
        return self.terminated | self.truncated


StartPhase = Callable[[Simulator], None]
"""A warm start: plays the first part of every episode on a copy, after its reset."""


MAX_ENVS = 65_536
"""The most copies one batch is built with (each copy holds its own world and buffers)."""


def check_n_envs(n_envs: Any, field: str = "n_envs") -> int:
    """``n_envs`` as an int in [1, :data:`MAX_ENVS`]; a ConfigError naming ``field`` for a bool,
    a non-integral or non-finite number, text, or a count outside the range (checked before any
    copy is built, so a huge count is refused instead of filling the memory)."""
    allowed = f"an integer from 1 to {MAX_ENVS}"
    if isinstance(n_envs, bool) or not isinstance(n_envs, (int, np.integer, float, np.floating)):
        raise ConfigError(field, n_envs, allowed)
    if isinstance(n_envs, (float, np.floating)) and not (
        math.isfinite(n_envs) and float(n_envs).is_integer()
    ):
        raise ConfigError(field, n_envs, allowed)
    if not 1 <= int(n_envs) <= MAX_ENVS:
        raise ConfigError(field, n_envs, allowed)
    return int(n_envs)


class BatchedSimulator:
    """B deployments stepped in one call (see the module docstring).

    Args:
        simulators: the B copies (any backend, any world); they belong to the batch from now on
            (step them through it, not one by one).
        auto_reset: restart a copy whose episode ended within the same step (otherwise
            :meth:`reset` restarts all of them).
        final_modes: the observation modes :meth:`final_observations` is asked for; ``local``
            (which needs the deployment as the episode ended) makes every copy restart in Python.
        rate_loss: keep each ended episode's :meth:`Simulator.tbs_rate_loss` at its last step
            (:meth:`final_rate_loss`).
        start: a warm start played on a copy after each of its resets (its actions are the
            batch's, not the caller's); should it end the episode, the next step reports the end
            with zero rewards and ignores that copy's actions.

    Build with :meth:`copies` (one deployment, B copies sharing its model), :meth:`layouts`
    (one deployment per scenario seed), :meth:`for_training` (what an agent of a simulator trains
    on: copies of its deployment, or the layouts of its pool) or :meth:`of` (B = 1: one
    simulator).
    """

    def __init__(
        self,
        simulators: Sequence[Simulator],
        auto_reset: bool = True,
        final_modes: Sequence[str] = ("position", "rich"),
        rate_loss: bool = False,
        start: StartPhase | None = None,
    ) -> None:
        if len(simulators) == 0:
            raise ConfigError("n_envs", 0, "at least 1")
        if start is not None and not callable(start):
            raise ConfigError("start", type(start).__name__, "None or a function of the simulator")
        self.simulators = list(simulators)
        self.auto_reset = bool(auto_reset)
        self.final_modes = tuple(check_mode(m) for m in final_modes)
        self.rate_loss = bool(rate_loss)
        self.start = start
        b_count = len(simulators)
        self.n_uavs_each = np.array([s.n_uavs for s in simulators], dtype=np.int64)
        self.n_uavs = int(self.n_uavs_each.max())
        self.mask = np.arange(self.n_uavs)[None, :] < self.n_uavs_each[:, None]
        self._distinct_models = len({id(getattr(s.backend, "model", s)) for s in simulators})
        compiled = [type(s.backend) is FastBackend for s in simulators]
        rows = [b for b in range(b_count) if compiled[b]]
        self._kernel_rows = np.array(rows, dtype=np.int64)
        self._k_of = {b: k for k, b in enumerate(rows)}
        self._python_rows = [b for b in range(b_count) if not compiled[b]]
        # the world of a compiled copy: stepped in the kernel where it can be (walking targets, an
        # energy battery: uavrl.engine.batch_world), else by its Python hooks around the kernel
        self._world_mode = np.array(
            [batch_world.compiled_mode(s) if compiled[b] else 0 for b, s in enumerate(simulators)],
            dtype=np.int64,
        )
        self._walking = [b for b in rows if self._world_mode[b] & batch_world.WALK]
        self._hooked = [b for b in rows if not simulators[b].world.static and self._world_mode[b] == 0]
        self._eventful = np.array(
            [b for b in rows if self._world_mode[b] & batch_world.EVENTS], dtype=np.int64
        )
        self._eventful_k = np.array([self._k_of[b] for b in self._eventful], dtype=np.int64)
        self._next_event = np.full(b_count, np.inf)  # when each copy's next world event is (s)
        self._step_s = np.array([getattr(s.world, "step_s", 1.0) for s in simulators])
        self._flags = np.zeros((len(rows), batch_world.N_FLAGS), dtype=np.int64)  # world flags, row k
        self._priced = [b for b in self._hooked if simulators[b].world.prices_steps]
        needs_python = start is not None or self.rate_loss or not set(self.final_modes) <= set(FINAL_MODES)
        self._kernel_reset = np.array(
            [
                compiled[b] and self.auto_reset and not needs_python and restarts_in_kernel(s)
                for b, s in enumerate(simulators)
            ],
            dtype=np.bool_,
        )
        self._python_end = ~self._kernel_reset  # these copies' ends are read before any restart
        # a snapshot keeps these copies as their episode's start (the generator's state, or the
        # seed, before their reset) and the actions since, and a restore replays them
        self._replay_rows = np.flatnonzero(self._python_end)
        self._episode_seed = np.full(b_count, -1, dtype=np.int64)
        self._episode_rng: list[dict | None] = [None] * b_count
        self._logged = np.zeros(b_count, dtype=np.int64)  # actions logged since the episode began
        self._log = np.zeros((b_count, 16, self.n_uavs_each.max()), dtype=np.int8)
        n = self.n_uavs
        self._starts = np.zeros((b_count, n, 3), dtype=np.int64)
        self._battery = np.zeros(b_count)
        self._capacity = np.ones(b_count)
        self._scale = np.zeros((b_count, 3))
        self._rewards = np.zeros((b_count, n))
        self._final_positions = np.zeros((b_count, n, 3), dtype=np.int64)
        self._final_returns = np.zeros((b_count, n))
        self._final_counts = np.zeros((b_count, 2, n), dtype=np.int64)
        self._final_m_total = np.ones((b_count, n))
        self._final_capacity = np.ones(b_count)
        self._final_obs = {m: np.zeros((b_count, n, FEATURES[m]), dtype=np.float32) for m in self.final_modes}
        self._final_stats: list[EpisodeStats | None] = [None] * b_count
        self._final_loss: list[dict[str, float] | None] = [None] * b_count
        self._obs = np.zeros((b_count, n, 3), dtype=np.float32)
        self._out = np.zeros((b_count, N_OUT))
        self._now = np.zeros((b_count, 2 + 2 * n))
        self._m_total = np.ones((b_count, n))
        self._active = np.ones(b_count, dtype=np.bool_)  # False: the warm start ended the episode
        self._stale = np.zeros(b_count, dtype=np.bool_)  # power rows behind the UAVs
        self._any_random = bool(
            any(s.config.uav.start_mode != "fixed" for b, s in enumerate(simulators) if self._kernel_reset[b])
        )
        self._started = False
        self._ended = np.zeros(b_count, dtype=np.bool_)
        # the layouts the copies' episodes were played on (a copy of one fixed layout of a pool
        # is told its layout by for_training; a pool's copy reports the one it drew)
        self.copy_layouts = [int(getattr(s, "layout", -1)) for s in simulators]
        self.layouts_played: set[int] = set()
        self.layout_mode = "one" if all(s.one_layout for s in simulators) else "per_episode"
        self._ego_args: tuple | None = None  # the ego observation's per-copy inputs, built when asked
        self._ego_dirty = np.zeros(b_count, dtype=np.bool_)
        # the per-target service (serving UAV, SINR passed) of each compiled copy's state as the
        # kernel's evaluation left it, and whether that is still the copy's state (row b): set by
        # the kernel, cleared by whatever changes a copy outside it (a restart, a restored
        # snapshot, a world change); the ego observations evaluate only the copies without it
        self._kept_ok = np.zeros(b_count, dtype=np.bool_)
        self._kept = List()
        # one model record per compiled copy, its arrays views of the (possibly shared) model: the
        # kernel takes a new reference to every array of copy k's model, and on a shared record the
        # threads' atomic reference counts contend for one cache line (uavrl bench --batched times
        # the shared record beside this in one run)
        self._models = List()
        self._states = List()
        self._worlds = List()
        self._world_py: list[tuple] = []  # the same tuples, read from Python without boxing
        self._world_setter: ListSetter | None = None  # their entries replaced without typing them
        self._model_setter: ListSetter | None = None
        self._model_src: list[Any] = []
        for b in rows:
            self._models.append(own_references(simulators[b].backend.model))
            st = simulators[b].backend.state
            self._states.append((st.positions, st.ints, st.floats))
            self._kept.append(kept_buffer(simulators[b].backend.model))
            self._model_src.append(simulators[b].backend.model)
            self._world_py.append(self._world_of(b))
            self._worlds.append(self._world_py[-1])
        for b in range(b_count):
            self._read_copy(b)
        # what the kernel reads and writes besides the states, in step_one's order (one argument)
        self._bufs = (
            self._starts,
            self._battery,
            self._kernel_reset,
            self._scale,
            self._rewards,
            self._final_positions,
            self._final_returns,
            self._final_counts,
            self._obs,
            self._out,
            self._now,
            self._active,
            self._m_total,
            self._world_mode,
            self._kept_ok,
            self._kept,
        )
        self._step_parallel = self._step_serial = None
        if rows:
            example = self._kernel_args(np.zeros((b_count, n), np.int64))
            self._step_parallel = entry_point(step_batch, *example)
            self._step_serial = entry_point(step_batch_serial, *example)

    def _kernel_args(self, actions: NDArray[np.int64]) -> tuple:
        return (
            self._models,
            self._kernel_rows,
            self._states,
            self._worlds,
            actions,
            self._bufs,
            numba.get_num_threads(),
        )

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def of(cls, simulator: Simulator, **kwargs: Any) -> BatchedSimulator:
        """B = 1: the batch whose one copy is ``simulator`` itself (``kwargs``: the constructor's)."""
        return cls([simulator], **kwargs)

    @classmethod
    def copies(
        cls,
        n_envs: int,
        config: Config | None = None,
        scenario_seed: int = 0,
        scenario: Scenario | None = None,
        deployment: Deployment | None = None,
        auto_reset: bool = True,
        backend: str = "fast",
        **kwargs: Any,
    ) -> BatchedSimulator:
        """``n_envs`` copies of one deployment (on the fast backend one model, its power table
        included, is shared by all); each copy has the world the config asks for, its own."""
        n_envs = check_n_envs(n_envs)
        first = Simulator(
            config, scenario_seed, scenario, backend=backend, record_trajectory=False, deployment=deployment
        )
        sims = [first] + [first.copy() for _ in range(int(n_envs) - 1)]
        return cls(sims, auto_reset=auto_reset, **kwargs)

    @classmethod
    def for_training(
        cls,
        simulator: Simulator,
        n_envs: int,
        auto_reset: bool = True,
        field: str = "n_envs",
        layout_per_episode: bool = False,
        **kwargs: Any,
    ) -> BatchedSimulator:
        """``n_envs`` copies to train an agent of ``simulator`` on, stepped together.

        A simulator of one deployment gives ``n_envs`` copies of it (:meth:`Simulator.copy`), each
        with its own world. A simulator over a pool of layouts
        (:class:`~uavrl.tasks.layouts.LayoutPerEpisode`, the ``per-episode`` tasks) gives, with
        ``layout_per_episode``, ``n_envs`` copies of it that each draw a new layout from the pool
        at every reset, as the lone simulator does; without it, copy b keeps the pool's layout
        b mod P from episode to episode, so that every layout is trained on alike, when ``n_envs``
        is at least the pool's size P; a pool larger than ``n_envs`` gives the per-episode copies
        (a copy cannot keep one layout; :func:`training_batches` says which, and what each
        batch played). Copies of one layout share its model. ``field``: the
        name the errors give ``n_envs`` (an agent's parameter, say).
        """
        n_envs = check_n_envs(n_envs, field)
        pool = getattr(simulator, "layouts", None)
        if pool is None or layout_per_episode:
            sims = [simulator.copy() for _ in range(n_envs)]
            return _registered(simulator, cls(sims, auto_reset=auto_reset, **kwargs))
        if n_envs < len(pool):  # each copy cannot keep one layout: each draws one per episode
            return cls.for_training(simulator, n_envs, auto_reset, field, True, **kwargs)
        firsts: dict[int, Simulator] = {}
        for layout in pool:
            if layout in firsts:
                continue
            dep = simulator.deployment_of(layout)
            n_first = firsts[pool[0]].n_uavs if firsts else dep.n_uavs
            if dep.n_uavs != n_first:  # as the lone simulator refuses it
                raise ConfigError(
                    "layouts",
                    layout,
                    f"a layout with {n_first} UAVs like the pool's first (it has {dep.n_uavs})",
                )
            backend = simulator.backend.name
            firsts[layout] = Simulator(deployment=dep, backend=backend, record_trajectory=False)
        sims, placed = [], set()
        for b in range(n_envs):  # each layout's first simulator once, then copies sharing its model
            layout = pool[b % len(pool)]
            sims.append(firsts[layout].copy() if layout in placed else firsts[layout])
            placed.add(layout)
        batch = cls(sims, auto_reset=auto_reset, **kwargs)
        batch.copy_layouts = [int(pool[b % len(pool)]) for b in range(n_envs)]
        batch.layout_mode = "fixed"
        return _registered(simulator, batch)

    @classmethod
    def layouts(
        cls,
        scenario_seeds: Sequence[int],
        config: Config | None = None,
        auto_reset: bool = True,
        backend: str = "fast",
        **kwargs: Any,
    ) -> BatchedSimulator:
        """One deployment per UE seed of ``config`` (different layouts, padded to the largest N)."""
        if len(scenario_seeds) == 0:
            raise ConfigError("scenario_seeds", list(scenario_seeds), "at least one seed")
        sims = [Simulator(config, int(s), backend=backend, record_trajectory=False) for s in scenario_seeds]
        return cls(sims, auto_reset=auto_reset, **kwargs)

    # -- properties ---------------------------------------------------------------------------
    @property
    def n_envs(self) -> int:
        """B, the number of copies."""
        return len(self.simulators)

    @property
    def shares_model(self) -> bool:
        """Whether every copy shares one model (copies of one deployment on the fast backend)."""
        return self._distinct_models == 1

    # -- the copies' arrays -------------------------------------------------------------------
    def _read_copy(self, b: int) -> None:
        """Copy b's kernel inputs and buffer rows from its simulator (after a reset, a new layout
        or a world change: its model, state arrays, grid, battery and M_total_n may be new)."""
        sim = self.simulators[b]
        n = sim.n_uavs
        k = self._k_of.get(b)
        if k is not None:
            self._set_world(k, self._world_of(b))
            self._refresh_model(b)
            st = sim.backend.state
            self._states[k] = (st.positions, st.ints, st.floats)
        self._kept_ok[b] = False
        self._scale[b] = np.asarray(sim.grid.unit_scale, dtype=np.float64)
        self._capacity[b] = sim.battery_capacity
        self._battery[b] = sim.battery_capacity
        self._m_total[b, :n] = np.maximum(sim.m_total, 1.0)
        self._ego_dirty[b] = True
        self._write_row(b, float("nan"))

    def _set_world(self, k: int, world: tuple) -> None:
        if self._world_setter is None:
            self._world_setter = ListSetter(self._worlds, world)
        self._world_setter(k, world)
        self._world_py[k] = world

    def _world_of(self, b: int) -> tuple:
        """Copy b's compiled world, its flags a row of the batch's (read without a Python loop)."""
        sim = self.simulators[b]
        mode = int(self._world_mode[b])
        world = batch_world.world_arrays(sim, mode) if mode else batch_world.static_arrays(sim)
        k = self._k_of[b]
        self._flags[k] = world[0]
        if mode & batch_world.EVENTS:
            self._next_event[b] = batch_world.next_event_s(sim)
        return (self._flags[k], *world[1:])

    def sync_worlds(self) -> None:
        """Bring every walking copy's Python deployment (and its world's clock) up to date with
        what the compiled step changed: its targets' positions, owners and M_total_n. What reads
        ``simulators[b].deployment`` needs this first; the observations call it."""
        for b in self._walking:
            self._sync_world(b)

    def _sync_world(self, b: int) -> None:
        sim = self.simulators[b]
        world = self._world_py[self._k_of[b]]
        if world[2].shape[0]:
            model = sim.backend.model
            dep = batch_world.deployment_now(sim, model.targets_xy, model.target_owner, model.m_total)
            sim.deployment, sim.scenario = dep, dep.scenario
        sim.world.steps = int(world[0][batch_world.F_STEPS])
        sim.world.time_s = sim.world.steps * sim.world.step_s
        sim.world_changed_step = int(world[0][batch_world.F_CHANGED])

    def _python_change(self, b: int, actions: NDArray[np.int64]) -> None:
        """This step's change of compiled copy b by its world's Python hook (an event is due)."""
        sim = self.simulators[b]
        self._sync_world(b)  # the hook reads the deployment and the clock as the kernel left them
        sim.backend.forget_moved()  # its cached TBS columns predate the compiled walk
        sim.apply_world_change(sim.world.before_step(sim, actions))
        if self._world_mode[b] & batch_world.WALK:
            sim.backend.own_targets()
        k = self._k_of[b]
        world = self._world_of(b)  # the hook may have replaced the walkers' arrays
        world[0][batch_world.F_SKIP] = 1  # the kernel takes this step's change as made
        self._set_world(k, world)
        self._refresh_model(b)
        self._m_total[b, : sim.n_uavs] = np.maximum(sim.m_total, 1.0)

    def _refresh_model(self, b: int) -> None:
        """Copy b's model record again if its backend's model changed (a world change)."""
        k = self._k_of[b]
        model = self.simulators[b].backend.model
        if model is not self._model_src[k]:
            record = own_references(model)
            if self._model_setter is None:
                self._model_setter = ListSetter(self._models, record)
            self._model_setter(k, record)
            self._model_src[k] = model
            self._m_total[b, : self.n_uavs_each[b]] = np.maximum(self.simulators[b].m_total, 1.0)
            self._ego_dirty[b] = True
            if self._kept[k].shape[1] != model.targets_xy.shape[0]:  # another layout's targets
                self._kept[k] = kept_buffer(model)
        self._kept_ok[b] = False

    def _write_row(self, b: int, r_sys: float) -> None:
        """Row b of the outcome buffers from copy b's simulator (what the kernel writes for its copies)."""
        sim = self.simulators[b]
        n = sim.n_uavs
        acc = sim.backend.accumulator
        out = self._out[b]
        out[OUT_R_SYS] = r_sys
        out[OUT_TERMINATED] = 1.0 if acc[episode.ACC_TERMINATED] != 0.0 else 0.0
        out[OUT_TRUNCATED] = 1.0 if acc[episode.ACC_TRUNCATED] != 0.0 else 0.0
        out[OUT_STEPS] = acc[episode.ACC_STEPS]
        out[OUT_SYSTEM_RETURN] = acc[episode.ACC_SYSTEM_RETURN]
        out[OUT_COVERAGE] = acc[episode.ACC_COVERAGE]
        out[OUT_BEST_COVERAGE] = acc[episode.ACC_BEST_COVERAGE]
        out[OUT_BATTERY] = acc[episode.ACC_BATTERY]
        self._obs[b, :n] = sim.positions * self._scale[b]
        now = self._now[b]
        now[0] = acc[episode.ACC_BATTERY]
        now[1] = acc[episode.ACC_COVERAGE]
        now[2 : 2 + n] = sim.served
        now[2 + self.n_uavs : 2 + self.n_uavs + n] = sim.associated

    # -- episode ------------------------------------------------------------------------------
    def sync_rows(self) -> None:
        """Bring every copy's power rows up to date with its UAVs.

        The compiled step evaluates without them (:func:`uavrl.engine.fast.evaluate_at`), so they
        are stale after it; what reads them (the ``rich`` observations' per-target service, a
        simulator's SINR diagnostics, the greedy baseline) needs this first. Served counts,
        positions, rewards and the episode's totals are always current.
        """
        for b in np.flatnonzero(self._stale):
            self._sync_row(int(b))

    def _sync_row(self, b: int) -> None:
        if self._stale[b]:
            s = self.simulators[b].backend.state
            refresh_rows(s.model, s.positions, s.power, s.dist2)
            self._stale[b] = False

    def reset(self, seed: int | None = None) -> NDArray[np.float32]:
        """Start every copy's episode; ``seed`` seeds copy b's generator with seed + b.

        Returns the (B, N_max, 3) position observations (see :mod:`uavrl.engine.observation`).
        """
        for b in range(self.n_envs):
            self._restart(b, None if seed is None else int(seed) + b)
        self._started = True
        self._ended[:] = False
        return self._obs.copy()

    def _restart(self, b: int, seed: int | None = None) -> None:
        """Copy b's next episode, begun as a lone simulator begins it (its reset, the warm start)."""
        sim = self.simulators[b]
        if self._python_end[b]:  # where a snapshot's replay starts this episode from
            self._episode_seed[b] = -1 if seed is None else int(seed)
            self._episode_rng[b] = sim.rng.bit_generator.state
            self._logged[b] = 0
        if self._world_mode[b] and self._started:
            self._sync_world(b)  # so that the world's reset sees (and undoes) what it changed
            sim.backend.forget_moved()
        sim.reset(seed=seed)
        played = int(getattr(sim, "layout", -1))
        if played >= 0 or self.copy_layouts[b] >= 0:
            self.copy_layouts[b] = played if played >= 0 else self.copy_layouts[b]
            self.layouts_played.add(self.copy_layouts[b])
        if self._world_mode[b] & batch_world.WALK:
            sim.backend.own_targets()  # walked in place: no copy of this layout may share them
        if self.start is not None:
            self.start(sim)
        self._active[b] = not sim.done
        self._stale[b] = False  # a reset (and a simulator's own step) refreshes the rows
        self._read_copy(b)
        if self._kernel_reset[b]:
            self._draw_next_start(b)

    def _draw_next_start(self, b: int) -> None:
        sim = self.simulators[b]
        self._starts[b, : sim.n_uavs] = sim.episode_start(sim.rng)

    def check_actions(self, actions: NDArray) -> NDArray[np.int64]:
        """``actions`` as a (B, N_max) int64 array; ConfigError if a real UAV's action is not 0..6."""
        a = self._as_actions(actions)
        if bad_actions(a, self.n_uavs_each):
            self._refuse(a)
        return a

    def _as_actions(self, actions: NDArray) -> NDArray[np.int64]:
        a = np.asarray(actions)
        if a.shape != self._obs.shape[:2] or a.dtype.kind not in "iu":
            shape = (self.n_envs, self.n_uavs)
            raise ConfigError("actions", f"shape {a.shape} dtype {a.dtype}", f"integers of shape {shape}")
        return a if a.dtype == np.int64 and a.flags.c_contiguous else np.ascontiguousarray(a, dtype=np.int64)

    def _refuse(self, a: NDArray[np.int64]) -> None:
        real = a[self.mask]
        bad = real[(real < 0) | (real >= N_ACTIONS)]
        raise ConfigError("actions", bad[:5].tolist(), f"integers in 0..{N_ACTIONS - 1}")

    def step(self, actions: NDArray) -> BatchStep:
        """One joint step of every copy; (B, N_max) actions (padding is ignored).

        The actions are checked before anything moves or any world changes. The compiled copies
        are stepped by one call: on the calling thread when there is one of them or numba has one
        thread, else over numba's threads.
        """
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a = self._as_actions(actions)
        if not self.auto_reset and self._ended.any():
            raise RuntimeError("an episode has ended: call reset() (or build with auto_reset=True)")
        if bad_actions(a, self.n_uavs_each):
            self._refuse(a)
        if len(self._replay_rows):
            self._log_actions(a)
        sims = self.simulators
        if len(self._eventful):  # a compiled world's events: its Python hook, at their steps
            ev = self._eventful
            steps = self._flags[self._eventful_k, batch_world.F_STEPS]
            due = batch_world.events_due(self._next_event[ev], steps, self._step_s[ev]) & self._active[ev]
            for b in ev[due]:
                self._python_change(int(b), a[b, : sims[b].n_uavs])
        for b in self._hooked:  # the world changes before the UAVs move, as in Simulator.step
            if self._active[b]:
                sim = sims[b]
                sim.apply_world_change(sim.world.before_step(sim, a[b, : sim.n_uavs]))
                self._refresh_model(b)
        if self._step_parallel is not None:
            serial = len(self._kernel_rows) == 1 or numba.get_num_threads() == 1
            (self._step_serial if serial else self._step_parallel)(*self._kernel_args(a))
            self._stale[self._kernel_rows] |= self._active[self._kernel_rows]
        for b in self._priced:  # the world's price of the step, as Simulator.step charges it
            if self._active[b]:
                sim = sims[b]
                sim.backend.charge(sim.world.step_cost(sim))
                self._write_row(b, self._out[b, OUT_R_SYS])
        for b in self._python_rows:
            if self._active[b]:
                sim = sims[b]
                res = sims[b].step(a[b, : sim.n_uavs])
                self._rewards[b, : sim.n_uavs] = res.rewards
                self._write_row(b, res.system_reward)
                self._m_total[b, : sim.n_uavs] = np.maximum(sim.m_total, 1.0)
        for b in np.flatnonzero(~self._active):  # the warm start ended it: report the end, no step
            self._rewards[b] = 0.0
            self._write_row(int(b), 0.0)
        out = self._out.T.copy()  # one copy; the per-copy columns are rows of it
        terminated = out[OUT_TERMINATED] != 0.0
        truncated = out[OUT_TRUNCATED] != 0.0
        done = terminated | truncated
        self._ended = done
        for b in np.flatnonzero(done & self._python_end):
            self._end(int(b))
        if self._any_random:
            for b in np.flatnonzero(done & self._kernel_reset):
                if sims[b].config.uav.start_mode != "fixed":
                    self._draw_next_start(int(b))
        counts = self._final_counts.copy()
        return BatchStep(
            rewards=self._rewards.copy(),
            system_rewards=out[OUT_R_SYS],
            terminated=terminated,
            truncated=truncated,
            episode_steps=out[OUT_STEPS].astype(np.int64),
            episode_returns=out[OUT_SYSTEM_RETURN],
            coverage=out[OUT_COVERAGE],
            best_coverage=out[OUT_BEST_COVERAGE],
            final_positions=self._final_positions.copy(),
            final_uav_returns=self._final_returns.copy(),
            final_served=counts[:, 0],
            final_associated=counts[:, 1],
            battery=out[OUT_BATTERY],
        )

    def _log_actions(self, a: NDArray[np.int64]) -> None:
        """The step's actions of the copies a snapshot replays, after their episode's others."""
        rows = self._replay_rows[self._active[self._replay_rows]]
        at = self._logged[rows]
        if len(at) and at.max() >= self._log.shape[1]:
            self._grow_log(int(at.max()) + 1)
        self._log[rows, at] = a[rows, : self._log.shape[2]]
        self._logged[rows] = at + 1

    def _grow_log(self, steps: int) -> None:
        grown = np.zeros((self.n_envs, max(steps, 2 * self._log.shape[1]), self._log.shape[2]), np.int8)
        grown[:, : self._log.shape[1]] = self._log
        self._log = grown

    def _end(self, b: int) -> None:
        """Keep what copy b's ended episode left (read from its simulator), then restart it."""
        sim = self.simulators[b]
        n = sim.n_uavs
        if self._world_mode[b]:
            self._sync_world(b)
        self._final_positions[b, :n] = sim.positions
        self._final_returns[b, :n] = sim.backend.uav_returns
        self._final_counts[b, 0, :n] = sim.served
        self._final_counts[b, 1, :n] = sim.associated
        self._final_m_total[b, :n] = np.maximum(sim.m_total, 1.0)
        self._final_capacity[b] = self._capacity[b]
        for mode, buf in self._final_obs.items():
            if mode == "local" and b in self._k_of:
                self._sync_row(b)  # the map reads the per-target service
            buf[b, :n] = observe(sim, mode)
        self._final_stats[b] = sim.stats
        self._final_loss[b] = sim.tbs_rate_loss() if self.rate_loss else None
        if self.auto_reset:
            self._restart(b)

    # -- snapshots ----------------------------------------------------------------------------
    def tbs_rate_loss(self, b: int, positions: NDArray[np.int64]) -> dict[str, float]:
        """Copy ``b``'s TBS rate loss (:meth:`Simulator.tbs_rate_loss`) with its UAVs at
        ``positions`` (its own UAVs' rows: those past ``n_uavs_each[b]`` are padding)."""
        n = int(self.n_uavs_each[b])
        return self.simulators[b].backend.tbs_rate_loss(np.asarray(positions, dtype=np.int64)[:n])

    def snapshot(self) -> tuple[dict[str, NDArray], list[dict]]:
        """Everything a restart mid-episode needs: (arrays, generator states), for every world.

        A copy that restarts in the compiled call (a static world, one layout) is kept as its
        state: its nodes, counts and episode accumulators (``pos_b``, ``ints_b``, ``floats_b``),
        its next start (``starts``) and the generator that draws the ones after
        (``rng_states[b]``). Any other copy (walking users, aftershocks, an energy battery, a
        layout per episode, another backend) is kept as its episode so far: the generator's state
        before its reset (``rng_states[b]``, or the reset's seed in ``seed``) and the actions since
        (``actions_b``), which :meth:`restore_snapshot` replays on a lone copy, so it goes on
        bit for bit as if never interrupted (a warm start must then be a function of the
        simulator alone). Both with the batch's outcome buffers. The arrays are numbers only
        and the states JSON-able dicts (numpy's ``bit_generator.state``).
        """
        if not self._started:
            raise RuntimeError("call reset() before snapshot()")
        arrays: dict[str, NDArray] = {
            "starts": self._starts.copy(),
            "obs": self._obs.copy(),
            "out": self._out.copy(),
            "now": self._now.copy(),
            "ended": self._ended.copy(),
            "replay": self._python_end.copy(),
            "seed": self._episode_seed.copy(),
        }
        states: list[dict] = []
        for b, sim in enumerate(self.simulators):
            if self._python_end[b]:
                n = int(self.n_uavs_each[b])
                arrays[f"actions_{b}"] = self._log[b, : self._logged[b], :n].astype(np.int64)
                state = self._episode_rng[b]
                assert state is not None
                states.append(state)
                continue
            st = sim.backend.state
            arrays[f"pos_{b}"] = st.positions.copy()
            arrays[f"ints_{b}"] = st.ints.copy()
            arrays[f"floats_{b}"] = st.floats.copy()
            states.append(sim.rng.bit_generator.state)
        return arrays, states

    def restore_snapshot(self, arrays: dict[str, NDArray], rng_states: list[dict]) -> None:
        """Continue from what :meth:`snapshot` returned (of a batch of the same deployments and
        worlds): the kept copies' states put back, the others' episodes replayed."""
        replay = np.asarray(arrays.get("replay", np.zeros(len(rng_states), dtype=bool)), dtype=bool)
        if (
            len(rng_states) != self.n_envs
            or arrays["starts"].shape != self._starts.shape
            or not np.array_equal(replay, self._python_end)
        ):
            raise ConfigError(
                "snapshot",
                f"{len(rng_states)} deployments ({int(replay.sum())} replayed)",
                f"{self.n_envs} (this batch's, {len(self._replay_rows)} of them replayed)",
            )
        self.reset(seed=0)  # every simulator started, then every copy put back
        for b, sim in enumerate(self.simulators):
            if self._python_end[b]:
                self._replay(b, np.asarray(arrays[f"actions_{b}"]), rng_states[b], int(arrays["seed"][b]))
                continue
            st = sim.backend.state
            for key, target in (("pos", st.positions), ("ints", st.ints), ("floats", st.floats)):
                value = np.asarray(arrays[f"{key}_{b}"])
                if value.shape != target.shape:
                    raise ConfigError(
                        "snapshot", f"{key}_{b} of shape {value.shape}", f"shape {target.shape}"
                    )
                target[...] = value
            sim.rng.bit_generator.state = rng_states[b]
        for name in ("starts", "obs", "out", "now", "ended"):
            if name in arrays:  # ("ended": not in the snapshots of static batches before it)
                getattr(self, f"_{name}")[...] = np.asarray(arrays[name])
        self._stale[self._kernel_reset] = True  # their rows predate the states put back
        self._kept_ok[:] = False  # so does what the kernel kept of them

    def _replay(self, b: int, actions: NDArray, rng_state: dict, seed: int) -> None:
        """Copy b's episode again: its reset from ``rng_state`` (or ``seed``), then ``actions``
        stepped on the copy alone (the batch steps a copy as its lone simulator does)."""
        sim = self.simulators[b]
        n = int(self.n_uavs_each[b])
        if actions.ndim != 2 or actions.shape[1] != n or actions.dtype.kind not in "iu":
            got = f"actions_{b} of shape {actions.shape}"
            raise ConfigError("snapshot", got, f"integers of shape (T, {n})")
        sim.rng.bit_generator.state = rng_state
        self._restart(b, None if seed < 0 else seed)
        for a in actions.astype(np.int64):
            if not self._active[b]:
                break
            sim.step(a)
        if self._world_mode[b]:
            sim.backend.forget_moved()
        if self._world_mode[b] & batch_world.WALK:
            sim.backend.own_targets()  # the compiled walk changes them in place
        self._read_copy(b)
        if len(actions) > self._log.shape[1]:
            self._grow_log(len(actions))
        self._log[b, : len(actions), :n] = actions
        self._logged[b] = len(actions)

    # -- observations -------------------------------------------------------------------------
    def observations(self, mode: str = "position") -> NDArray[np.float32]:
        """(B, N_max, F) observations now (zeros for padding); ``position`` comes from the kernel."""
        if check_mode(mode) == "position":
            return self._obs.copy()
        if mode in ("ego", "ego_fine"):  # compiled over the batch from the UAVs' nodes (no power rows)
            return self._ego_observations(mode)
        self.sync_rows()
        self.sync_worlds()
        obs = np.zeros((self.n_envs, self.n_uavs, FEATURES[mode]), dtype=np.float32)
        for b, sim in enumerate(self.simulators):
            obs[b, : sim.n_uavs] = observe(sim, mode)
        return obs

    def observations_into(self, mode: str, out: NDArray[np.float32]) -> None:
        """Write :meth:`observations` ``(mode)`` into ``out``, the caller's (B, N_max, F) float32
        C-contiguous array (a learner's rollout buffer: no array is made and copied per step);
        nothing of ``out`` is kept. The ``ego`` modes are written by their compiled call itself."""
        shape = (self.n_envs, self.n_uavs, FEATURES[check_mode(mode)])
        if not (
            type(out) is np.ndarray
            and out.dtype == np.float32
            and out.shape == shape
            and out.flags.c_contiguous
            and out.flags.writeable
        ):
            got = f"{type(out).__name__} {getattr(out, 'dtype', '?')} {getattr(out, 'shape', '?')}"
            raise ValueError(
                f"out = {got} is not allowed; allowed: a writeable C-contiguous float32 {shape} array"
            )
        if mode in ("ego", "ego_fine") and not self._python_rows:
            self._ego_observations(mode, out)
        else:
            out[...] = self.observations(mode)

    def _ego_observations(
        self, mode: str = "ego", out: NDArray[np.float32] | None = None
    ) -> NDArray[np.float32]:
        """(B, N_max, F) the ``ego`` (or ``ego_fine``) observations of every copy, one compiled
        call (every copy on the fast backend; otherwise copy by copy); into ``out`` where given
        (a compiled call only)."""
        if out is None:
            out = np.zeros((self.n_envs, self.n_uavs, FEATURES[mode]), dtype=np.float32)
        if self._python_rows:
            self.sync_worlds()
            for b, sim in enumerate(self.simulators):
                out[b, : sim.n_uavs] = observe(sim, mode)
            return out
        if self._ego_args is None:
            areas = List([ego.ego_areas(sim) for sim in self.simulators])
            statics = List([ego.ego_static(sim) for sim in self.simulators])
            self._ego_args = (areas, statics)
            self._ego_dirty[:] = False
        areas, statics = self._ego_args
        for b in np.flatnonzero(self._ego_dirty):  # a restart, a new layout, a world change
            sim = self.simulators[b]
            areas[b], statics[b] = ego.ego_areas(sim), ego.ego_static(sim)
        self._ego_dirty[:] = False
        for b in self._walking:  # the step of the world's last change, kept by the compiled walk
            statics[b][7] = float(self._world_py[self._k_of[b]][0][batch_world.F_CHANGED])
        ego_batch(
            self._models,
            self._states,
            *self._ego_args,
            out,
            numba.get_num_threads(),
            mode == "ego_fine",
            self._kept,
            self._kept_ok,
        )
        return out

    def difference_rewards(self, step: BatchStep) -> NDArray[np.float64]:
        """(B, N_max) each UAV's difference reward d_n after ``step`` (the state the step reached,
        before any auto-reset; :mod:`uavrl.engine.difference`), padding 0. Compiled over the batch;
        every copy must be on the fast backend."""
        if self._python_rows:
            raise ConfigError("reward", "difference", "a batch whose every copy is on the fast backend")
        out = np.zeros((self.n_envs, self.n_uavs))
        difference.difference_batch(
            self._models, self._states, step.final_positions, step.done, out, numba.get_num_threads()
        )
        return out

    def global_states(self) -> NDArray[np.float32]:
        """(B, 5 N_max + 2) every copy's global state now.

        As :func:`uavrl.engine.observation.global_state`. Built from the batch's own arrays (no
        per-target diagnostics), equal to it for every copy with N_max UAVs (padding is zeros).
        """
        n = self.n_uavs
        now = self._now
        battery = now[:, 0] / self._capacity
        return self._states_of(
            self._obs, now[:, 2 : 2 + n], now[:, 2 + n :], battery, now[:, 1], self._m_total
        )

    def final_global_states(self, step: BatchStep) -> NDArray[np.float32]:
        """(B, 5 N_max + 2) the global state at the last step of the episodes that ended at ``step``.

        Rows of the copies whose episode did not end are not meaningful.
        """
        pos = step.final_positions * self._scale[:, None, :]
        m_total = np.where(self._python_end[:, None], self._final_m_total, self._m_total)
        capacity = np.where(self._python_end, self._final_capacity, self._capacity)
        return self._states_of(
            pos, step.final_served, step.final_associated, step.battery / capacity, step.coverage, m_total
        )

    def _states_of(self, pos, served, associated, battery, coverage, m_total) -> NDArray[np.float32]:
        b_count, n = self.n_envs, self.n_uavs
        out = np.empty((b_count, 5 * n + 2))
        out[:, : 3 * n] = pos.reshape(b_count, 3 * n)
        out[:, 3 * n : 4 * n] = np.minimum(served / m_total, 1.0)
        out[:, 4 * n : 5 * n] = np.minimum(associated / m_total, 1.0)
        out[:, 5 * n] = np.clip(battery, 0.0, 1.0)  # as global_state: the last step can overspend joules
        out[:, 5 * n + 1] = coverage
        return out.astype(np.float32)

    def final_observations(self, step: BatchStep, mode: str = "position") -> NDArray[np.float32]:
        """(B, N_max, F) the last observation of every episode that ended at ``step``.

        Rows of copies whose episode did not end are zeros; the features are those of
        :func:`uavrl.engine.observation.observe` at the ended episode's last step (a mode of
        ``final_modes``).
        """
        if check_mode(mode) not in self.final_modes:
            allowed = "one of the batch's final_modes: " + ", ".join(self.final_modes)
            raise ConfigError("observation", mode, allowed)
        obs = np.zeros((self.n_envs, self.n_uavs, FEATURES[mode]), dtype=np.float32)
        for b in np.flatnonzero(step.done):
            n = int(self.n_uavs_each[b])
            if self._python_end[b]:
                obs[b, :n] = self._final_obs[mode][b, :n]
                continue
            pos = step.final_positions[b, :n]
            if mode == "position":
                obs[b, :n] = pos * self._scale[b]
            else:
                obs[b, :n] = rich_features(
                    self.simulators[b],
                    pos,
                    step.final_served[b, :n],
                    step.final_associated[b, :n],
                    float(step.battery[b]) / self._capacity[b],
                )
        return obs

    def final_stats(self, step: BatchStep, b: int) -> EpisodeStats:
        """The totals of copy b's episode that ended at ``step``, as :attr:`Simulator.stats`."""
        if not step.done[b]:
            raise ValueError(f"copy {b}'s episode did not end at this step")
        if self._python_end[b]:
            stats = self._final_stats[b]
            assert stats is not None
            return stats
        n = int(self.n_uavs_each[b])
        return EpisodeStats(
            steps=int(step.episode_steps[b]),
            system_return=float(step.episode_returns[b]),
            uav_returns=step.final_uav_returns[b, :n].copy(),
            coverage=float(step.coverage[b]),
            best_coverage=float(step.best_coverage[b]),
            success=bool(step.terminated[b]),
        )

    def final_rate_loss(self, b: int) -> dict[str, float]:
        """:meth:`Simulator.tbs_rate_loss` at the last step of copy b's latest ended episode
        (a batch built with ``rate_loss=True``)."""
        loss = self._final_loss[b]
        if loss is None:
            raise ValueError("the batch keeps rate losses only when built with rate_loss=True")
        return loss


FINAL_MODES = ("position", "rich")
"""Observation modes of an ended episode's last step that a copy restarted in the compiled call
can still give (from its counts); ``local`` needs the deployment as it ended (see ``final_modes``)."""


_BATCHES_ATTRIBUTE = "_training_batches"
"""Where a training world keeps the batches built from it: on the world itself, never in a module
global (a learning-track agent reaches every module global; the world only through its env view)."""


def _registered(simulator: Simulator, batch: BatchedSimulator) -> BatchedSimulator:
    kept = getattr(simulator, _BATCHES_ATTRIBUTE, None)
    if kept is None:
        kept = []
        setattr(simulator, _BATCHES_ATTRIBUTE, kept)
    kept.append(batch)
    return batch


def training_batches(simulator: Simulator) -> list[dict[str, Any]]:
    """What every batch :meth:`BatchedSimulator.for_training` built from ``simulator`` has played:
    per batch its copies, how they keep layouts (``fixed``: copy b keeps the pool's layout b mod P;
    ``per_episode``: each draws one at every reset; ``one``: one deployment) and the sorted layouts
    their episodes were played on (the pool's seeds; empty for one deployment)."""
    return [
        {"copies": b.n_envs, "layouts": b.layout_mode, "played": sorted(b.layouts_played)}
        for b in getattr(simulator, _BATCHES_ATTRIBUTE, None) or []
    ]


def restarts_in_kernel(sim: Simulator) -> bool:
    """Whether copy ``sim`` may restart inside the compiled call: a static world, one layout."""
    return sim.world.static and sim.one_layout


def kept_buffer(model: FastModel) -> NDArray[np.int64]:
    """(2, T) the kernel's per-target service of a copy on ``model`` (see :func:`step_batch`)."""
    return np.zeros((2, model.targets_xy.shape[0]), dtype=np.int64)


def own_references(model: FastModel) -> FastModel:
    """``model`` with every array a view of its own (the same memory, a reference count of its own)."""
    sh = model.shadow
    shadow = sh._replace(**{k: v.view() for k, v in sh._asdict().items() if isinstance(v, np.ndarray)})
    return model._replace(
        shadow=shadow, **{k: v.view() for k, v in model._asdict().items() if isinstance(v, np.ndarray)}
    )
