"""Learners that begin every episode at the circle centres: a warm start from the geometric answer.

``mec_hover`` flies each UAV to the centre of its cluster's minimal enclosing circle, at the best
altitude, and hovers. The agents here play exactly that approach at the start of every episode,
training and evaluation alike, and hand the UAVs to the learned policy once every UAV has
arrived (about 100 of the 300 steps on the built-in tasks). The policy learns only what to do
from there: the moves that improve on the centres, or how to hold them where hovering drains
the battery. It is residual policy learning (Silver et al. 2018; Johannink et al. 2019): a hand-written
controller plus learned corrections, here the correction following the controller in time
rather than added to its action.

This is a different question from the from-scratch learners': how much learning adds to the
geometric answer, not whether it finds one. The leaderboard keeps them on separate rows, and the
approach uses the baseline's privileged information (the clusters' centres) the same way
``mec_hover`` does. The approach steps count as environment steps of the run.

What SB3 sees: only the policy's steps. Its own TensorBoard tags (``tb/sb3``: episode length and
return) leave the approach out, while ``episodes.csv`` and the harness's tags count whole
episodes. SB3's schedules run over the budget the agent gives it, counted in whole episodes, so
they reach their end later than with ``ppo_tuned``/``dqn_tuned`` (the approach takes 79-107 of the
300 steps on the built-in tasks): on ``paper`` with a 20-episode budget, DQN's epsilon reached its
floor after 5 episodes against ``dqn_tuned``'s 3.

- ``ppo_from_centres``: ``ppo_tuned``'s hyperparameters and observation;
- ``dqn_from_centres``: ``dqn_tuned``'s;
- two named configurations of ``ppo_from_centres`` (parameter files, :mod:`uavrl.agents.variants`):
  ``ppo_from_centres_generalize``, with ``ppo_tuned_generalize``'s hyperparameters (tuned on
  ``generalize-v1`` without the warm start), and ``ppo_from_centres_voice``, with parameters tuned
  with the warm start on ``paper-voice-v1``'s training layouts
  (``agents/configs/ppo_from_centres_voice.yaml``; its header states the study).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from uavrl.agents.baselines import MECHoverAgent
from uavrl.agents.sb3_agents import DQNAgent, PPOAgent, load_defaults
from uavrl.agents.tracks import Track
from uavrl.agents.variants import CONFIG_DIR, read_params

from uavrl.engine.simulator import Simulator


class CentreApproach:
    """The approach to the circle centres: ``mec_hover``'s own plan and moves, played after each reset.

    The plan is ``mec_hover``'s (made again whenever the deployment changes, as that agent does).
    ``action(sim)`` is its joint action, or None once every UAV is at its target in this episode
    (from then on the learner acts, even if the world moves a UAV off it). ``play(sim)`` steps
    ``sim`` with those actions until the UAVs arrive or the episode ends.
    """

    def __init__(self) -> None:
        self.mec: MECHoverAgent | None = None  # planned at the first episode
        self._arrived = False

    def begin(self, sim: Simulator) -> None:
        """A new episode of ``sim`` (after its reset): plan again if the deployment is new."""
        if self.mec is None:
            self.mec = MECHoverAgent(sim)
        else:
            self.mec.reset_episode(sim)
        self._arrived = False

    def action(self, sim: Simulator) -> NDArray[np.int64] | None:
        """The approach's joint action (N,), or None once every UAV has arrived."""
        if self._arrived or self.mec is None:
            return None
        if (sim.positions == self.mec.targets).all():
            self._arrived = True
            return None
        return self.mec.act(None, sim)  # type: ignore[arg-type] - it reads the simulator only

    def play(self, sim: Simulator) -> None:
        """Begin the episode and fly the approach on ``sim`` until arrival or the episode's end."""
        self.begin(sim)
        while not sim.done:
            actions = self.action(sim)
            if actions is None:
                return
            sim.step(actions)


class _FromCentres:
    """Mixin for an SB3 agent: the approach before its policy, in training and in evaluation.

    The approach is ``mec_hover``'s plan, read from the simulator: a planning-track agent.
    """

    track: ClassVar[Track] = Track.PLANNING

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._eval_approach = CentreApproach()  # evaluation's; the VecEnv has its own

    def start_phase(self) -> Any:
        """The VecEnv's start phase: the approach, played after each training reset."""
        return CentreApproach().play

    def reset_episode(self, simulator: Simulator) -> None:
        """Evaluation: begin the approach of this episode."""
        self._eval_approach.begin(simulator)

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        """The approach's action until every UAV has arrived, then the policy's greedy action.

        The first step of every episode begins the approach again, so a loop that never calls
        :meth:`reset_episode` (or calls it before the reset) still plays it on every episode.
        """
        if simulator.stats.steps == 0:
            self.reset_episode(simulator)
        actions = self._eval_approach.action(simulator)
        if actions is not None:
            return actions
        return super().act(observation, simulator)  # type: ignore[misc]


def _tuned(agent: str, config: str) -> dict[str, Any]:
    """``agent``'s defaults with the hyperparameters of the shipped file ``config``."""
    return {**load_defaults(agent), **read_params(CONFIG_DIR / f"{config}.yaml", f"{config} parameter file")}


class PPOFromCentresAgent(_FromCentres, PPOAgent):
    """``ppo_tuned`` that begins every episode with ``mec_hover``'s approach to the circle centres."""

    name = "ppo_from_centres"
    untuned = None  # not paired with untuned PPO: it is not the same method with other parameters
    tuned_config = "ppo_tuned"  # the study behind its parameters, stated on the leaderboard page
    defaults = _tuned("ppo", "ppo_tuned")


class DQNFromCentresAgent(_FromCentres, DQNAgent):
    """``dqn_tuned`` that begins every episode with ``mec_hover``'s approach to the circle centres."""

    name = "dqn_from_centres"
    untuned = None
    tuned_config = "dqn_tuned"
    defaults = _tuned("dqn", "dqn_tuned")
