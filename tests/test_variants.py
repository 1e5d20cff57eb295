"""Named configurations are parameter files: every shipped one resolves to its agent with the file's
hyperparameters, answers the harness like the agent's class, and a new file is a new name."""

from __future__ import annotations

import pytest
import yaml
from uavrl.agents import registry, variants
from uavrl.agents.tracks import Track, track_of

from uavrl.core.config import preset
from uavrl.core.errors import ConfigError
from uavrl.engine.simulator import Simulator

# what each named configuration was before it became a file: its agent, and how it differs
SHIPPED = {
    "ppo_tuned": "ppo",
    "dqn_tuned": "dqn",
    "ppo_tuned_generalize": "ppo",
    "ppo_tuned_disaster": "ppo",
    "ppo_from_centres_generalize": "ppo_from_centres",
    "ppo_from_centres_voice": "ppo_from_centres",
    "tabular_100m": "tabular_coarse",
    "tabular_50m": "tabular_coarse",
    "cem_placement_mean": "cem_placement",
    "cem_placement_service": "cem_placement",
    "mappo_batch": "ppo_batch",
    "mappo_batch_fine": "ppo_batch",
    "mappo_batch_centre": "ppo_batch",
    "mappo_batch_centre_macro3": "ppo_batch",
    "vdn_batch": "dqn_batch",
    "mappo_batch_tuned_voice": "mappo_batch",
}


def small_sim() -> Simulator:
    return Simulator(preset("paper").with_overrides({"uav.battery_steps": 5}), 0, record_trajectory=False)


def file_params(stem: str) -> dict:
    """A shipped file's hyperparameters read with plain YAML (``params_from`` followed by hand)."""
    data = yaml.safe_load((variants.CONFIG_DIR / f"{stem}.yaml").read_text())
    block = data.pop("variant", None) or {}
    return {**(file_params(block["params_from"]) if block.get("params_from") else {}), **data}


def test_every_shipped_configuration_is_a_file_naming_its_agent():
    assert {name: v.agent for name, v in variants.shipped().items()} == SHIPPED
    assert not set(SHIPPED) & set(registry._BUILTIN)  # a file never hides a built-in agent
    assert set(SHIPPED) <= set(registry.available())


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_a_configuration_has_its_agents_defaults_updated_with_its_file(name):
    base = registry.get(SHIPPED[name])
    factory = registry.get(name)
    own = file_params(name)
    assert own and set(own) <= set(base.defaults)
    assert factory.defaults == {**base.defaults, **own}
    assert factory.name == name and factory.__doc__
    assert track_of(factory) is track_of(base)  # the agent's behaviour, so its track
    assert factory.param_checks is getattr(base, "param_checks", None) or not hasattr(base, "param_checks")


def test_the_configurations_keep_what_their_classes_said():
    """The values the deleted subclasses declared, written out independently of the files."""
    tabular = registry.get("tabular").defaults
    assert registry.get("tabular_100m").defaults == {**tabular, "cell_m": 100.0}  # Table II's decay
    assert registry.get("tabular_50m").defaults == {**tabular, "cell_m": 50.0}
    cem = registry.get("cem_placement").defaults
    assert registry.get("cem_placement_mean").defaults == {**cem, "act_on": "mean"}
    assert registry.get("cem_placement_service").defaults == {**cem, "fitness": "service_time"}
    assert registry.get("mappo_batch").defaults == {**registry.get("ppo_batch").defaults, "critic": "central"}
    assert registry.get("vdn_batch").defaults == {**registry.get("dqn_batch").defaults, "mixer": "vdn"}
    assert registry.get("ppo_from_centres_generalize").defaults == {
        **registry.get("ppo_from_centres").defaults,
        **file_params("ppo_tuned_generalize"),
    }
    got = {
        n: (getattr(registry.get(n), "untuned", None), getattr(registry.get(n), "tuned_for", None))
        for n in SHIPPED
    }
    assert got == {
        "ppo_tuned": ("ppo", None),
        "dqn_tuned": ("dqn", None),
        "ppo_tuned_generalize": ("ppo", "generalize-v1"),
        "ppo_tuned_disaster": ("ppo", "disaster-v1"),
        "ppo_from_centres_generalize": (None, "generalize-v1"),
        "ppo_from_centres_voice": (None, "paper-voice-v1"),
        "tabular_100m": (None, None),
        "tabular_50m": (None, None),
        "cem_placement_mean": (None, "generalize-v1"),
        "cem_placement_service": (None, "energy-v1"),
        "mappo_batch": (None, None),
        "mappo_batch_fine": (None, "paper-voice-v1"),
        "mappo_batch_centre": (None, "generalize-v1"),
        "mappo_batch_centre_macro3": (None, "generalize-v2"),
        "vdn_batch": (None, None),
        "mappo_batch_tuned_voice": ("mappo_batch", "paper-voice-v1"),
    }
    assert registry.get("ppo_from_centres_generalize").tuned_config == "ppo_tuned_generalize"
    assert registry.get("ppo_from_centres_voice").tuned_config == "ppo_from_centres_voice"
    assert track_of(registry.get("ppo_from_centres_voice")) is Track.PLANNING


