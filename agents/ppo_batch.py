"""PPO on the batched engine, written the CleanRL way: one file, the algorithm top to bottom.

One policy shared by every UAV (parameter sharing) on the ``ego`` observation
(:mod:`uavrl.engine.ego`: per-UAV, the same size for any number of UAVs and any layout), so a policy
trained on one layout acts on any other, with any number of UAVs.

- **Rollout**: ``rollout_steps`` joint steps of ``n_envs`` = B deployments stepped together by
  :class:`uavrl.engine.batched.BatchedSimulator` (copies of the training deployment, or on a
  ``per-episode`` task copy b on the pool's layout b mod P, or a new layout per episode when
  the pool is larger than B), each restarting by itself when its
  episode ends. Every step is one actor call for all B x N UAVs and one compiled observation call
  (:func:`uavrl.engine.ego_batches.ego_batch`); the buffers (steps, B, N, ...) are allocated once and reused.
  The critic's values of the rollout are one call over all its (steps, B, N) observations after
  it, on the update's side (the per-step calls' values bit for bit at the studies' batch of
  32 x 8 UAVs; at a few dozen rows a step float32's last bit may differ).
- **Advantages**: one done-masked GAE(lambda) over (steps, B, N). An episode's end is terminal
  for success and for a spent battery alike: the battery left (and the time since the world last
  changed) is in the observation, so a battery-out is a state of the problem, not a time limit.
- **Update**: ``update_epochs`` epochs of clipped PPO over ``minibatches`` minibatches of the
  flat (steps x B x N) batch, advantages normalised per minibatch, clipped value loss, entropy
  bonus, gradient clipping (CleanRL's ``ppo.py``).
- **critic: central** (MAPPO, Yu et al. 2022): the critic sees the UAV's own observation and
  the mean of every UAV's observation in its deployment (still one size for any N: centralised
  training, decentralised execution; acting needs the actor alone). ``critic: local``: the
  critic sees the UAV's observation only (independent PPO with shared parameters).
- **reward: own** (each UAV's r_n, the paper's), **team** (r_sys for every UAV) or
  **difference** (each UAV's d_n = min(1, (S - S_{-n}) / M_total_n) - 1, S the UEs served and
  S_{-n} those served without UAV n: its own M_n less what its interference costs the others,
  :mod:`uavrl.engine.difference`, compiled over the batch); **reward_mix** m in [0, 1] (default
  0) blends in the team's mean: (1 - m) x that reward + m x r_sys / N; plus
  ``reward_offset`` per UAV and step (default 0). The paper's r_n = min(1, M_n / M_total_n) - 1 is
  never positive, so a learner on it gains by ending its episode early: on a task whose battery
  can run out it learns to spend it. With ``reward_offset: 1`` the own reward is
  min(1, M_n / M_total_n), whose sum over an episode divided by N x horizon is exactly the
  ``service_time`` metric (:func:`uavrl.engine.episode.service_time`): the training return then
  is the task's metric, and staying in the air is worth what it is worth there.

**observation: ego_fine** (default ``ego``): the ``ego`` features and the UAV's finer view
(:mod:`uavrl.engine.ego_fine`: centroids of its own, served and unserved UEs, a coarse map of the
UEs it serves, a fine 8 x 8 map of 100 m cells on ``paper``), 294 features instead of 71.

**centre_radius** (in (0, sqrt(2)]: a warm start that stays on the learning track): wherever a UAV is farther
than ``centre_radius`` x its area's radius from its area's centre (the ``ego`` observation's own
offset, features 0-1, from the area the task publishes), its action is the move that closes the
larger of its two offsets to the centre (``mec_hover``'s move rule) instead of the network's;
inside, the network acts. The rule is part of the actor (:class:`ActorRules`: its forced logits
make the move's probability 1), so the rollout, the PPO ratio (1, no gradient) and the greedy
evaluation all see the same policy, which reads nothing but its observation. Default 0: off.

**centre_prior** c >= 0 (default 0: off): a residual policy on the circle centres' rule. The
actor's logits are the network's plus c on the action of ``mec_hover``'s move rule read from the
observation (:func:`centre_rule`: the move closing the larger of the two offsets to the area's
centre until both are within ``CENTRE_TOL`` area radii, then down to the lowest level, then
hovering), a fixed term with no parameters; so the untrained greedy policy (the network's logits
about 0.01) flies every UAV to its area's centre, descends and hovers there, and the
network leaves that rule only where it learns a margin above c. It reads nothing but the
observation (learning track).

**centre_settle** s in [0, 1] (default 1: off; only with ``centre_prior``): where a UAV is within
``CENTRE_TOL`` of its area's centre (where the rule descends to the floor and hovers) the prior on
the rule's action is s x c instead of c (**settle_radius** w, default ``CENTRE_TOL``: within w area
radii on both axes instead, so a UAV may settle anywhere in that square around the centre,
a residual over the hover point): the flight to the centre keeps the strong prior, the
choice made there (the altitude: the circle centres put a UAV above the floor where the coordinate
ascent pays, e.g. level 9 of 21 on a ``generalize-v1`` pool layout, which the observation-only
rule cannot know) is left mostly to the network. The untrained greedy policy is still the rule
for any s x c above the network's initial logits (about 0.01).

**prior_kl** beta >= 0 (default 0: off; only with ``centre_prior``): the update's loss adds
beta x KL(pi || pi_0), the mean over the minibatch of the actor's divergence from the rules'
own policy pi_0 (:meth:`ActorRules.rules_alone`: the actor's output with the network's logits all
0, with ``centre_prior`` c alone e^c / (e^c + 6) on the rule's action), so the fine-tuning keeps the
residual near the rule except where the advantages pay for leaving it (the KL anchor of a
fine-tuned policy to its reference). At 0 the term is not computed: every number is as before.

**shaping** k >= 0 (default 0: off): potential-based shaping read from the observation alone
(:mod:`uavrl.agents.shaping`): each step's reward gains k x (gamma Phi(o') - Phi(o)), Phi minus
the distance-weighted mass of the UAV's own cluster's unserved UEs in its ``ego`` map, 0 at an
episode's end, so the optimal policy is unchanged (Ng et al. 1999) and a UAV is paid for moving
towards its unserved UEs before any of them is served. Added after ``reward_mix`` and
``reward_offset``; the rollout buffers' rewards hold it, the episodes' recorded returns do not.

**hover_bias** b >= 0 (default 0: off): the actor's output layer starts with b added to its
hovering logit (a learnable bias like any other, so training can take it back), so the untrained
greedy policy hovers wherever the network acts. With ``centre_radius`` r the untrained greedy
policy is then the circle centres' move rule that stops r area radii from the centre: a residual
start, from which a UAV leaves the centre only where the training return pays for it.

**hold: move** (default ``hover``): the actor never holds still; hovering (and a vertical move into
the altitude bounds) gives its probability to the move towards the area's centre, so a UAV holds a
place by moving back and forth. For the rotary-wing battery of ``energy-v1`` / ``disaster-v1``,
where level flight at 5 m/s draws less power than hovering: a greedy policy trained there chose
hovering or a descent (charged as hovering) on 55-76% of its steps and ran dry at step 260 of 300.

**precision: bf16** (default ``fp32``): in training (the rollout's actor and critic calls and the
update) every layer but the output layer runs under bfloat16 autocast, the output layers in float32
on float32 activations; the greedy policy (:meth:`act`, evaluation) stays float32. The update is
bound by its float32 matrix products (MKL's, about 56 GFLOP/s a core on the AMD EPYC this was
measured on, where oneDNN's bfloat16 kernels ran the same shapes at about 225 GFLOP/s); its
learning is measured beside float32's in ``docs/learners/batched-ppo.md``.

**macro_stride** k (default 0: off; 2 to 64): the action set gains a stride-k twin of each of the 6
one-node moves (13 actions, :mod:`uavrl.agents.macro_moves`). A stride-k action flies its one-node
move for k engine steps (the simulator's own steps: speed, travel time, energy and each step's
service unchanged; every engine step's UAV transitions count in the budget), the UAV taking no
decision meanwhile; only the free steps are PPO samples, and the advantage is GAE with lambda 1
across a commitment (the option's discounted reward, then the value where the next decision is
taken). Why both strides rather than repeating every action k times: the placements the circle
centres leave are 10-32 nodes from the reference one, and the one-node steps between them serve no
more UEs, but the last node or level still matters, so the policy keeps both. Greedy acting keeps
the commitments between steps (``pure_act`` is off with the option; reset at each episode). At 0
nothing of it exists: every default number is as before (hashed in ``tests/test_macro_moves.py``).

Threads: the simulator's B axis and the observations run on numba's threads (the machine's cores);
the networks on ``torch_threads`` (default 1). On 2 cores, 2 torch threads beside numba's 2 made
one actor call over 64 x 8 UAVs 48 ms instead of 0.7 ms (the two pools oversubscribe the cores),
so torch keeps one thread and the batch keeps both cores.

**pipeline: true** (default ``false``): the rollout of iteration k + 1 runs on a second thread while
the update of iteration k runs (the simulator's and the observation's compiled kernels and torch's
operators release the GIL, so the two overlap on two cores). The rollout acts with a copy of the
networks taken before the update (the behaviour policy, one update stale) and stores that copy's
log-probabilities; that copy's critic (kept as ``collector`` once the behaviour copies move on)
gives the rollout's values and bootstrap value in one call on the update's thread, beside the next
rollout, so the PPO ratio pi_new / pi_behaviour is exact for the data collected, and the clipped
value loss is anchored at the values of the critic the data was collected with. Two rollout
buffers alternate (one filled while the other trains); the rollout draws its
random numbers from its own ``torch.Generator`` (seeded from the agent's seed), the update from
the agent's, so a pipelined run is deterministic for a seed whatever the threads' interleaving.
The first call collects one rollout before its update starts; each call returns the episodes of
the rollouts that ended in it. With ``pipeline: false`` nothing of this exists and every number is
the same as before the option.

**rollout_threads** k >= 0 (default 0: numba's own count, the machine's cores; only with
``pipeline``): the pipelined rollout's thread runs the batch's compiled step and observation on
k of numba's threads. Beside the update's thread, numba's two threads on 2 cores make three busy
threads on two cores, and a parallel step waits for whichever of its shares was descheduled; with
k = 1 the rollout keeps one core and the update the other. The copies are the same whatever
share of the threads steps them, so every number is the same for any k.

Reproducibility: every random number (the batch's episode seeds, the action samples, the
minibatch orders) comes from one ``torch.Generator`` seeded by the agent's seed. A checkpoint
holds the networks, the optimiser, the generator, the B deployments mid-episode and the last
observation, as tensors only (``torch.save``, read back with ``weights_only=True``: no pickled
objects), and the counters as JSON; a resumed run equals the uninterrupted one.

Defaults: CleanRL's PPO values except a learning rate of 1e-3 and 32 steps of 32 deployments per
rollout, from two probe runs on ``paper-voice-v1`` (training layout 0, seed 0, 640 episodes):
greedy final coverage 0.73 with these, 0.34 with 64 deployments and 2 epochs (half the updates
per transition); not a tuning study. The update is 4 epochs of 4 minibatches. 1 epoch of 16 (the
same 16 gradient steps per rollout, each on a quarter of the samples: a quarter of the update's
arithmetic) was tried on ``paper-voice-v1`` layouts 1002-1007 x seeds 0, 1 (trained on each layout,
320 episodes): level at 160 episodes, below at 320 (paired difference -0.038, 95% CI [-0.078,
+0.003], ahead on 3 of 12; -0.073 [-0.132, -0.018] on layouts 1005-1007), so it is not the
default; hidden 32 on top of it was further below (``docs/learners/batched-ppo.md``).

Episodes straddle rollouts, and one rollout may finish up to B of them: the base class records
them up to the budget and holds the rest for the next ``learn`` call (see
:mod:`uavrl.agents.base`), so ``--episodes 4`` records 4 episodes, although the rollout that
finished them trained on every copy's.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, ClassVar

import numba
import numpy as np
import torch
from torch import nn
from uavrl.agents.base import Agent, Finished
from uavrl.agents.env_view import training_batch
from uavrl.agents.macro_moves import N_MACRO_ACTIONS, Commitments, macro_gae
from uavrl.agents.mappo import PPO_UPDATE_CHECKS, FastTanh, mlp  # one CleanRL PPO for both
from uavrl.agents.shaping import shaping_term
from uavrl.agents.torch_files import (
    checked_counts,
    checked_tensor,
    load_network,
    read_checkpoint,
    save_network,
    write_checkpoint,
)

from uavrl.core.checks import Flag
from uavrl.core.config import Choice, Number
from uavrl.core.errors import ConfigError
from uavrl.engine.observation import FEATURES
from uavrl.engine.simulator import N_ACTIONS, EpisodeStats, Simulator
from uavrl.world.grid import BACK, DOWN, FRONT, HOVER, LEFT, RIGHT, UP

PIPELINE_SEED_OFFSET = 0x5EED
"""The pipelined rollout's generator is seeded with the agent's seed plus this."""
FORCED_LOGIT = 1.0e4
"""How far below the forced move :class:`ActorRules` puts every other action's logit."""

