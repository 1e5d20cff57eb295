"""Experiment specifications: scenarios x agents x seeds x budgets, from YAML.

A spec file looks like::

    name: comparison
    output: runs/comparison          # optional; default runs/<name>
    seeds: [0, 1, 2, 3, 4]
    budget: {episodes: 500, eval_episodes: 10, eval_every: 100, checkpoint_every: 100}
    scenarios:
      - {name: paper, preset: paper, overrides: {clustering.split_oversized: true}}
    agents:
      - {name: tabular}
      - {name: dqn, params: {learning_rate: 5.0e-4}, episodes: 200}

Every run is one (scenario, agent, seed). The seed seeds the agent and the evaluation episodes;
with ``uav.start_mode: fixed`` it is also the fixed start's seed (``uav.start_seed``) unless the
scenario sets one, so that seeds differ in where the UAVs are deployed, as the paper's random
deployment does. The UE layout is set by the scenario's ``scenario_seed`` (default 0) and is the
same for every run of a scenario: a scenario is a task, seeds are repetitions on it.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavrl.agents import registry
from uavrl.agents.base import merge_params

from uavrl.core.config import Config, preset, read_yaml_mapping
from uavrl.core.errors import ConfigError, FileError, unknown_key_error
from uavrl.core.io import check_output_dir

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,99}$")
NAME_RULE = (
    "a name of 1 to 100 letters, digits, '_', '-' and '.', not starting with '.' or '-' (one path component)"
)


@dataclass(frozen=True)
class Budget:
    """How long every run trains and how it is evaluated.

    Attributes:
        episodes: training episodes (an agent entry may override it).
        eval_episodes: greedy evaluation episodes at each evaluation.
        eval_every: evaluate every this many training episodes (0: only at the end).
        checkpoint_every: checkpoint every this many training episodes (0: never).
    """

    episodes: int = 1000
    eval_episodes: int = 10
    eval_every: int = 0
    checkpoint_every: int = 0


@dataclass(frozen=True)
class ScenarioSpec:
    """A named task: a preset with overrides and the seed of its UE layout."""

    name: str
    preset: str = "paper"
    overrides: dict[str, Any] = field(default_factory=dict)
    scenario_seed: int = 0
    task: str | None = None  # the task id (uavrl.tasks.registry) this scenario is a layout of
    task_hash: str | None = None  # that task's spec hash

    def config(self, run_seed: int) -> Config:
        """The resolved config of a run with ``run_seed``."""
        cfg = preset(self.preset).with_overrides(self.overrides)
        if "uav.start_seed" not in self.overrides and cfg.uav.start_mode == "fixed":
            cfg = cfg.with_overrides({"uav.start_seed": run_seed})
        return cfg


@dataclass(frozen=True)
class AgentSpec:
    """An agent of the registry with hyperparameters and, optionally, its own episode budget."""

    name: str
    label: str
    params: dict[str, Any] = field(default_factory=dict)
    episodes: int | None = None


@dataclass(frozen=True)
class RunSpec:
    """One run: everything a worker needs (picklable, for process pools and Ray)."""

    experiment: str
    output: str
    scenario: ScenarioSpec
    agent: AgentSpec
    seed: int
    budget: Budget
    resume: bool = False
    overwrite: bool = False
    directory: str | None = None  # the run directory itself, when not <output>/<scenario>/<agent>/seed<k>
    device: str = "cpu"  # torch device of the agent: cpu, cuda, cuda:K or auto (experiments/devices.py)
    torch_threads: int | None = None  # torch.set_num_threads before the agent is built; None: as is
    extend: bool = False  # --extend: a resume may raise the episode budget of a finished run
    isolation: str = "frame"  # a learning-track agent's training world: its view's frame, or a child process

    @property
    def episodes(self) -> int:
        return self.agent.episodes if self.agent.episodes is not None else self.budget.episodes

    @property
    def run_dir(self) -> Path:
        if self.directory is not None:
            return Path(self.directory)
        return Path(self.output) / self.scenario.name / self.agent.label / f"seed{self.seed}"


@dataclass(frozen=True)
class ExperimentSpec:
    """A whole experiment."""

    name: str
    output: str
    seeds: tuple[int, ...]
    budget: Budget
    scenarios: tuple[ScenarioSpec, ...]
    agents: tuple[AgentSpec, ...]

    def runs(self, resume: bool = False, overwrite: bool = False) -> list[RunSpec]:
        """Every (scenario, agent, seed), scenarios outermost."""
        return [
            RunSpec(self.name, self.output, sc, ag, seed, self.budget, resume, overwrite)
            for sc in self.scenarios
            for ag in self.agents
            for seed in self.seeds
        ]


def _int(where: str, value: Any, low: int, high: int = 10**9) -> int:  # 10**9: MAX_EPISODES
    ok = isinstance(value, int) and not isinstance(value, bool) and low <= value <= high
    if not ok:
        raise ConfigError(where, value, f"an integer in [{low}, {high}]")
    return value


MAX_EPISODES = 10**9
"""The largest episode budget a spec holds (the bound every budget of a run spec is checked by)."""


def check_episodes(where: str, value: Any) -> int:
    """An episode budget from the command line (``--episodes``, ``--extend``, ``--agent-episodes``)
    through the same check as a spec's: an integer in [1, :data:`MAX_EPISODES`], so a value the
    reader of ``run_spec.json`` would refuse is never saved."""
    return _int(where, value, 1, MAX_EPISODES)


def _name(where: str, value: Any) -> str:
    """A run, scenario or agent name: one safe path component (no ``.``, ``..``, separators)."""
    if not isinstance(value, str) or not _NAME.fullmatch(value):
        raise ConfigError(where, value, NAME_RULE)
    return value


def _mapping(where: str, value: Any, keys: set[str] | None = None) -> dict[str, Any]:
    """``value`` must be a mapping; with ``keys``, of those keys only."""
    if not isinstance(value, dict):
        raise ConfigError(where, value, "a mapping")
    for key in value:
        if keys is not None and key not in keys:
            raise unknown_key_error(where, key, keys)
    return value


def parse_budget(data: Any, where: str = "budget") -> Budget:
    """A Budget from a mapping (missing keys take the defaults)."""
    data = _mapping(where, data or {}, {"episodes", "eval_episodes", "eval_every", "checkpoint_every"})
    b = Budget()
    return Budget(
        episodes=_int(f"{where}.episodes", data.get("episodes", b.episodes), 1),
        eval_episodes=_int(f"{where}.eval_episodes", data.get("eval_episodes", b.eval_episodes), 0),
        eval_every=_int(f"{where}.eval_every", data.get("eval_every", b.eval_every), 0),
        checkpoint_every=_int(
            f"{where}.checkpoint_every", data.get("checkpoint_every", b.checkpoint_every), 0
        ),
    )


_SCENARIO_KEYS = ("name", "preset", "overrides", "scenario_seed")


def parse_scenario(data: Any, where: str) -> ScenarioSpec:
    """A ScenarioSpec from a mapping; its config is resolved once to validate it."""
    data = _mapping(where, data, {"name", "preset", "overrides", "scenario_seed", "task"})
    if "name" not in data:
        raise ConfigError(f"{where}.name", None, "a scenario name")
    if "task" in data:
        return task_scenario(
            data["task"], data.get("scenario_seed"), _name(f"{where}.name", data["name"]), where
        )
    spec = ScenarioSpec(
        name=_name(f"{where}.name", data["name"]),
        preset=data.get("preset", "paper"),
        overrides=dict(_mapping(f"{where}.overrides", data.get("overrides") or {})),
        scenario_seed=_int(f"{where}.scenario_seed", data.get("scenario_seed", 0), 0, 2**63 - 1),
    )
    spec.config(0)  # raises ConfigError for a bad preset or override
    return spec


def task_scenario(task: Any, layout: Any, name: str | None = None, where: str = "task") -> ScenarioSpec:
    """The ScenarioSpec of one layout of a registered task (``uavrl.tasks.registry``), its hash attached.

    ``layout`` defaults to the task's first training layout and must be one of its training or
    evaluation layouts. A task's config cannot be overridden (that would be another task).
    """
    from uavrl.tasks.registry import get_task

    t = get_task(task) if not hasattr(task, "spec_hash") else task
    if t.protocol != "per-layout":
        raise ConfigError(
            f"{where}.task", t.id, "a per-layout task (per-episode tasks run with 'uavrl leaderboard')"
        )
    seed = t.train_layouts[0] if layout is None else _int(f"{where}.scenario_seed", layout, 0, 2**63 - 1)
    if seed not in t.train_layouts and seed not in t.eval_layouts:
        raise ConfigError(f"{where}.scenario_seed", seed, f"a training or evaluation layout of {t.id}")
    return ScenarioSpec(
        name=name or t.id,
        preset=t.preset,
        overrides={**t.overrides, "uav.start_mode": t.start_mode},
        scenario_seed=seed,
        task=t.id,
        task_hash=t.spec_hash(),
    )


def parse_agent(data: Any, where: str) -> AgentSpec:
    """An AgentSpec from a mapping (or a bare agent name)."""
    if isinstance(data, str):
        data = {"name": data}
    data = _mapping(where, data, {"name", "label", "params", "episodes"})
    if "name" not in data:
        raise ConfigError(f"{where}.name", None, "an agent name")
    factory = registry.get(data["name"])  # unknown agent: ConfigError with did-you-mean
    params = dict(_mapping(f"{where}.params", data.get("params") or {}))
    defaults = getattr(factory, "defaults", None)
    if isinstance(defaults, dict):  # unknown hyperparameter, or one out of its declared range: ConfigError
        merge_params(data["name"], defaults, params, getattr(factory, "param_checks", None))
    episodes = data.get("episodes")
    return AgentSpec(
        name=data["name"],
        label=_name(f"{where}.label", data.get("label", data["name"])),
        params=params,
        episodes=None if episodes is None else _int(f"{where}.episodes", episodes, 1),
    )


def parse_experiment(data: dict[str, Any], default_name: str = "experiment") -> ExperimentSpec:
    """An ExperimentSpec from the mapping of a YAML file."""
    data = _mapping("experiment", data, {"name", "output", "seeds", "budget", "scenarios", "agents"})
    name = _name("name", data.get("name", default_name))
    seeds = data.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds:
        raise ConfigError("seeds", seeds, "a non-empty list of integers >= 0")
    if len(seeds) > 10_000:
        raise ConfigError("seeds", seeds, "at most 10000 seeds")
    seeds = tuple(_int(f"seeds[{i}]", s, 0, 2**31 - 1) for i, s in enumerate(seeds))
    if len(set(seeds)) != len(seeds):
        raise ConfigError("seeds", list(seeds), "distinct integers")
    scenarios = data.get("scenarios")
    if not isinstance(scenarios, list) or not scenarios:
        raise ConfigError("scenarios", scenarios, "a non-empty list of scenarios")
    agents = data.get("agents")
    if not isinstance(agents, list) or not agents:
        raise ConfigError("agents", agents, "a non-empty list of agents")
    sc = tuple(parse_scenario(s, f"scenarios[{i}]") for i, s in enumerate(scenarios))
    ag = tuple(parse_agent(a, f"agents[{i}]") for i, a in enumerate(agents))
    for what, items in (("scenarios", [s.name for s in sc]), ("agents", [a.label for a in ag])):
        if len(set(items)) != len(items):
            raise ConfigError(what, items, "distinct names (labels)")
    output = data.get("output", str(Path("runs") / name))
    if not isinstance(output, str) or not output or "\x00" in output:
        raise ConfigError("output", output, "a directory path")
    check_output_dir("output", output)
    return ExperimentSpec(name, output, seeds, parse_budget(data.get("budget")), sc, ag)


def load_experiment(path: str | Path) -> ExperimentSpec:
    """Read and validate an experiment file."""
    return parse_experiment(read_yaml_mapping(path, "experiment file"), Path(path).stem)


def spec_from_json(data: dict[str, Any], source: str) -> RunSpec:
    """The RunSpec a run directory's ``run_spec.json`` holds, every field validated again.

    A tampered or corrupt file is a one-line FileError naming ``source`` and the field.
    """
    try:
        _mapping(source, data)
        scenario_data = dict(_mapping("scenario", data.get("scenario")))
        # fields beyond the YAML keys (a task's id and hash) are kept as written, if ScenarioSpec has them
        own = {f.name for f in dataclasses.fields(ScenarioSpec)}
        extra = {k: scenario_data.pop(k) for k in list(scenario_data) if k not in _SCENARIO_KEYS}
        for key, value in extra.items():
            if key not in own or not (value is None or isinstance(value, str)):
                raise unknown_key_error("scenario", key, sorted(own))
        scenario = dataclasses.replace(parse_scenario(scenario_data, "scenario"), **extra)
        agent_data = _mapping("agent", data.get("agent"), {"name", "label", "params", "episodes"})
        name = agent_data.get("name")
        if isinstance(name, str) and name not in registry.available():
            raise FileError(
                "run spec",
                source,
                f"its agent {name!r} is unknown to this process (an agent added with "
                "uavrl.agents.registry.register() is known only to the process that registered it)",
                f"register {name!r} again in the Python process that reads the run, before reading it "
                f"(register('{name}', factory), then uavrl.experiments.cli.main([...])), or install it "
                f"as an entry point of the '{registry.ENTRY_POINT_GROUP}' group so that every process and "
                "the uavrl command know it (docs/extending.md)",
            )
        agent = parse_agent(agent_data, "agent")
        budget = parse_budget(data.get("budget"), "budget")
        seed = _int("seed", data.get("seed"), 0, 2**31 - 1)
        experiment = _name("experiment", data.get("experiment"))
        output = data.get("output")
        if not isinstance(output, str):
            raise ConfigError("output", output, "a directory path")
        directory = data.get("directory")
        if directory is not None and not isinstance(directory, str):
            raise ConfigError("directory", directory, "a directory path or null")
    except ConfigError as exc:
        raise FileError("run spec", source, f"{exc.field} is invalid", exc.allowed) from None
    return RunSpec(experiment, output, scenario, agent, seed, budget, directory=directory)


def _first_difference(old: Any, new: Any, where: str) -> tuple[str, Any, Any] | None:
    if isinstance(old, dict) and isinstance(new, dict):
        for key in sorted(set(old) | set(new), key=str):
            diff = _first_difference(old.get(key), new.get(key), f"{where}.{key}" if where else str(key))
            if diff is not None:
                return diff
        return None
    if isinstance(old, (list, tuple)) and isinstance(new, (list, tuple)):
        old, new = list(old), list(new)
    return None if old == new else (where, old, new)


def compare_runs(stored: RunSpec, spec: RunSpec) -> None:
    """Raise ConfigError unless ``spec`` is the same run as ``stored`` (a resume continues a run).

    Compared: the resolved config (every field), the agent and its full hyperparameters (defaults
    included), the run seed, the UE layout seed and the budget; the episode budget may only grow,
    and only with ``spec.extend``. The error names the first field that differs.
    """
    checks: list[tuple[str, Any, Any]] = [
        ("seed", stored.seed, spec.seed),
        ("scenario_seed", stored.scenario.scenario_seed, spec.scenario.scenario_seed),
        ("agent", stored.agent.name, spec.agent.name),
    ]
    for field_name, old, new in checks:
        if old != new:
            raise _differs(field_name, new, old)
    diff = _first_difference(
        stored.scenario.config(stored.seed).to_dict(), spec.scenario.config(spec.seed).to_dict(), ""
    )
    if diff is not None:
        raise _differs(diff[0], diff[2], diff[1])
    factory = registry.get(spec.agent.name)
    defaults = getattr(factory, "defaults", None) or {}
    old_params = {**defaults, **stored.agent.params}
    new_params = {**defaults, **spec.agent.params}
    diff = _first_difference(old_params, new_params, f"agents.{spec.agent.name}")
    if diff is not None:
        raise _differs(diff[0], diff[2], diff[1])
    for key in ("eval_episodes", "eval_every", "checkpoint_every"):
        old, new = getattr(stored.budget, key), getattr(spec.budget, key)
        if old != new:
            raise _differs(f"budget.{key}", new, old)
    if spec.episodes != stored.episodes:
        if not spec.extend:
            raise _differs(
                "episodes", spec.episodes, stored.episodes, " (--extend N continues a finished run)"
            )
        if spec.episodes < stored.episodes:
            raise ConfigError("--extend", spec.episodes, f"more than the run's {stored.episodes} episodes")
        if not (hasattr(factory, "checkpoint") and hasattr(factory, "restore")):
            raise ConfigError(
                "--extend",
                spec.episodes,
                f"a run of an agent that checkpoints ({spec.agent.name} would restart from zero)",
            )


def _differs(field_name: str, new: Any, old: Any, hint: str = "") -> ConfigError:
    return ConfigError(
        field_name,
        new,
        f"the run's own {old!r} (--resume continues the same run; use a new directory for another){hint}",
    )
