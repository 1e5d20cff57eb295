"""Agents: the paper's tabular Q-learning, SB3 DQN and PPO, non-learning baselines, a registry."""

from uavrl.agents.base import Agent, EpisodeRecord, run_episode
from uavrl.agents.registry import available, get, make, make_direct, make_for_training, register

__all__ = [
    "Agent",
    "EpisodeRecord",
    "available",
    "get",
    "make",
    "make_direct",
    "make_for_training",
    "register",
    "run_episode",
]