def test_a_configuration_builds_its_agent_and_refuses_under_its_own_name():
    sim = small_sim()
    agent = registry.make_direct("cem_placement_mean", sim, {"population": 4}, 3)
    assert type(agent) is type(registry.make_direct("cem_placement", sim, {}, 0))
    assert agent.params == {**registry.get("cem_placement_mean").defaults, "population": 4}
    assert agent.seed == 3
    with pytest.raises(ConfigError, match=r"agents\.cem_placement_mean\.population = 1 "):
        registry.make_direct("cem_placement_mean", sim, {"population": 1}, 0)
    with pytest.raises(ConfigError, match=r"agents\.cem_placement_mean\.nosuch = "):
        registry.make_direct("cem_placement_mean", sim, {"nosuch": 1}, 0)
    # a check the agent makes while it is built (the cell against the task's grid), renamed too
    with pytest.raises(ConfigError, match=r"agents\.tabular_100m\.cell_m = 5\.0"):
        registry.make_direct("tabular_100m", sim, {"cell_m": 5.0}, 0)


@pytest.fixture
def config_dir(tmp_path, monkeypatch):
    monkeypatch.setattr(variants, "CONFIG_DIR", tmp_path)
    variants.shipped.cache_clear()
    yield tmp_path
    variants.shipped.cache_clear()


def test_a_new_file_is_a_new_agent_name(config_dir):
    (config_dir / "base.yaml").write_text("population: 6\n")  # no variant block: not a name
    (config_dir / "cem_small.yaml").write_text(
        "variant:\n  agent: cem_placement\n  summary: a small search\n  params_from: base\nelite_frac: 0.5\n"
    )
    (config_dir / "cem_smaller.yaml").write_text(
        "variant: {agent: cem_small, summary: smaller, tuned_for: paper-v1}\npopulation: 2\n"
    )
    assert "cem_small" in registry.available() and "base" not in registry.available()
    small = registry.make_direct("cem_small", small_sim(), {}, 0).params
    assert (small["population"], small["elite_frac"]) == (6, 0.5)
    smaller = registry.get("cem_smaller")  # a configuration of a configuration
    assert (smaller.defaults["population"], smaller.defaults["elite_frac"], smaller.tuned_for) == (
        2,
        0.5,
        "paper-v1",
    )


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("variant: [ppo]\n", r"variant = \['ppo'\]"),
        ("variant: {summary: s}\n", r"variant\.agent = None .*non-empty string"),
        ("variant: {agent: ppo}\n", r"variant\.summary = None"),
        ("variant: {agent: ppo, summary: s, nosuch: 1}\n", "nosuch"),
        ("variant: {agent: ppo, summary: s, tuned_for: 7}\n", r"variant\.tuned_for = 7 .*or null"),
        ("variant: {agent: ppo, summary: s, params_from: bad}\n", r"params_from = 'bad'.*a chain of files"),
        ("variant: {agent: ppo, summary: s, params_from: nofile}\n", r"params_from = 'nofile'.*shipped one"),
    ],
)
def test_a_malformed_configuration_file_is_one_line(config_dir, text, match):
    (config_dir / "bad.yaml").write_text(text)
    with pytest.raises(ConfigError, match=match) as info:
        registry.available()
    assert "\n" not in str(info.value)


def test_a_configuration_of_itself_or_of_an_unknown_agent_is_refused(config_dir):
    (config_dir / "loop.yaml").write_text("variant: {agent: loop, summary: s}\n")
    (config_dir / "orphan.yaml").write_text("variant: {agent: nosuch_agent, summary: s}\n")
    with pytest.raises(ConfigError, match="an agent other than itself"):
        registry.get("loop")
    with pytest.raises(ConfigError, match="nosuch_agent"):
        registry.get("orphan")
