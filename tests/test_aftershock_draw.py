"""``aftershock.draw``: one aftershock history per evaluation episode seed (``episode``, v3) or one
per layout and agent seed (``layout``, disaster-v4), never depending on what the UAVs do."""

from __future__ import annotations

import numpy as np
from uavrl.experiments.board.references import single_layout_sim
from uavrl.experiments.runner import eval_seed

from uavrl.tasks.registry import SUPERSEDED, get_task
from uavrl.world.grid import HOVER


def _events(task_id: str, layout: int, seed: int, episode_seed: int) -> list[float]:
    sim = single_layout_sim(get_task(task_id), layout, seed)
    sim.reset(seed=episode_seed)
    return [e.time_s for e in sim.world.events]


def test_v3_sees_one_draw_on_every_layout_and_seed() -> None:
    """The flaw v4 removes: the evaluation episode's seed alone fixes v3's aftershock times."""
    draws = {tuple(_events("disaster-v3", L, s, eval_seed(0))) for L in (1000, 1005, 1009) for s in (0, 1)}
    assert len(draws) == 1


def test_v4_draws_per_layout_and_agent_seed_reproducibly() -> None:
    pairs = [(L, s) for L in (1000, 1005, 1009, 1011) for s in (0, 1, 2)]
    draws = {p: tuple(_events("disaster-v4", *p, eval_seed(0))) for p in pairs}
    assert len(set(draws.values())) == len(pairs)  # every (layout, seed) its own history
    assert draws[(1000, 0)] == tuple(_events("disaster-v4", 1000, 0, eval_seed(0)))  # reproducible
    assert draws[(1000, 0)] != tuple(_events("disaster-v4", 1000, 0, eval_seed(1)))  # and per episode
    # Poisson at 1 / 600 s over a 1200 s horizon: 2 events expected per episode; over 12 histories
    # the count lies well inside a 4-sigma band of its Poisson mean 24 (sd 4.9)
    assert abs(sum(len(d) for d in draws.values()) - 24) < 4 * np.sqrt(24)


def test_v4_aftershocks_do_not_depend_on_the_uavs() -> None:
    """The same failures (time, TBS) whether the UAVs hover or move at random."""
    task = get_task("disaster-v4")
    runs = []
    for moving in (False, True):
        sim = single_layout_sim(task, 1005, 0)
        sim.reset(seed=eval_seed(0))
        rng = np.random.default_rng(3)
        while not sim.done:
            acts = rng.integers(0, 7, sim.n_uavs) if moving else np.full(sim.n_uavs, HOVER)
            sim.step(acts.astype(np.int64))
        runs.append(list(sim.world.failures))
    assert runs[0] == runs[1] and runs[0]


def test_v4_supersedes_v3_which_stays_loadable() -> None:
    assert SUPERSEDED["disaster-v3"] == "disaster-v4" and get_task("disaster-v3").track == "paper"
    assert get_task("disaster").id == "disaster-v4"
    assert get_task("disaster-v3").spec_hash() == "eba4aa8e9be4d089"
