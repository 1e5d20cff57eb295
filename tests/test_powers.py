"""Realistic transmit powers (TR 36.814's evaluation assumptions) and the radio payload's power in
the energy model (EARTH's linear load curve), by hand; the presets that use them."""

from __future__ import annotations

import numpy as np
import pytest

from uavrl.core import powers
from uavrl.core.config import preset
from uavrl.world.energy import EnergyModel


def test_the_powers_by_hand():
    assert powers.dbm_to_w(46.0) == pytest.approx(39.81, abs=0.01)  # 10^1.6 W
    assert powers.dbm_to_w(30.0) == pytest.approx(1.0)
    assert powers.payload_power_w(1.0) == pytest.approx(6.8 + 4.0 * 1.0)
    assert powers.payload_power_w(0.25, p0_w=56.0, delta_p=2.6) == pytest.approx(56.65)
    with pytest.raises(ValueError, match="tx_power_w"):
        powers.payload_power_w(-1.0)


def test_the_realistic_power_preset_changes_only_the_powers_and_the_payload():
    paper, real = preset("paper"), preset("realistic-power")
    assert real.tbs.tx_power_w == pytest.approx(10**1.6) and real.uav.tx_power_w == pytest.approx(1.0)
    assert real.energy.comm_power_w == pytest.approx(10.8)
    a, b = paper.to_dict(), real.to_dict()
    changed = {(s, k) for s in a for k in a[s] if a[s][k] != b[s][k]}
    assert changed == {
        ("tbs", "tx_power_w"),
        ("uav", "tx_power_w"),
        ("energy", "comm_power_w"),
        ("energy", "comm_power_model"),
    }


def test_the_energy_model_draws_the_payload_power_of_the_preset():
    real = preset("realistic-power").with_overrides({"energy.battery_model": "rotary_wing"})
    model = EnergyModel.from_config(real)
    assert model.comm_power_w == pytest.approx(10.8)
    assert model.hover_step_j == pytest.approx((model.rotor.hover_power_w + 10.8) * model.step_s)


def test_the_urban_3gpp_preset_is_inside_uma_s_range_and_runs():
    from uavrl.engine.simulator import Simulator

    cfg = preset("urban-3gpp")
    assert cfg.channel.g2g_model == "tr38901_uma" and cfg.tbs.height_m == 25.0
    assert cfg.uav.tx_power_w == pytest.approx(1.0) and cfg.tbs.tx_power_w == pytest.approx(10**1.6)
    assert (cfg.channel.los_a, cfg.channel.los_b) == (9.61, 0.16)
    sim = Simulator(cfg, 0)  # refused if any TBS-UE link were outside UMa's 10 m-5 km
    result = sim.reset()
    assert np.isfinite(result.system_reward)


def test_every_preset_is_named_in_the_cli_help():
    from uavrl.experiments.cli import build_parser

    from uavrl.core.config import PRESETS

    train = build_parser()._subparsers._group_actions[0].choices["train"]
    text = next(a.help for a in train._actions if "--preset" in a.option_strings)
    assert all(name in text.replace(",", " ").split() for name in PRESETS)


def test_the_payload_follows_the_transmit_power_under_earth_pico():
    cfg = preset("realistic-power").with_overrides(
        {"uav.tx_power_w": 0.25, "energy.battery_model": "rotary_wing"}
    )
    assert EnergyModel.from_config(cfg).comm_power_w == pytest.approx(6.8 + 4.0 * 0.25)
    constant = cfg.with_overrides({"energy.comm_power_model": "constant"})
    assert EnergyModel.from_config(constant).comm_power_w == pytest.approx(10.8)  # the preset's value
    assert EnergyModel.from_config(preset("paper")).comm_power_w == 5.0


@pytest.mark.parametrize(
    ("task", "n"),
    [
        ("urban-3gpp-generalize", 6),
        ("city-urban-generalize", 8),
        ("urban-3gpp-v2", 6),
        ("generalize-v2", 6),
        ("mobile-v2", 7),
    ],
)
def test_the_standard_track_tasks_have_one_uav_count_on_every_layout(task, n):
    from uavrl.tasks.registry import get_task
    from uavrl.world.deployment import plan_deployment
    from uavrl.world.scenario import make_scenario

    spec = get_task(task)
    cfg = spec.config(0)
    for layout in (*spec.train_layouts[::7], *spec.eval_layouts):
        assert plan_deployment(make_scenario(cfg, layout)).n_uavs == n, layout
