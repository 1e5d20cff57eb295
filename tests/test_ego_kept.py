"""The batched step keeps its per-target evaluation, and the ``ego`` observations read it.

The ``ego`` / ``ego_fine`` observation of a copy starts from each target's serving UAV and whether
it is served. The batched step evaluates exactly that for its served counts
(:func:`uavrl.engine.fast.evaluate_at`), so it keeps it per target (``kept``), and the
observation of the state it left reads it instead of evaluating the network again. Checked here:
the kept service equals an independent evaluation of the state (``served_targets_at``, the
observation's own, and the served counts of the lone simulator), and the observations equal, bit
for bit, those of every copy evaluated afresh, in every world the batch steps, across restarts
in and outside the kernel, world changes and a restored snapshot.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.test_batched import WORLDS
from uavrl.core.config import preset
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.ego import served_targets_at

_QUICK = {"users.n_users": 120, "uav.battery_steps": 9, "uav.start_mode": "random"}
CASES = {"static": {}, **{name: WORLDS[name] for name in ("mobile", "aftershock", "energy")}}


def fresh(batch: BatchedSimulator, mode: str) -> np.ndarray:
    """The observations with every copy evaluated again (nothing kept)."""
    kept = batch._kept_ok.copy()
    batch._kept_ok[:] = False
    try:
        return batch.observations(mode)
    finally:
        batch._kept_ok[:] = kept


def check_kept(batch: BatchedSimulator) -> int:
    """Each kept copy's per-target service against ``served_targets_at`` of its state now and
    against its served counts; returns how many copies were kept."""
    for b in np.flatnonzero(batch._kept_ok):
        model, (pos, counts, _) = batch._models[b], batch._states[b]
        owner = np.empty(model.targets_xy.shape[0], dtype=np.int64)
        served = np.empty(model.targets_xy.shape[0], dtype=np.bool_)
        served_targets_at(model, pos, owner, served)
        kept = batch._kept[b]
        np.testing.assert_array_equal(kept[0], owner)
        assert not (kept[1][owner < 0]).any()  # an unassociated target never passes
        passed = kept[1] != 0
        np.testing.assert_array_equal(passed & served, served)  # served: passed, and backhaul
        m_n = np.bincount(owner[served], minlength=pos.shape[0])
        np.testing.assert_array_equal(m_n, counts[1])  # the step's own M_n
    return int(batch._kept_ok.sum())


def play(batch: BatchedSimulator, steps: int, seed: int, modes=("ego",)) -> tuple[int, int]:
    """Random steps; at each, the observations equal fresh ones. (copies kept, episodes ended)."""
    rng = np.random.default_rng(seed)
    kept = ended = 0
    for _ in range(steps):
        res = batch.step(rng.integers(0, 7, (batch.n_envs, batch.n_uavs)))
        ended += int(res.done.sum())
        kept += check_kept(batch)
        for mode in modes:
            np.testing.assert_array_equal(batch.observations(mode), fresh(batch, mode))
    return kept, ended


@pytest.mark.parametrize("world", sorted(CASES))
def test_kept_service_gives_the_same_ego_observations_in_every_world(world):
    cfg = preset("paper").with_overrides({**_QUICK, **CASES[world]})
    batch = BatchedSimulator.copies(3, cfg)
    batch.reset(seed=4)
    assert not batch._kept_ok.any()  # nothing is kept before the kernel's first step
    kept, ended = play(batch, 25, seed=1)
    assert ended >= 3  # restarts (in the kernel, or in Python for a changing world) were crossed
    assert kept >= 25  # the kept path was taken (a copy is kept after each of its kernel steps)


def test_kept_service_across_layouts_restarts_outside_the_kernel_and_ego_fine():
    from uavrl.tasks.layouts import LayoutPerEpisode

    cfg = preset("paper").with_overrides(_QUICK)
    batch = BatchedSimulator.for_training(LayoutPerEpisode(cfg, [0, 3]), 3, layout_per_episode=True)
    batch.reset(seed=2)
    kept, ended = play(batch, 25, seed=3, modes=("ego", "ego_fine"))
    assert ended >= 3 and kept >= 25
    # a copy restarted in Python after the step (a new layout) is not read from what the kernel kept
    res = batch.step(np.zeros((batch.n_envs, batch.n_uavs), dtype=np.int64))
    for b in np.flatnonzero(res.done):
        assert not batch._kept_ok[b]


def test_a_restored_snapshot_is_evaluated_again():
    cfg = preset("paper").with_overrides(_QUICK)
    batch = BatchedSimulator.copies(2, cfg)
    batch.reset(seed=0)
    play(batch, 5, seed=0)
    arrays, states = batch.snapshot()
    other = BatchedSimulator.copies(2, cfg)
    other.reset(seed=9)
    play(other, 3, seed=9)  # its own kept service, of other states
    other.restore_snapshot(arrays, states)
    assert not other._kept_ok.any()
    np.testing.assert_array_equal(other.observations("ego"), batch.observations("ego"))
    play(other, 5, seed=5)