CENTRE_TOL = 0.02
"""|offset| (area radii, both axes) within which :func:`centre_rule` hovers: about one 20 m node
at the 1,100-1,900 m area radii of ``paper``'s 8-UAV layouts (a move is 0.01-0.02 of a radius)."""


def towards_centre(obs: torch.Tensor) -> torch.Tensor:
    """(...,) each UAV's horizontal move closing the larger of its two offsets to its area's centre
    (the ``ego`` observation's features 0-1; ``mec_hover``'s move rule)."""
    ox, oy = obs[..., 0], obs[..., 1]  # (x - centre) / area radius, clipped to [-1, 1]
    move_x = torch.where(ox > 0, LEFT, RIGHT)
    move_y = torch.where(oy > 0, BACK, FRONT)
    return torch.where(ox.abs() >= oy.abs(), move_x, move_y)


def at_centre(obs: torch.Tensor, tol: float = CENTRE_TOL) -> torch.Tensor:
    """(...,) whether both offsets to the area's centre (features 0-1) are within ``tol`` area
    radii (default ``CENTRE_TOL``: where :func:`centre_rule` descends and hovers)."""
    return torch.maximum(obs[..., 0].abs(), obs[..., 1].abs()) <= tol


def centre_rule(obs: torch.Tensor, single_level: bool = False) -> torch.Tensor:
    """(...,) the circle centres' action read from the observation: :func:`towards_centre` until
    both offsets to the area's centre are within ``CENTRE_TOL`` area radii, then DOWN to the
    lowest altitude level (the altitude feature 2 at -1; never with ``single_level``, one level),
    then HOVER. The lowest level is where ``mec_hover``'s coordinate ascent put 7 of the 8 UAVs
    of a ``paper`` 8-UAV layout (generalize-v1 pool layout 47, the other one level up); a UAV is
    deployed at any level."""
    near = at_centre(obs)
    if single_level:
        settled = torch.full_like(near, HOVER, dtype=torch.int64)
    else:
        settled = torch.where(obs[..., 2] > -1.0 + 1e-6, DOWN, HOVER)
    return torch.where(near, settled, towards_centre(obs))


