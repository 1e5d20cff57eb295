"""Channel models as strategies: the config field, the compiled formula against the readable one,
and the paper's power table unchanged byte for byte."""

from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator
from uavrl.radio import models as channel_models

PAPER_TABLE_SHA256 = "ca19f67922aa4a1743557743a3c862ee33da234570a5a3c76094e0cd8eda8c3e"
"""sha256 of the paper preset's power table (21 x 521 x 521 float64) as built before the A2G
formula moved into its model object (fastnet's slot-vector version); any change to the compiled
formula's arithmetic changes it."""


def test_the_default_a2g_model_is_the_papers_and_unknown_names_are_config_errors():
    cfg = preset("paper")
    assert cfg.channel.a2g_model == "al_hourani"
    assert channel_models.a2g_model(cfg) is channel_models.AL_HOURANI
    with pytest.raises(ConfigError) as err:
        cfg.with_overrides({"channel.a2g_model": "al_hourany"})
    text = str(err.value)
    assert "channel.a2g_model" in text and "al_hourany" in text and "al_hourani" in text
    with pytest.raises(ConfigError, match="channel.g2g_model"):
        cfg.with_overrides({"channel.g2g_model": "three_ray"})


def test_the_paper_power_table_is_byte_identical_to_the_slot_vector_version():
    table = Simulator(preset("paper"), 0).backend.model.power_table
    assert table.shape == (21, 521, 521)
    assert hashlib.sha256(table.tobytes()).hexdigest() == PAPER_TABLE_SHA256


@pytest.mark.parametrize("unit", ["degrees", "radians"])
def test_the_compiled_table_equals_the_readable_formula(unit):
    # the table is filled by the compiled formula; the readable one goes through dB (eq. 13-14)
    cfg = preset("urban").with_overrides({"channel.los_angle_unit": unit})
    sim = Simulator(cfg, 0)
    model = channel_models.a2g_model(cfg)
    table = sim.backend.model.power_table
    i = np.arange(0, table.shape[1], 37)[:, None]
    j = np.arange(0, table.shape[2], 41)[None, :]
    for iz in (0, table.shape[0] // 2, table.shape[0] - 1):
        dz = sim.grid.z_levels_m[iz] - cfg.users.height_m
        readable = model.power_w(model.record(cfg), i * sim.grid.cell_m, j * sim.grid.cell_m, dz)
        np.testing.assert_allclose(table[iz][i, j], readable, rtol=1e-12)


def test_the_scalar_formula_by_hand():
    # 1 W, 2 GHz, 100 m straight above with a = b = 1: P_LoS = 1 / (1 + e^-89) ~ 1, excess 3 dB
    record = channel_models.al_hourani_record(
        tx_power_w=1.0, frequency_hz=2e9, los_a=1.0, los_b=1.0, eta_los_db=3.0, eta_nlos_db=23.0
    )
    lam = 299_792_458.0 / 2e9
    expected = (lam / (4 * math.pi * 100.0)) ** 2 * 10 ** (-0.3)
    assert channel_models.a2g_power_w(record, 100.0**2, 100.0) == pytest.approx(expected, rel=1e-12)


def test_the_config_choices_are_the_registry():
    from uavrl.core.config import ChannelConfig

    fields = {f.name: f for f in ChannelConfig.__dataclass_fields__.values()}
    assert fields["a2g_model"].metadata["check"].options == tuple(channel_models.A2G_MODELS)
    assert fields["g2g_model"].metadata["check"].options == tuple(channel_models.G2G_MODELS)


def test_a_model_the_configuration_does_not_name_stops_the_registry_loading(monkeypatch):
    """The configuration keeps its own list of names (it imports no radio module): a registry that
    gained a model without its name there refuses to load, saying where the name goes."""
    import importlib
    import sys

    from uavrl.core import config

    monkeypatch.setattr(config, "A2G_MODEL_NAMES", ("al_hourani",))
    fresh = importlib.util.spec_from_file_location("models_copy", channel_models.__file__)
    module = importlib.util.module_from_spec(fresh)
    monkeypatch.setitem(sys.modules, "models_copy", module)
    with pytest.raises(RuntimeError, match="A2G_MODEL_NAMES"):
        fresh.loader.exec_module(module)
