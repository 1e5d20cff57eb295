"""The tabular learner in a world whose areas change (aftershocks): its tables grow, values stay put."""

from __future__ import annotations

import numpy as np
import pytest
from uavrl.agents.tabular import TabularQAgent, covers, regrid_table, state_index, table_boxes, table_layout

from uavrl.engine.simulator import Simulator
from uavrl.world.grid import HOVER

SHAKING = {
    "uav.battery_steps": 30,
    "aftershock.aftershock_mode": "schedule",
    "aftershock.schedule_s": [5.0, 12.0],
    "aftershock.schedule_tbs": [1, 2],
}


def test_regrid_keeps_every_value_at_its_node_and_fills_the_new_ones(small_urban):
    sim = small_urban(SHAKING, {"aftershock.response": "extend"})
    qbox = table_layout(sim)
    rows = int((sim.masks.size[:, 0] * sim.masks.size[:, 1]).sum()) * sim.grid.n_levels
    q = np.random.default_rng(0).random((rows, 7)).astype(np.float32)
    # a grown layout by hand: every box 2 nodes larger on each side (origins clipped at 0)
    box = table_boxes(qbox, rows)
    lo = np.maximum(box[:, :2] - 2, 0)
    size = box[:, :2] + box[:, 2:] + 2 - lo
    levels = qbox[:, 4]
    sizes = size[:, 0] * size[:, 1] * levels
    new = np.stack([np.concatenate([[0], np.cumsum(sizes)[:-1]]), lo[:, 0], lo[:, 1], size[:, 1], levels], 1)
    out = regrid_table(q, qbox, new, int(sizes.sum()), -7.0)
    assert out.shape == (int(sizes.sum()), 7)
    seen = np.zeros(len(out), dtype=bool)
    for n in range(sim.n_uavs):
        ox, oy, sx, sy = box[n]
        for ix in range(ox, ox + sx):
            for iy in range(oy, oy + sy):
                for iz in range(levels[n]):
                    r = state_index(new, n, ix, iy, iz)
                    assert np.array_equal(out[r], q[state_index(qbox, n, ix, iy, iz)])
                    seen[r] = True
    assert (out[~seen] == -7.0).all() and (~seen).any()


@pytest.mark.parametrize("response", ["extend", "recluster"])
def test_tabular_trains_where_aftershocks_change_the_areas(small_urban, tmp_path, response):
    sim = small_urban(SHAKING, {"aftershock.response": response})
    agent = TabularQAgent(sim, {}, seed=0)
    rows0 = agent.q.shape[0]
    boxes = []
    sim.reset(seed=1)
    while not sim.done:  # the areas an episode goes through (hovering: they do not depend on moves)
        boxes.append(np.concatenate([sim.masks.origin, sim.masks.size], axis=1))
        sim.step(np.full(sim.n_uavs, HOVER))
    assert len(sim.world.failures) == 2
    assert any(not np.array_equal(b, boxes[0]) for b in boxes)  # the areas changed
    agent.learn(3)
    assert agent.episode == 3
    grown = table_boxes(agent.qbox, agent.q.shape[0])
    assert all(covers(grown, b) for b in boxes)  # every area the UAVs had is in the table
    initial = table_boxes(table_layout(small_urban(SHAKING, {"aftershock.response": response})), rows0)
    assert not all(covers(initial, b) for b in boxes)  # some area left its first table's box
    assert agent.q.shape[0] > rows0 and np.isfinite(agent.q).all()
    assert (agent.q != 0).any()  # it learned
    # the greedy policy acts in the changed world, and a fresh agent loads the grown tables
    actions = agent.act(agent.observe(sim), sim)
    assert actions.shape == (sim.n_uavs,) and ((actions >= 0) & (actions < 7)).all()
    agent.save(tmp_path / "q.npz")
    fresh = TabularQAgent(small_urban(SHAKING, {"aftershock.response": response}), {}, seed=0)
    fresh.load(tmp_path / "q.npz")
    assert np.array_equal(fresh.q, agent.q) and np.array_equal(fresh.qbox, agent.qbox)


def test_a_static_world_never_grows_the_tables(small_urban):
    sim = small_urban({k: v for k, v in SHAKING.items() if not k.startswith("aftershock")})
    agent = TabularQAgent(sim, {}, seed=0)
    shape, qbox = agent.q.shape, agent.qbox.copy()
    agent.learn(2)
    assert agent.q.shape == shape and np.array_equal(agent.qbox, qbox)


def test_the_coarse_agent_plans_each_evaluation_in_a_world_begun_afresh():
    """On an energy battery the coarse plan's rollout must start a new world episode: carried over
    from the last one, its battery was charged negative amounts and the rollout never ended."""
    from uavrl.agents import registry
    from uavrl.agents.base import run_episode

    from uavrl.tasks.registry import get_task

    cfg = get_task("energy-v1").config().with_overrides({"users.n_users": 120})
    sim = Simulator(cfg, 0, record_trajectory=False)
    agent = registry.make_direct("tabular_100m", sim, {}, 0)
    agent.plan(1)
    agent.learn(1)
    coarse = agent.coarse
    for seed in (0, 1):  # the second plan follows an ended coarse episode
        run_episode(agent, sim, seed=seed)
        assert coarse.done and coarse.stats.steps <= cfg.uav.battery_steps
        assert coarse.battery <= coarse.battery_capacity
    with pytest.raises(RuntimeError, match="reset"):
        coarse.start_episode(coarse.fixed_start)  # a dynamic world refuses to start stale
