"""Agents with tuned hyperparameters: the shipped Optuna results as named, registered agents.

Each one is an existing agent whose defaults are its untuned defaults updated with a file of
``agents/configs/`` written by ``uavrl tune --ship`` (the file's header states the tuning budget:
trials, episodes per trial, layouts, seeds, date, command). Any key can still be overridden.
``untuned`` names the agent it was tuned from: where both are on a leaderboard page, the page pairs
their runs by layout and seed (``uavrl leaderboard``).
"""

from __future__ import annotations

from uavrl.agents.sb3_agents import DQNAgent, PPOAgent, load_defaults


class PPOTunedAgent(PPOAgent):
    """SB3 PPO with the hyperparameters of ``agents/configs/ppo_tuned.yaml`` (tuned on ``paper``)."""

    name = "ppo_tuned"
    untuned = "ppo"  # the leaderboard pairs the two by layout and seed
    defaults = {**load_defaults("ppo"), **load_defaults("ppo_tuned")}


class DQNTunedAgent(DQNAgent):
    """SB3 DQN with the hyperparameters of ``agents/configs/dqn_tuned.yaml`` (tuned on ``paper``)."""

    name = "dqn_tuned"
    untuned = "dqn"
    defaults = {**load_defaults("dqn"), **load_defaults("dqn_tuned")}


class PPOTunedGeneralizeAgent(PPOAgent):
    """SB3 PPO with the parameters of ``agents/configs/ppo_tuned_generalize.yaml`` (tuned on generalize-v1).

    Tuned on that task's training pool (a new layout every episode), scored on validation
    layouts held out of the pool; its evaluation layouts never seen.
    """

    name = "ppo_tuned_generalize"
    untuned = "ppo"
    tuned_for = "generalize-v1"  # not in the leaderboard's default agents
    defaults = {**load_defaults("ppo"), **load_defaults("ppo_tuned_generalize")}


class PPOTunedDisasterAgent(PPOAgent):
    """SB3 PPO with the parameters of ``agents/configs/ppo_tuned_disaster.yaml`` (tuned on disaster-v1).

    Tuned on that task's training layouts 0 and 1 (walking users, aftershocks and the energy
    battery at once); its evaluation layouts never seen.
    """

    name = "ppo_tuned_disaster"
    untuned = "ppo"
    tuned_for = "disaster-v1"
    defaults = {**load_defaults("ppo"), **load_defaults("ppo_tuned_disaster")}