def prior_kl(logp: torch.Tensor, prior_logp: torch.Tensor) -> torch.Tensor:
    """(...,) KL(pi || pi_0) = sum_a pi(a) (log pi(a) - log pi_0(a)) in nats, from the two
    policies' log-probabilities over the last axis; an action neither can take (both at
    ``-FORCED_LOGIT`` or below) adds 0."""
    return (logp.exp() * (logp - prior_logp)).sum(dim=-1)


def mlp_forward(net: nn.Sequential, x: torch.Tensor, bf16: bool = False) -> torch.Tensor:
    """``net``'s layers on ``x``; with ``bf16`` every layer but the last under bfloat16 autocast
    (matrix products in bfloat16, accumulated in float32: oneDNN's kernels, about 4x float32's
    rate on a CPU with AVX-512 BF16) and the output layer in float32 on the float32 hidden
    activations, so logits and values keep float32 resolution."""
    if not bf16:
        return nn.Sequential.forward(net, x)
    layers = list(net)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        for layer in layers[:-1]:
            x = layer(x)
    return layers[-1](x.float())


class ActorRules(nn.Sequential):
    """The actor network with two optional rules that read nothing but the observation; the same
    parameters (and file keys) as the network alone. Its output is log-probabilities.

    - ``prior`` > 0 (``centre_prior``): ``prior`` is added to the logit of :func:`centre_rule`'s
      action before anything else (``prior`` x ``settle`` where the UAV is :func:`at_centre`);
    - ``radius`` > 0 (``centre_radius``): a UAV farther than ``radius`` x its area's radius from
      the area's centre flies towards it (:func:`towards_centre`), with probability 1;
    - ``keep_moving`` (``hold: move``): the actions that leave a UAV where it is (hovering, and a
      vertical move into the altitude bounds, read from the altitude feature 2; with
      ``single_level``, a grid of one altitude level, where feature 2 is 0 and both vertical
      moves are always blocked, UP and DOWN too) give their
      probability to the move towards the centre, so the policy never holds still: where level
      flight draws less power than hovering (the rotary-wing battery at 5 m/s,
      docs/dynamics.md) a UAV holds a place by moving back and forth instead. A horizontal move
      blocked by the area's edge or another UAV is still a hover (the observation cannot tell).
    """

    def __init__(
        self,
        net: nn.Sequential,
        radius: float = 0.0,
        keep_moving: bool = False,
        single_level: bool = False,
        prior: float = 0.0,
        settle: float = 1.0,
        settle_radius: float = CENTRE_TOL,
    ) -> None:
        super().__init__(*net)
        self.prior = float(prior)
        self.settle = float(settle)
        self.settle_radius = float(settle_radius)
        self.radius = float(radius)
        self.keep_moving = bool(keep_moving)
        self.single_level = bool(single_level)

    def forward(self, obs: torch.Tensor, bf16: bool = False) -> torch.Tensor:  # noqa: D102 (nn.Module's)
        return self.rules(mlp_forward(self, obs, bf16), obs)

    def rules_alone(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., A) the log-probabilities of the rules with the network's logits all 0: the policy
        ``prior_kl`` anchors the actor to (with ``centre_prior`` c alone: c on the rule's action,
        log-probability c - log(e^c + A - 1) there and -log(e^c + A - 1) elsewhere)."""
        return self.rules(torch.zeros((*obs.shape[:-1], self[-1].out_features), dtype=obs.dtype), obs)

    def rules(self, logits: torch.Tensor, obs: torch.Tensor) -> torch.Tensor:
        """(..., A) the log-probabilities of the network's ``logits`` with the rules applied."""
        if self.prior > 0:  # the residual on the circle centres' rule (``centre_prior``)
            rule = nn.functional.one_hot(centre_rule(obs, self.single_level), logits.shape[-1])
            rule = rule.to(logits.dtype)
            if self.settle != 1.0:  # ``centre_settle``: a weaker prior where the rule settles
                near = at_centre(obs, self.settle_radius)
                weight = torch.where(near, self.prior * self.settle, self.prior)
                logits = logits + weight[..., None].to(logits.dtype) * rule
            else:
                logits = logits + self.prior * rule
        logp = torch.log_softmax(logits, dim=-1)
        move = towards_centre(obs)
        target = nn.functional.one_hot(move, logp.shape[-1]).bool()
        if self.keep_moving:
            alt = obs[..., 2]  # 2 iz / (L - 1) - 1
            held = torch.zeros_like(target)
            held[..., HOVER] = True
            held[..., DOWN] = True if self.single_level else alt <= -1.0 + 1e-6
            held[..., UP] = True if self.single_level else alt >= 1.0 - 1e-6
            mass = torch.logsumexp(torch.where(held, logp, -torch.inf), dim=-1, keepdim=True)
            merged = torch.logaddexp(logp, mass)
            logp = torch.where(target, merged, torch.where(held, -FORCED_LOGIT, logp))
        if self.radius > 0:
            outside = (obs[..., 0] ** 2 + obs[..., 1] ** 2) > self.radius * self.radius
            forced = (target.to(logp.dtype) - 1.0) * FORCED_LOGIT
            logp = torch.where(outside[..., None], forced, logp)
        return logp


