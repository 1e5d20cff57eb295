"""The task registry: frozen specs, hashes, held-out layouts, the faces that accept a task name."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
from uavrl.experiments.cli import main
from uavrl.experiments.spec import parse_scenario

import uavrl  # noqa: F401 - registers the gym ids
from uavrl.core.errors import ConfigError
from uavrl.tasks import registry as tasks
from uavrl.tasks.registry import TaskSpec, get_task

BASE = TaskSpec("t", 1, "a test task")

# one different, valid value for every field of TaskSpec
CHANGED = {
    "name": "t2",
    "version": 2,
    "description": "another description",
    "preset": "urban",
    "overrides": {"channel.rate_threshold_bps": 2000.0},
    "train_layouts": (0, 1, 2),
    "eval_layouts": tuple(range(2000, 2010)),
    "protocol": "per-episode",
    "start_mode": "random",
    "train_episodes": 101,
    "eval_episodes": 3,
    "seeds": (0, 1),
    "metric": "service_time",
    "altitude": "idle",
    "one_level": "t-1level",
}


def test_every_field_is_covered_by_the_hash_test():
    from uavrl.tasks.registry import UNHASHED

    assert set(CHANGED) == {f.name for f in dataclasses.fields(TaskSpec)} - set(UNHASHED)


@pytest.mark.parametrize("field", sorted(CHANGED))
def test_spec_hash_changes_with_every_field(field):
    changed = dataclasses.replace(BASE, **{field: CHANGED[field]})
    assert changed.spec_hash() != BASE.spec_hash()


def test_spec_hash_is_stable_and_changes_with_an_override_value():
    assert TaskSpec("t", 1, "a test task").spec_hash() == BASE.spec_hash()
    a = dataclasses.replace(BASE, overrides={"uav.coverage_m": 1500.0})
    b = dataclasses.replace(BASE, overrides={"uav.coverage_m": 1400.0})
    assert a.spec_hash() != b.spec_hash()


def test_registry_has_the_required_tasks_with_disjoint_held_out_layouts():
    names = set(tasks.latest())
    for need in ("paper", "paper-1500", "paper-rate", "generalize", "paper-voice", "urban-voice"):
        assert need in names
    for t in tasks.tasks().values():
        assert len(t.eval_layouts) >= 10
        assert not set(t.train_layouts) & set(t.eval_layouts)
        assert t.spec_hash() == get_task(t.id).spec_hash()


def test_a_task_with_shared_layouts_or_too_few_is_refused():
    with pytest.raises(ConfigError, match="eval_layouts"):
        TaskSpec("x", 1, "d", train_layouts=(0, 1000), eval_layouts=tuple(range(1000, 1010)))
    with pytest.raises(ConfigError, match="eval_layouts"):
        TaskSpec("x", 1, "d", eval_layouts=tuple(range(1000, 1005)))
    with pytest.raises(ConfigError, match="new id"):
        tasks.register_task(dataclasses.replace(get_task("paper"), description="changed in place"))


def test_task_configs_read_as_described():
    assert get_task("paper-1500").config().uav.coverage_m == 1500.0
    assert get_task("paper-1500").config().clustering.threshold_m == 1200.0
    assert get_task("paper-voice").config().channel.rate_threshold_bps == tasks.VOICE_RATE_BPS
    assert get_task("paper-rate").config().uav.coverage_m > 14_000  # beyond the world's diagonal
    assert get_task("paper-1level").config().uav.altitude_max_m == 100.0
    assert get_task("urban-voice").config().channel.los_a == 9.61


def test_training_never_sees_an_evaluation_layout():
    t = get_task("paper-voice")
    assert tasks.make_simulator(t).scenario.seed == t.train_layouts[0]
    with pytest.raises(ConfigError, match="layout"):
        tasks.make_simulator(t, layout=t.eval_layouts[0])  # split defaults to train
    with pytest.raises(ConfigError, match="scenario_seed"):
        parse_scenario({"name": "s", "task": "paper", "scenario_seed": 5000}, "scenarios[0]")
    g = get_task("generalize")
    sim = tasks.make_simulator(g)
    seen = set()
    for k in range(6):
        sim.reset(seed=k)
        seen.add(sim.layout)
        assert sim.scenario.seed == sim.layout
        sim.step(np.zeros(sim.n_uavs, dtype=np.int64))
    assert seen <= set(g.train_layouts) and len(seen) > 1
    assert not seen & set(g.eval_layouts)


def test_generalize_pools_give_eight_uavs():
    g = get_task("generalize-v1")
    sim = tasks.make_simulator(g, split="eval")
    for layout in g.eval_layouts[:3] + g.train_layouts[:1]:
        assert sim.deployment_of(layout).n_uavs == 8


def test_generalize_v2_shares_every_layout_among_six_uavs_fewer_than_birch_finds():
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.scenario import make_scenario

    g = get_task("generalize-v2")
    assert get_task("generalize") is g  # the name's newest version
    sim = tasks.make_simulator(g, split="eval")
    for layout in g.eval_layouts[:2] + g.train_layouts[:2]:
        assert sim.deployment_of(layout).n_uavs == 6
    # the same layouts without the fixed count: BIRCH's own clustering gives more clusters than 6
    free = get_task("paper-voice-v1").config(0)
    assert g.config(0).with_overrides({"clustering.n_uavs": None}) == free
    layouts = g.eval_layouts[:3] + g.train_layouts[:3]
    found = [plan_deployment(make_scenario(free, k)).n_uavs for k in layouts]
    assert min(found) >= 6 and sum(found) > 6 * len(layouts), found


def test_gym_make_and_the_experiment_spec_accept_a_task():
    env = gym.make("uavrl/paper-voice-v1")
    obs, _ = env.reset(seed=0)
    assert obs.shape[1] == 3
    assert env.unwrapped.sim.config.channel.rate_threshold_bps == tasks.VOICE_RATE_BPS
    sc = parse_scenario({"name": "s", "task": "paper-1500"}, "scenarios[0]")
    assert sc.task == "paper-1500-v1" and sc.task_hash == get_task("paper-1500").spec_hash()
    assert sc.config(3).uav.start_seed == 3 and sc.config(3).uav.coverage_m == 1500.0


def test_cli_lists_tasks_and_prints_a_spec(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    assert get_task("paper").spec_hash() in out and "generalize-v1" in out
    line = next(x for x in out.splitlines() if x.startswith("paper-voice-v1 "))
    assert " standard " in line and " meets " in line  # its track and the measured headroom rule
    line = next(x for x in out.splitlines() if x.startswith("highrise-urban-voice-v1 "))
    assert " paper " in line and " below " in line and "planner - hover" in line
    assert line.endswith("[superseded by highrise-urban-voice-v2]")
    line = next(x for x in out.splitlines() if x.startswith("energy-v1 "))  # meets, but replaced
    assert " paper " in line and " meets " in line and line.endswith("[superseded by energy-v2]")
    assert main(["tasks", "paper-rate"]) == 0
    spec = json.loads(capsys.readouterr().out)
    assert spec["spec_hash"] == get_task("paper-rate").spec_hash()
    assert main(["tasks", "papr"]) == 2
    assert main(["tasks", ""]) == 2  # an empty name is refused, not read as "list them all"
    assert "task = ''" in capsys.readouterr().err


def test_train_with_a_task_records_its_hash(tmp_path):
    out = tmp_path / "run"
    rc = main(["train", "--task", "paper-1level", "--agent", "random_walk", "--episodes", "1",
               "--eval-episodes", "1", "--out", str(out)])  # fmt: skip
    assert rc == 0
    status = json.loads((out / "run.json").read_text())
    assert status["task"] == "paper-1level-v1"
    assert status["task_hash"] == get_task("paper-1level").spec_hash()
    assert status["layout"] == get_task("paper-1level").train_layouts[0]


def test_mobile_v2_is_mobile_v1_with_survivor_groups_walking_to_their_nearest_shelter():
    from uavrl.experiments.board.references import config_hash

    from uavrl.tasks.dynamic import STEP_S
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.mobility import make_mobility
    from uavrl.world.scenario import make_scenario

    v1, v2 = get_task("mobile-v1"), get_task("mobile-v2")
    assert get_task("mobile") is v2
    cfg = v2.config(0)
    assert (cfg.mobility.user_model, cfg.mobility.team_fraction) == ("group", 0.0)
    back = {"mobility.user_model": "random_waypoint", "mobility.team_fraction": 0.25}
    assert cfg.with_overrides(back) == v1.config(0)  # only the walk differs
    assert config_hash(v1, first_state=True) == config_hash(v2, first_state=True)  # one plan for both
    # its own layouts are mobile-v1's standard split (7 UAVs), so its split is its own layouts
    split = tasks.held_out_split(v1)
    assert (v2.train_layouts, v2.eval_layouts) == (split.train_pool, split.eval_layouts)
    assert tasks.held_out_split(v2) == split
    # the walk of one episode (300 steps of 4 s): every group's reference point (its members'
    # centroid at the start) walks straight at its speed to the nearest assembly point and stays
    dep = plan_deployment(make_scenario(cfg, v2.train_layouts[2]))
    rng = np.random.default_rng(7)
    model = make_mobility(cfg, dep.targets_xy_m, np.flatnonzero(~dep.scenario.tbs_working), rng)
    assert not model.team.any()  # nobody patrols
    groups = np.unique(model.group)
    start = np.array([dep.targets_xy_m[model.group == g].mean(axis=0) for g in groups])
    d = np.hypot(*(start[:, None, :] - model.shelters_m[None, :, :]).transpose(2, 0, 1))
    goal = model.shelters_m[np.argmin(d, axis=1)]
    gap = np.hypot(*(goal - start).T)
    walked = np.minimum(gap, model.speed_mps[groups] * 300 * STEP_S)
    for _ in range(300):
        model.step(STEP_S, rng)
    expected = start + (goal - start) * (walked / np.maximum(gap, 1e-300))[:, None]
    assert np.allclose(model.ref_m[groups], expected, atol=1e-6)
    assert walked.mean() > 500.0  # the crowd moves by more than a UAV's reach
