"""The search space of every tunable agent for ``uavrl tune`` (as Optuna ``suggest_*`` calls), and
a stand-in trial that answers each with its first choice."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from uavrl.core.errors import ConfigError

Sampler = Callable[[Any], dict[str, Any]]


def _ppo(trial: Any) -> dict[str, Any]:
    arch = trial.suggest_categorical("net_arch", ["64x64", "128x128"])
    return {
        "observation": trial.suggest_categorical("observation", ["position", "rich", "local"]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "n_steps": trial.suggest_categorical("n_steps", [64, 128, 256]),
        "batch_size": trial.suggest_categorical("batch_size", [64, 128, 256]),
        "n_epochs": trial.suggest_categorical("n_epochs", [4, 10]),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.99]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "net_arch": [int(u) for u in arch.split("x")],
    }


def _dqn(trial: Any) -> dict[str, Any]:
    arch = trial.suggest_categorical("net_arch", ["64x64", "128x128"])
    return {
        "observation": trial.suggest_categorical("observation", ["position", "rich", "local"]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.99]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.1, 0.6),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.01, 0.1),
        "target_update_interval": trial.suggest_categorical("target_update_interval", [500, 2000, 10000]),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4, 8]),
        "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128]),
        "learning_starts": trial.suggest_categorical("learning_starts", [100, 1000]),
        "net_arch": [int(u) for u in arch.split("x")],
    }


def _mappo(trial: Any) -> dict[str, Any]:
    return {
        "observation": trial.suggest_categorical("observation", ["rich", "local"]),
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.9, 0.95, 0.99]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "update_epochs": trial.suggest_categorical("update_epochs", [4, 10]),
        "hidden": trial.suggest_categorical("hidden", [64, 128]),
        "reward": trial.suggest_categorical("reward", ["own", "team"]),
    }


def _ppo_batch(trial: Any) -> dict[str, Any]:
    """The batched PPO's (agents/ppo_batch.py; ``mappo_batch`` is it with ``critic: central``, so
    the critic is not searched): the update, its step size and schedule, exploration, the return's
    horizon and whose reward a UAV learns from."""
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 3e-3, log=True),
        "anneal_lr": trial.suggest_categorical("anneal_lr", [True, False]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 0.05, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.99, 0.995]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_coef": trial.suggest_categorical("clip_coef", [0.1, 0.2, 0.3]),
        "update_epochs": trial.suggest_categorical("update_epochs", [2, 4, 8]),
        "minibatches": trial.suggest_categorical("minibatches", [4, 8]),
        "hidden": trial.suggest_categorical("hidden", [64, 128]),
        "reward": trial.suggest_categorical("reward", ["own", "team"]),
    }


def _cem(trial: Any) -> dict[str, Any]:
    return {
        "population": trial.suggest_categorical("population", [25, 50, 100, 200]),
        "elite_frac": trial.suggest_float("elite_frac", 0.02, 0.3, log=True),
        "sigma_init": trial.suggest_float("sigma_init", 0.1, 1.0),
        "sigma_min": trial.suggest_float("sigma_min", 0.1, 2.0, log=True),
        "smoothing": trial.suggest_float("smoothing", 0.3, 1.0),
    }


SEARCH_SPACES: dict[str, Sampler] = {
    "ppo": _ppo,
    "dqn": _dqn,
    "mappo": _mappo,
    # the warm-started learners (agents/centre_start.py): the same spaces, trained from the centres
    "ppo_from_centres": _ppo,
    "dqn_from_centres": _dqn,
    "cem_placement": _cem,  # agents/cem_placement.py: the cross-entropy search's own parameters
    "ppo_batch": _ppo_batch,  # and mappo_batch, a shipped configuration of it
}
"""The search space of every tunable agent (as Optuna ``suggest_*`` calls)."""


def search_space(agent: str) -> Sampler:
    """The search space of ``agent``: its own, or for a shipped configuration (``ppo_tuned``) its
    agent's; ConfigError naming ``--agent`` for an agent without one."""
    from uavrl.agents import variants

    name, seen = agent, {agent}
    while name not in SEARCH_SPACES:
        shipped = variants.shipped().get(name)
        if shipped is None or shipped.agent in seen:
            raise ConfigError(
                "--agent",
                agent,
                "one of: " + ", ".join(sorted(SEARCH_SPACES)) + ", or a shipped configuration of one",
            )
        name = shipped.agent
        seen.add(name)
    return SEARCH_SPACES[name]


class FirstTrial:
    """A stand-in for an Optuna trial that answers every ``suggest_*`` with its first choice (or its
    low end): the keys a search space sets, and one valid point of it, without a study."""

    def suggest_categorical(self, name: str, choices: Any) -> Any:
        return choices[0]

    def suggest_float(self, name: str, low: float, high: float, **_: Any) -> float:
        return low

    def suggest_int(self, name: str, low: int, high: int, **_: Any) -> int:
        return low