def observe_into(batch: Any, mode: str, dst: torch.Tensor) -> None:
    """The batch's observations now (``mode``) written into ``dst``, a (B, N, F) float32 buffer of
    the agent's: by the batch's own compiled call where it offers one (``observations_into``: the
    world writes into the agent's array and keeps nothing of it), else a copy of what it lends."""
    into = getattr(batch, "observations_into", None)
    out = dst.numpy()
    if into is not None and out.flags.c_contiguous:
        into(mode, out)
    else:
        out[...] = batch.observations(mode)  # a copy (lent read-only)


class Background:
    """``fn(*args)`` on a thread of its own, started at once; :meth:`result` joins it and returns
    its value or raises its exception. The thread runs torch on ``torch_threads`` threads (torch's
    thread count is per thread under OpenMP: a new thread would otherwise take every core) and,
    where ``numba_threads`` > 0, the compiled batch on that many of numba's threads (numba's count
    is per thread too; 0: numba's own count)."""

    def __init__(self, fn: Callable[..., Any], arg: Any, torch_threads: int, numba_threads: int = 0) -> None:
        self._value: Any = None
        self._error: BaseException | None = None

        def run() -> None:
            try:
                torch.set_num_threads(torch_threads)
                if numba_threads > 0:
                    numba.set_num_threads(min(numba_threads, numba.config.NUMBA_NUM_THREADS))
                self._value = fn(arg)
            except BaseException as exc:  # noqa: BLE001 - raised again by result()
                self._error = exc

        self._thread = threading.Thread(target=run, name="ppo_batch-rollout", daemon=True)
        self._thread.start()

    def result(self) -> Any:
        """Wait for the thread; its return value (or its exception, raised here)."""
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value


def masked_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_value: torch.Tensor,
    dones: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """GAE(lambda) over (T, ...) samples; ``dones[t]`` = 1 where step t ended its episode.

    An episode's end is terminal: nothing is bootstrapped across it and the advantage does not
    run into the next episode. ``next_value`` is V of the observation after the last step.
    """
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(next_value)
    for t in reversed(range(rewards.shape[0])):
        alive = 1.0 - dones[t]
        following = next_value if t == rewards.shape[0] - 1 else values[t + 1]
        delta = rewards[t] + gamma * following * alive - values[t]
        running = delta + gamma * lam * alive * running
        advantages[t] = running
    return advantages


