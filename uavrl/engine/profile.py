"""The fast step taken apart, for ``uavrl bench``: callables that run one stage of it on a simulator's
fast backend (the evaluation alone, the episode step, moves, moves and power rows, the network
step) and the batch's per-deployment kernel on rows and row-free. The bench times them; nothing
here is on the simulator's path.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba.typed import List
from numpy.typing import NDArray

from uavrl.engine.fast import FastBackend, FastState, episode_step, episode_step_at, evaluate, step
from uavrl.engine.fast_model import apply_moves, power_row, refresh_rows


def fast_state(sim: Any) -> FastState:
    """The fast backend's state of ``sim``, for timing its kernels directly."""
    if not isinstance(sim.backend, FastBackend):
        raise TypeError("the kernels are timed on the fast backend")
    return sim.backend.state


def model_bytes(sim: Any) -> int:
    """Bytes of the fast backend's model, its TBS users' model and its power and distance rows."""
    st = fast_state(sim)
    arrays = [*st.model, *sim.backend.tbs_users, st.power, st.dist2]
    return int(sum(a.nbytes for a in arrays if isinstance(a, np.ndarray)))


def evaluation(sim: Any) -> Callable[[NDArray[np.int64]], None]:
    """``f(positions)``: put the UAVs on ``positions``, recompute every row and evaluate."""
    st = fast_state(sim)
    n = sim.n_uavs
    served, associated, rewards = np.zeros(n, np.int64), np.zeros(n, np.int64), np.zeros(n)

    def run(positions: NDArray[np.int64]) -> None:
        st.positions[:] = positions
        refresh_rows(st.model, st.positions, st.power, st.dist2)
        evaluate(st.model, st.power, st.dist2, served, associated, rewards, st.positions)

    return run


def episode_steps(sim: Any, actions: NDArray[np.int64]) -> Callable[[], None]:
    """``f()``: every joint action of ``actions`` (K, N) through the compiled episode step."""
    model, pos, power, dist2, ints, floats = fast_state(sim)

    def run() -> None:
        for a in actions:
            episode_step(model, pos, power, dist2, a, ints, floats)

    return run


@numba.njit(cache=True)
def _loop_moves(model, pos, actions, moved):
    for i in range(actions.shape[0]):
        apply_moves(model, pos, actions[i], moved)


@numba.njit(cache=True)
def _loop_moves_rows(model, pos, power, dist2, actions, moved):
    for i in range(actions.shape[0]):
        apply_moves(model, pos, actions[i], moved)
        for n in range(pos.shape[0]):
            if moved[n]:
                power_row(model, pos[n, 0], pos[n, 1], pos[n, 2], power[n], dist2[n])


@numba.njit(cache=True)
def _loop_steps(model, pos, power, dist2, actions, moved, served, associated, rewards):
    for i in range(actions.shape[0]):
        step(model, pos, power, dist2, actions[i], moved, served, associated, rewards)


def stages(sim: Any, actions: NDArray[np.int64]) -> dict[str, Callable[[], None]]:
    """``{stage: f()}`` running ``actions`` (K, N) from the current positions through: ``moves``
    (bounds and collisions), ``rows`` (moves and the moved UAVs' power rows), ``steps`` (the whole
    network step) and ``rows_direct`` (rows from the channel formula instead of the table)."""
    start = sim.positions.copy()
    n = sim.n_uavs
    moved, served, associated = (np.zeros(n, dtype=np.int64) for _ in range(3))
    rewards = np.zeros(n)
    st = fast_state(sim)
    direct = FastBackend(sim.deployment, sim.grid, sim.masks, table_budget_bytes=0).state

    def on(state: FastState, fn: Any, *args: Any) -> Callable[[], None]:
        def run() -> None:
            state.positions[:] = start
            fn(state.model, state.positions, *args)

        return run

    return {
        "moves": on(st, _loop_moves, actions, moved),
        "rows": on(st, _loop_moves_rows, st.power, st.dist2, actions, moved),
        "steps": on(st, _loop_steps, st.power, st.dist2, actions, moved, served, associated, rewards),
        "rows_direct": on(direct, _loop_moves_rows, direct.power, direct.dist2, actions, moved),
    }


@numba.njit  # not cached: numba's cache would not see a change in the kernels it calls
def _batch_on_rows(model, positions, power, dist2, actions, ints, floats):
    """B deployments stepped on their power rows (``episode_step``), one after the other."""
    for b in range(actions.shape[0]):
        episode_step(model, positions[b], power[b], dist2[b], actions[b], ints[b], floats[b])


@numba.njit  # not cached: numba's cache would not see a change in the kernels it calls
def _batch_row_free(model, positions, actions, ints, floats):
    """The same B deployments stepped with the batch's row-free evaluation (``episode_step_at``)."""
    for b in range(actions.shape[0]):
        episode_step_at(model, positions[b], actions[b], ints[b], floats[b])


def batch_kernels(simulators: list[Any]) -> tuple[Callable[[NDArray], None], Callable[[NDArray], None]]:
    """``(on_rows(a), row_free(a))``: one joint step ``a`` (B, N) of B copies of one deployment
    (``simulators``, on the fast backend) through the per-deployment kernel on power rows and
    through the batch's row-free one."""
    states = [fast_state(s) for s in simulators]
    model = states[0].model
    pos, power, dist2, ints, floats = (
        List([getattr(s, k) for s in states]) for k in ("positions", "power", "dist2", "ints", "floats")
    )

    def on_rows(a: NDArray) -> None:
        _batch_on_rows(model, pos, power, dist2, a, ints, floats)

    def row_free(a: NDArray) -> None:
        _batch_row_free(model, pos, a, ints, floats)

    return on_rows, row_free


@numba.njit(parallel=True)  # not cached: a few lines, compiled in well under a second
def bare_static_batch(models, positions, actions, ints, floats, n_chunks):
    """The old static batch's core: every copy's ``episode_step_at`` on its own model record, the
    copies over the threads in contiguous shares."""
    n_env = actions.shape[0]
    for c in numba.prange(n_chunks):
        _bare_static_range(
            c * n_env // n_chunks, (c + 1) * n_env // n_chunks, models, positions, actions, ints, floats
        )


@numba.njit
def _bare_static_range(lo, hi, models, positions, actions, ints, floats):
    for b in range(lo, hi):
        episode_step_at(models[b], positions[b], actions[b], ints[b], floats[b])
