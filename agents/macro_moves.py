"""Multi-node moves for the batched learners: an action set with two strides, {1, k}, per direction.

Why: the reference placement of a static task sits 10-32 grid nodes (and 0.6-12 altitude levels)
from the circle centres, and the one-node steps between them serve no more UEs
(``python -m uavrl.experiments.placement_ascent``: on ``paper-rate-v1``'s training pool a
coordinate ascent of one-node moves climbs from 0.74 to 0.77 normalised, one of +-10-node moves to
0.96). A policy choosing one node a step must then find a whole 10-node move by chance, and a
per-step reward pays nothing along it.

The action set: the simulator's 7 actions (6 one-node moves and hovering), then the 6 moves again
with stride k (``macro_stride``): a stride-k action **flies the same one-node move for k engine
steps** (the simulator's own step each time: the UAV's speed, its travel time, its energy and every
step's service are what k one-node actions would give). While a UAV is committed it takes no
decision: its move is forced. The UAV transitions of every engine step count in the budget, as
always (an episode is as many engine steps as without the option).

Why this form and not a plain action repeat (every decision held k steps): the reference
placement is reached by long moves *and* a fine settle (the last node or level), so a repeat of
every action, hover included, would trade the long moves for the fine one; with both strides the
policy chooses, and its untrained policy still picks a one-node action with probability 7/13.

The learner's side (options in the semi-MDP sense, Sutton, Precup and Singh 1999):

- only the steps where a UAV is free (takes a decision) are PPO samples; the committed steps carry
  their rewards into the decision's advantage;
- the advantage is GAE(lambda) with lambda = 1 across a commitment (:func:`macro_gae`), so the
  critic's values at the committed states cancel and a decision's advantage is
  sum_{l<k} gamma^l r_{t+l} + gamma^k (V(s_{t+k}) + lambda A_{t+k}) - V(s_t): the option's
  discounted reward and the value where the next decision is taken;
- an episode's end clears every commitment of its deployment.

Greedy acting keeps the commitments between steps (``pure_act`` is off: an evaluation plays one
episode at a time, its commitments cleared at each reset).
"""

from __future__ import annotations

import torch

from uavrl.world.grid import HOVER

N_PRIMITIVE = HOVER + 1
"""The simulator's actions: FRONT, BACK, LEFT, RIGHT, UP, DOWN (0-5) and HOVER (6)."""
N_MOVES = HOVER
"""The one-node moves that have a stride-k twin (every action but HOVER)."""
N_MACRO_ACTIONS = N_PRIMITIVE + N_MOVES
"""The action set with both strides: 7 + 6 = 13."""


def primitive(action: torch.Tensor) -> torch.Tensor:
    """(...,) the simulator's action of each action of the two-stride set: 0-6 as they are, the
    stride-k move 7 + i as the one-node move i."""
    return torch.where(action >= N_PRIMITIVE, action - N_PRIMITIVE, action)


class Commitments:
    """Each UAV's remaining forced steps and the move it is committed to, over any (..., N) shape.

    ``stride`` k >= 2: a stride-k action is its first step now and k - 1 forced steps after it.
    """

    def __init__(self, stride: int, shape: tuple[int, ...]) -> None:
        if int(stride) < 2:
            raise ValueError(f"a stride below 2 is a one-node move: {stride}")
        self.stride = int(stride)
        self.left = torch.zeros(shape, dtype=torch.int64)  # forced steps still to fly
        self.move = torch.zeros(shape, dtype=torch.int64)  # the one-node move they fly

    def free(self) -> torch.Tensor:
        """(...,) whether each UAV takes a decision at the next step (bool)."""
        return self.left == 0

    def step(self, chosen: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The simulator's actions for this step given the policy's ``chosen`` actions (0-12), and
        which UAVs were free (their choice taken); a free UAV choosing a stride-k move commits to
        k - 1 more steps of it, a committed one flies its move and counts down."""
        free = self.left == 0
        executed = torch.where(free, primitive(chosen), self.move)
        start = free & (chosen >= N_PRIMITIVE)
        self.move = torch.where(start, executed, self.move)
        self.left = torch.where(start, self.stride - 1, torch.where(free, 0, self.left - 1))
        return executed, free

    def clear(self, rows: torch.Tensor) -> None:
        """Clear the commitments of the leading-axis rows where ``rows`` (a (B,) bool: the
        deployments whose episode just ended)."""
        self.left[rows] = 0

    def state(self) -> dict[str, torch.Tensor]:
        """The tensors a checkpoint keeps."""
        return {"left": self.left.clone(), "move": self.move.clone()}

    def load(self, state: dict[str, torch.Tensor]) -> None:
        """Put back what :meth:`state` gave."""
        self.left = state["left"].clone().to(torch.int64)
        self.move = state["move"].clone().to(torch.int64)


def macro_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_value: torch.Tensor,
    dones: torch.Tensor,
    free: torch.Tensor,
    next_free: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """GAE over (T, ...) engine steps where only the ``free`` steps are decisions: lambda is 1 from
    step t to t + 1 wherever step t + 1 is committed (``next_free``: whether the step after the
    rollout is free; both 0/1 floats of ``rewards``' dtype), so the values inside a commitment
    cancel. ``dones[t]`` = 1 where step t ended its episode (terminal, and the next step is a new
    episode's free one). Equal to
    :func:`uavrl.agents.ppo_batch.masked_gae` when every step is free."""
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(next_value)
    last = rewards.shape[0] - 1
    for t in reversed(range(rewards.shape[0])):
        alive = 1.0 - dones[t]
        following = next_value if t == last else values[t + 1]
        following_free = next_free if t == last else free[t + 1]
        step_lam = 1.0 - (1.0 - lam) * following_free  # lam before a free step, 1 before a forced one
        delta = rewards[t] + gamma * following * alive - values[t]
        running = delta + gamma * step_lam * alive * running
        advantages[t] = running
    return advantages