class PPOBatchAgent(Agent):
    """PPO (or MAPPO with ``critic: central``) with one policy for every UAV, on the batch."""

    name = "ppo_batch"
    pure_act = True  # act: the greedy action of the network, nothing kept between calls
    observation_mode = "ego"
    file_suffix = ".pt"
    any_n_uavs: ClassVar[bool] = True  # the saved policy acts on any number of UAVs
    defaults: ClassVar[dict[str, Any]] = {
        "n_envs": 32,
        "rollout_steps": 32,
        "hidden": 64,
        "learning_rate": 1.0e-3,
        "anneal_lr": True,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "update_epochs": 4,
        "minibatches": 4,
        "clip_coef": 0.2,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "critic": "local",
        "reward": "own",
        "reward_offset": 0.0,
        "reward_mix": 0.0,
        "observation": "ego",
        "centre_radius": 0.0,
        "hover_bias": 0.0,
        "centre_prior": 0.0,
        "prior_kl": 0.0,
        "shaping": 0.0,
        "centre_settle": 1.0,
        "settle_radius": CENTRE_TOL,
        "hold": "hover",
        "precision": "fp32",
        "torch_threads": 1,
        "pipeline": False,
        "rollout_threads": 0,
        "macro_stride": 0,
    }
    param_checks: ClassVar[dict[str, Any]] = {
        **PPO_UPDATE_CHECKS,
        "rollout_steps": Number(1, 100_000, integer=True),
        "critic": Choice(("local", "central")),
        "reward": Choice(("own", "team", "difference")),
        "reward_mix": Number(0.0, 1.0),
        "observation": Choice(("ego", "ego_fine")),
        "reward_offset": Number(-100.0, 100.0),
        # offsets are clipped to [-1, 1], so no UAV is ever farther than sqrt(2) area radii out
        "centre_radius": Number(0.0, float(np.sqrt(2.0))),
        "hover_bias": Number(0.0, 50.0),
        "centre_prior": Number(0.0, 50.0),
        "prior_kl": Number(0.0, 100.0),
        "shaping": Number(0.0, 100.0),
        "centre_settle": Number(0.0, 1.0),
        "settle_radius": Number(0.0, 1.0),
        "hold": Choice(("hover", "move")),
        "precision": Choice(("fp32", "bf16")),
        "pipeline": Flag(),
        "rollout_threads": Number(0, 256, integer=True),
        "macro_stride": Number(0, 64, integer=True),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        p = self.params
        torch.set_num_threads(int(p["torch_threads"]))
        torch.manual_seed(self.seed)  # only the initial weights draw from the global RNG
        self.observation_mode = str(p["observation"])  # what evaluation hands act()
        self.n_features = FEATURES[self.observation_mode]
        hidden, f = int(p["hidden"]), self.n_features
        self.central = p["critic"] == "central"
        self.bf16 = p["precision"] == "bf16"
        self.macro_stride = int(p["macro_stride"])
        if self.macro_stride == 1:  # a stride of one node is the one-node move itself
            raise ConfigError(f"agents.{self.name}.macro_stride", 1, "0 (off) or 2 to 64")
        if int(p["rollout_threads"]) and not p["pipeline"]:  # only the pipelined rollout reads it
            raise ConfigError(
                f"agents.{self.name}.rollout_threads", p["rollout_threads"], "0 unless pipeline: true"
            )
        n_actions = N_MACRO_ACTIONS if self.macro_stride else N_ACTIONS
        self.commit: Commitments | None = None  # training's commitments (macro_stride), per copy and UAV
        self._act_commit: Commitments | None = None  # greedy acting's, cleared at each reset
        if self.macro_stride:  # act keeps the commitments between steps: not a pure function
            self.pure_act = False
        self.actor = mlp(f, hidden, n_actions, out_std=0.01, activation=FastTanh)
        if float(p["hover_bias"]) > 0:  # after the weights' draws: the default's weights unchanged
            with torch.no_grad():
                self.actor[-1].bias[HOVER] += float(p["hover_bias"])
        prior = float(p["centre_prior"])
        self.prior_kl = float(p["prior_kl"])
        if self.prior_kl > 0 and prior <= 0:  # the anchor is the rule's policy: there must be one
            raise ConfigError(f"agents.{self.name}.prior_kl", self.prior_kl, "0 unless centre_prior > 0")
        settle = float(p["centre_settle"])
        if settle != 1.0 and prior <= 0:
            raise ConfigError(f"agents.{self.name}.centre_settle", settle, "1 unless centre_prior > 0")
        settle_radius = float(p["settle_radius"])
        if settle_radius != CENTRE_TOL and settle == 1.0:  # it would change nothing
            raise ConfigError(
                f"agents.{self.name}.settle_radius", settle_radius, f"{CENTRE_TOL} unless centre_settle < 1"
            )
        if float(p["centre_radius"]) > 0 or p["hold"] == "move" or prior > 0:
            single = simulator.grid.n_levels == 1  # the task's grid: no vertical move ever goes
            move = p["hold"] == "move"
            self.actor = ActorRules(
                self.actor, float(p["centre_radius"]), move, single, prior, settle, settle_radius
            )
        self.critic = mlp(2 * f if self.central else f, hidden, 1, out_std=1.0, activation=FastTanh)
        self.params_list = [*self.actor.parameters(), *self.critic.parameters()]
        # fused: one kernel for every parameter's Adam step instead of a dozen small ops each
        self.optimizer = torch.optim.Adam(
            self.params_list, lr=float(p["learning_rate"]), eps=1e-5, fused=True
        )
        self.generator = torch.Generator().manual_seed(self.seed)
        self.batch: Any = None  # built at the first learn() (evaluation never needs it)
        self._obs: torch.Tensor | None = None  # (B, N, F) the batch's observation now
        self.updates = 0
        # wall-clock (s) of each part of training, for uavrl bench --learners' shares ("wait": the
        # pipelined update's wait for the rollout beside it)
        self.timing = {"simulator": 0.0, "observation": 0.0, "inference": 0.0, "update": 0.0, "wait": 0.0}
        self.pipeline = bool(p["pipeline"])
        if self.pipeline:  # the behaviour networks and the rollout's own random numbers
            self.behaviour = (copy.deepcopy(self.actor), copy.deepcopy(self.critic))
            # the critic that collected the rollout being trained (the behaviour copies have moved
            # on to the next one): its values are computed beside the next rollout
            self.collector = copy.deepcopy(self.critic)
            for q in (
                *self.behaviour[0].parameters(),
                *self.behaviour[1].parameters(),
                *self.collector.parameters(),
            ):
                q.requires_grad_(False)
            self.rollout_generator = torch.Generator().manual_seed(self.seed + PIPELINE_SEED_OFFSET)
        self._pending: int | None = None  # pipeline: the buffer whose rollout waits for its update
        self._values_due = False  # pipeline: the pending rollout's values are not computed yet

    def _policy(self, obs: torch.Tensor, actor: nn.Sequential | None = None) -> torch.Tensor:
        """The actor's output in training (``precision: bf16``: its hidden layers in bfloat16);
        ``actor``: another copy of it (the pipeline's behaviour policy)."""
        actor = self.actor if actor is None else actor
        if isinstance(actor, ActorRules):
            return actor(obs, self.bf16)
        return mlp_forward(actor, obs, self.bf16)

    def _value(self, critic_in: torch.Tensor, critic: nn.Sequential | None = None) -> torch.Tensor:
        """The critic's output in training (``precision: bf16``: its hidden layers in bfloat16)."""
        return mlp_forward(self.critic if critic is None else critic, critic_in, self.bf16)

    # -- acting ---------------------------------------------------------------------------------
    def act(self, observation: np.ndarray, simulator: Simulator) -> np.ndarray:
        """The greedy joint action: each UAV's most probable action (any number of UAVs)."""
        with torch.inference_mode():
            logits = self.actor(torch.tensor(observation, dtype=torch.float32))
        greedy = logits.argmax(dim=1)
        if self.macro_stride:  # the stride-k moves: the committed UAVs fly on
            if self._act_commit is None or self._act_commit.left.shape != greedy.shape:
                self._act_commit = Commitments(self.macro_stride, tuple(greedy.shape))
            greedy, _ = self._act_commit.step(greedy)
        return greedy.numpy().astype(np.int64)

    def reset_episode(self, simulator: Any) -> None:
        """A new episode: no UAV is committed to a stride-k move (``macro_stride``)."""
        self._act_commit = None

    # -- the batch ------------------------------------------------------------------------------
    def _start(self) -> None:
        """Build the B deployments and the rollout buffers, and reset the batch once."""
        p = self.params
        self.batch = training_batch(self.simulator, int(p["n_envs"]), field=f"agents.{self.name}.n_envs")
        b, n, t, f = self.batch.n_envs, self.batch.n_uavs, int(p["rollout_steps"]), self.n_features
        self.mask = torch.as_tensor(self.batch.mask)  # (B, N) real UAVs
        self.n_real = self.mask.sum(dim=1, keepdim=True).clamp(min=1)  # (B, 1)
        self.buf = self._buffers(t, b, n, f)
        if self.pipeline:  # two: one filled by the rollout while the update reads the other
            self.buffers = (self.buf, self._buffers(t, b, n, f))
            for one in self.buffers:
                one["next_value"] = torch.zeros((b, n))  # the behaviour critic's bootstrap value
            self._last_obs = (torch.zeros((b, n, f)), torch.zeros((b, n, f)))  # each one's next observation
        if self.macro_stride:  # which steps were decisions, and whether the one after the rollout is
            self.commit = Commitments(self.macro_stride, (b, n))
            for one in self.buffers if self.pipeline else (self.buf,):
                one["free"] = torch.zeros((t, b, n))
                one["next_free"] = torch.ones((b, n))
        if self._obs is None:  # a restored checkpoint has set the batch's state and observation
            seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
            self.batch.reset(seed=seed)
            self._obs = torch.tensor(self.batch.observations(self.observation_mode))

    @staticmethod
    def _buffers(t: int, b: int, n: int, f: int) -> dict[str, torch.Tensor]:
        """One rollout's buffers: (steps, B, N, ...) of ``f`` features."""
        return {
            "obs": torch.zeros((t, b, n, f)),
            "actions": torch.zeros((t, b, n), dtype=torch.int64),
            "logp": torch.zeros((t, b, n)),
            "rewards": torch.zeros((t, b, n)),
            "dones": torch.zeros((t, b, n)),
            "values": torch.zeros((t, b, n)),
        }

    def _critic_input(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., B, N, F) -> the critic's input: the observation, with ``central`` the deployment's
        mean observation beside it (over its real UAVs)."""
        if not self.central:
            return obs
        mask = self.mask[..., None].to(obs.dtype)
        mean = (obs * mask).sum(dim=-2, keepdim=True) / self.n_real[..., None]
        return torch.cat([obs, mean.expand_as(obs)], dim=-1)

    # -- learning -------------------------------------------------------------------------------
    def collect(self) -> list[Finished]:
        """One rollout of the B deployments and its PPO update; the episodes the rollout finished."""
        if self.batch is None:
            self._start()
        if self.params["anneal_lr"]:
            total = max(self.total_episodes or self._target, self._target)
            frac = max(1.0 - self.episode / total, 0.05)
            self.optimizer.param_groups[0]["lr"] = float(self.params["learning_rate"]) * frac
        if self.pipeline:
            return [Finished(stats, loss) for stats, loss in self._collect_pipelined()]
        finished = self._rollout()
        t0 = time.perf_counter()
        self._fill_values(self.buf)
        self._update(*self._advantages())
        self.timing["update"] += time.perf_counter() - t0
        self.updates += 1
        return [Finished(stats, loss) for stats, loss in finished]

    def _fill_values(
        self,
        buf: dict[str, torch.Tensor],
        critic: nn.Sequential | None = None,
        last: torch.Tensor | None = None,
    ) -> None:
        """The critic's values of a rollout's observations, in one call over (steps, B, N), out of
        the rollout (the same numbers as one call per step, row for row); with ``last`` (the
        observation after the rollout's last step) also its bootstrap value ``next_value``.
        ``critic``: the copy that collected the rollout (default the agent's)."""
        with torch.inference_mode():
            buf["values"][...] = self._value(self._critic_input(buf["obs"]), critic).squeeze(-1)
            if last is not None:
                buf["next_value"][...] = self._value(self._critic_input(last), critic).squeeze(-1)

    def _behaviour_rollout(self, buf: dict[str, torch.Tensor]) -> list[tuple[EpisodeStats, float]]:
        """One rollout into ``buf`` acting with the behaviour actor; the observation after its
        last step is kept beside it (the critic's values are computed on the update's thread)."""
        finished = self._rollout(buf, self.behaviour[0], self.rollout_generator)
        self._last_obs[0 if buf is self.buffers[0] else 1].copy_(self._obs)
        return finished

    def _pending_values(self, critic: nn.Sequential) -> None:
        """The values and bootstrap value of the pending rollout by ``critic`` (the one that
        collected it), where they are not computed yet."""
        if self._pending is not None and self._values_due:
            self._fill_values(self.buffers[self._pending], critic, self._last_obs[self._pending])
            self._values_due = False

    def _sync_behaviour(self) -> None:
        """The behaviour networks := the networks now (before the update that runs beside the rollout)."""
        with torch.no_grad():
            for net, live in zip(self.behaviour, (self.actor, self.critic), strict=True):
                for q, w in zip(net.parameters(), live.parameters(), strict=True):
                    q.copy_(w)

    def _collect_pipelined(self) -> list[tuple[EpisodeStats, float]]:
        """The update of the rollout collected last call, with the next rollout beside it on a
        second thread (acting with the weights before this update); the episodes it finished."""
        finished: list[tuple[EpisodeStats, float]] = []
        if self._pending is None:  # nothing collected yet: the first rollout before any update
            self._sync_behaviour()
            finished += self._behaviour_rollout(self.buffers[0])
            self._pending = 0
            self._values_due = True
        data = self._pending
        self.buf = self.buffers[data]
        with torch.no_grad():  # the critic that collected it, kept while the behaviour copies move on
            for q, w in zip(self.collector.parameters(), self.behaviour[1].parameters(), strict=True):
                q.copy_(w)
        self._sync_behaviour()
        job = Background(
            self._behaviour_rollout,
            self.buffers[1 - data],
            int(self.params["torch_threads"]),
            int(self.params["rollout_threads"]),
        )
        t0 = time.perf_counter()
        try:
            self._pending_values(self.collector)  # beside the next rollout, on this thread
            self._update(*self._advantages())
        finally:
            t1 = time.perf_counter()
            finished += job.result()  # always joined: the next call's buffers are then free
            self.timing["update"] += t1 - t0
            self.timing["wait"] += time.perf_counter() - t1
        self._pending = 1 - data
        self._values_due = True
        self.updates += 1
        return finished

    def _rollout(
        self,
        buf: dict[str, torch.Tensor] | None = None,
        actor: nn.Sequential | None = None,
        gen: torch.Generator | None = None,
    ) -> list[tuple[EpisodeStats, float]]:
        """``rollout_steps`` joint steps of the B deployments into the buffers; the episodes that ended.

        Each step is one actor call over all B x N UAVs (no autograd graph; the critic's values
        come after, in one call over the whole rollout: :meth:`_fill_values`); the simulator's
        rewards, dones and next observation are written straight into the preallocated buffers
        (numpy views of them), so no tensor is made per step but the networks' outputs. ``buf``,
        ``actor``, ``gen``: the pipeline's (default: the agent's own)."""
        batch = self.batch
        buf = self.buf if buf is None else buf
        gen = self.generator if gen is None else gen
        kind = self.params["reward"]
        mix = float(self.params["reward_mix"])
        steps = int(self.params["rollout_steps"])
        offset = float(self.params["reward_offset"])
        shaping, gamma = float(self.params["shaping"]), float(self.params["gamma"])
        finished = []
        obs_buf, rewards, dones = buf["obs"], buf["rewards"].numpy(), buf["dones"].numpy()
        obs_buf[0] = self._obs
        timing, clock = self.timing, time.perf_counter
        for t in range(steps):
            t0 = clock()
            obs = obs_buf[t]
            with torch.inference_mode():
                logits = self._policy(obs, actor)  # (B, N, A): every UAV of every deployment in one call
                logp_all = torch.log_softmax(logits, dim=-1)
                gumbel = -torch.log(-torch.log(torch.rand(logits.shape, generator=gen).clamp_(1e-12, 1.0)))
                action = (logp_all + gumbel).argmax(dim=-1)  # a sample of the softmax (Gumbel-max)
                buf["actions"][t] = action
                buf["logp"][t] = logp_all.gather(-1, action[..., None]).squeeze(-1)
            t1 = clock()
            if self.commit is not None:  # macro_stride: committed UAVs fly their stride-k move on
                executed, free = self.commit.step(action)
                buf["free"][t] = free.to(buf["free"].dtype)
                res = batch.step(executed.numpy())
                self.commit.clear(torch.as_tensor(res.done, dtype=torch.bool))
            else:
                res = batch.step(action.numpy())
            t2 = clock()
            if kind == "own":
                rewards[t] = res.rewards
            elif kind == "team":
                rewards[t] = res.system_rewards[:, None]
            else:
                rewards[t] = batch.difference_rewards(res)
            if mix:  # the team's mean r_sys / N over the copy's real UAVs
                team = (res.system_rewards[:, None] / self.n_real.numpy()) * self.mask.numpy()
                rewards[t] = (1.0 - mix) * rewards[t] + mix * team
            if offset:
                rewards[t] += offset
            dones[t] = res.done[:, None]
            for b in np.flatnonzero(res.done):
                finished.append(self._finished(res, int(b)))
            t3 = clock()
            following = obs_buf[t + 1] if t + 1 < steps else self._obs
            observe_into(batch, self.observation_mode, following)
            if shaping:  # the potential-based shaping (skipped at 0: every number as before)
                rewards[t] += shaping_term(obs, following, buf["dones"][t], gamma, shaping).numpy()
            timing["inference"] += t1 - t0
            timing["simulator"] += t2 - t1
            timing["observation"] += clock() - t3
        if self.commit is not None:
            buf["next_free"][...] = self.commit.free().to(buf["next_free"].dtype)
        return finished

    def _finished(self, res: Any, b: int) -> tuple[EpisodeStats, float]:
        """The totals of deployment b's episode that ended at ``res``, and its TBS rate loss."""
        n = int(self.batch.n_uavs_each[b])
        positions = res.final_positions[b, :n]  # the copy's own UAVs: rows past them are padding
        loss = self.batch.tbs_rate_loss(b, positions)["mean_loss_fraction"]
        stats = EpisodeStats(
            steps=int(res.episode_steps[b]),
            system_return=float(res.episode_returns[b]),
            uav_returns=res.final_uav_returns[b, :n].copy(),
            coverage=float(res.coverage[b]),
            best_coverage=float(res.best_coverage[b]),
            success=bool(res.terminated[b]),
        )
        return stats, float(loss)

    def _advantages(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Done-masked GAE(lambda) of the rollout; (advantages, returns)."""
        p, buf = self.params, self.buf
        if "next_value" in buf:  # pipelined: the behaviour critic's, stored by its rollout
            next_value = buf["next_value"]
        else:
            with torch.no_grad():
                next_value = self._value(self._critic_input(self._obs)).squeeze(-1)
        if self.macro_stride:  # only the free steps are decisions (agents.macro_moves)
            advantages = macro_gae(
                buf["rewards"],
                buf["values"],
                next_value,
                buf["dones"],
                buf["free"],
                buf["next_free"],
                float(p["gamma"]),
                float(p["gae_lambda"]),
            )
            return advantages, advantages + buf["values"]
        advantages = masked_gae(
            buf["rewards"], buf["values"], next_value, buf["dones"], float(p["gamma"]), float(p["gae_lambda"])
        )
        return advantages, advantages + buf["values"]

    def _update(self, advantages: torch.Tensor, returns: torch.Tensor) -> None:
        """``update_epochs`` epochs of clipped PPO over minibatches of the real UAVs' samples."""
        p, buf = self.params, self.buf
        obs = buf["obs"].reshape(-1, self.n_features)
        critic_in = self._critic_input(buf["obs"]).reshape(obs.shape[0], -1) if self.central else None
        flat = [x.reshape(-1) for x in (buf["actions"], buf["logp"], advantages, returns, buf["values"])]
        keep = None if bool(self.mask.all()) else self.mask.expand(buf["actions"].shape)
        if self.macro_stride:  # the committed steps are no decisions: not samples of the policy
            free = buf["free"].bool()
            keep = free if keep is None else keep & free
        if keep is not None:  # padding rows: the real UAVs' rows, by index_select (one copy
            # each, a third of boolean indexing's time); with every UAV real, the rows as they are
            real = keep.reshape(-1).nonzero().squeeze(1)
            flat = [x.index_select(0, real) for x in flat]
            obs = obs.index_select(0, real)
            critic_in = critic_in.index_select(0, real) if critic_in is not None else None
        actions, old_logp, adv_all, ret_all, old_values_all = flat
        size = obs.shape[0]
        mb = max(size // int(p["minibatches"]), 1)
        clip = float(p["clip_coef"])
        for _ in range(int(p["update_epochs"])):
            order = torch.randperm(size, generator=self.generator)
            for start in range(0, size, mb):
                idx = order[start : start + mb]
                obs_mb = obs.index_select(0, idx)
                logp_all = torch.log_softmax(self._policy(obs_mb), dim=1)
                logp = logp_all.gather(1, actions.index_select(0, idx)[:, None]).squeeze(1)
                entropy = -(logp_all.exp() * logp_all).sum(dim=1).mean()
                ratio = (logp - old_logp.index_select(0, idx)).exp()
                adv = adv_all.index_select(0, idx)
                if len(idx) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * ratio.clamp(1 - clip, 1 + clip)).mean()
                # the local critic reads the actor's rows (one gather of the observation, not two)
                value_in = obs_mb if critic_in is None else critic_in.index_select(0, idx)
                value = self._value(value_in).squeeze(1)
                old_values, ret = old_values_all.index_select(0, idx), ret_all.index_select(0, idx)
                v_clipped = old_values + (value - old_values).clamp(-clip, clip)
                value_loss = 0.5 * torch.max((value - ret) ** 2, (v_clipped - ret) ** 2).mean()
                loss = policy_loss - float(p["ent_coef"]) * entropy + float(p["vf_coef"]) * value_loss
                if self.prior_kl > 0:  # the anchor to the rules' own policy (skipped at 0: bit for bit)
                    loss = loss + self.prior_kl * prior_kl(logp_all, self.actor.rules_alone(obs_mb)).mean()
                for q in self.params_list:  # zero_grad's set_to_none, without its profiling wrapper
                    q.grad = None
                loss.backward()
                nn.utils.clip_grad_norm_(self.params_list, float(p["max_grad_norm"]))
                self.optimizer.step()

    # -- files ----------------------------------------------------------------------------------
    def _meta(self) -> dict[str, Any]:
        meta = {
            "observation": self.observation_mode,
            "features": self.n_features,
            "hidden": int(self.params["hidden"]),
        }
        if float(self.params["centre_radius"]) > 0:  # the actor's rule is part of the policy
            meta["centre_radius"] = float(self.params["centre_radius"])
        if self.params["hold"] == "move":
            meta["hold"] = "move"
        if float(self.params["centre_prior"]) > 0:
            meta["centre_prior"] = float(self.params["centre_prior"])
        if float(self.params["centre_settle"]) != 1.0:
            meta["centre_settle"] = float(self.params["centre_settle"])
        if float(self.params["settle_radius"]) != CENTRE_TOL:
            meta["settle_radius"] = float(self.params["settle_radius"])
        if self.macro_stride:  # 13 actions, and what a stride-k action flies
            meta["macro_stride"] = self.macro_stride
        return meta

    def save(self, path: str | Path) -> None:
        """The actor's state_dict and what it was built for (``torch.save``, no pickled objects)."""
        save_network(path, "actor", self.actor.state_dict(), self._meta())

    def load(self, path: str | Path) -> None:
        """Read what :meth:`save` wrote (``weights_only=True``)."""
        self.actor.load_state_dict(load_network(path, "actor", self._meta(), f"a {self.name} actor"))

    def checkpoint(self, path: str | Path) -> None:
        """Networks, optimiser, generator, the B deployments mid-episode and the counters."""
        state: dict[str, Any] = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
        }
        counters: dict[str, Any] = {**self.counters(), "updates": self.updates, "meta": self._meta()}
        if self.batch is not None and self._obs is not None:
            arrays, rng_states = self.batch.snapshot()
            state["batch"] = {k: torch.as_tensor(v) for k, v in arrays.items()}
            state["batch_obs"] = self._obs.clone()
            counters["batch_rng"] = rng_states
            if self.commit is not None:
                state["commit"] = self.commit.state()
        if self.pipeline:  # the rollout collected for the next update, and its generator
            state["rollout_generator"] = self.rollout_generator.get_state()
            self._pending_values(self.behaviour[1])  # by its collector, still the behaviour copy
            if self._pending is not None:
                state["pending"] = {k: v.clone() for k, v in self.buffers[self._pending].items()}
        write_checkpoint(path, state, counters)

    def restore(self, path: str | Path) -> None:
        """Read what :meth:`checkpoint` wrote; training then continues exactly."""
        state, counters = read_checkpoint(path, self._meta(), f"a {self.name} checkpoint")
        updates = checked_counts(counters, ("updates",), Path(path) / "counters.json")["updates"]
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        self.restore_counters(counters)
        self.updates = updates
        if self.pipeline and "rollout_generator" in state:
            self.rollout_generator.set_state(state["rollout_generator"])
        if "batch" in state:
            self._obs = None
            self._start_from(state, counters, Path(path) / "state.pt")

    def _start_from(self, state: dict[str, Any], counters: dict[str, Any], where: Path) -> None:
        """Build the batch and put the checkpoint's deployments and observation back; an
        observation not of the batch's shape, or outside the ``ego`` space [-1, 1], is refused."""
        self._obs = torch.zeros(0)  # not None: _start must not reset the batch
        self._start()
        shape = (self.batch.n_envs, self.batch.n_uavs, self.n_features)
        self._obs = checked_tensor(state, "batch_obs", shape, where, bounds=(-1.0, 1.0)).clone()
        arrays = {k: v.numpy() for k, v in state["batch"].items()}
        self.batch.restore_snapshot(arrays, counters["batch_rng"])
        if self.commit is not None:
            commit = state["commit"] if isinstance(state.get("commit"), dict) else {}
            top = {"left": self.macro_stride - 1, "move": N_ACTIONS - 2}  # a move, never HOVER
            self.commit.load(
                {
                    k: checked_tensor(commit, k, shape[:2], where, torch.int64, bounds=(0, top[k]))
                    for k in ("left", "move")
                }
            )
        if self.pipeline and "pending" in state:
            pending = state["pending"] if isinstance(state["pending"], dict) else {}
            for key, tensor in self.buffers[0].items():
                tensor[...] = checked_tensor(pending, key, tuple(tensor.shape), where, tensor.dtype)
            self._pending = 0
            self._values_due = False  # a checkpoint holds them
