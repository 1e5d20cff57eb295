"""DQN on the batched engine, written the CleanRL way: one file, the algorithm top to bottom.

One Q-network shared by every UAV (parameter sharing) on the ``ego`` observation
(:mod:`uavrl.engine.ego`: per UAV, the same size for any number of UAVs and any layout), so a
policy trained on one layout acts on any other, with any number of UAVs.

- **Acting**: ``n_envs`` = B deployments stepped together by
  :class:`uavrl.engine.batched.BatchedSimulator` (copies of the training deployment, or on a
  ``per-episode`` task copy b on the pool's layout b mod P, or a new layout per episode when
  the pool is larger than B), each restarting by itself when its
  episode ends. Every joint step is one Q call for all B x N UAVs, epsilon-greedy per UAV, with
  epsilon decayed linearly from ``epsilon_start`` to ``epsilon_end`` over the first
  ``exploration_fraction`` of the planned episodes.
- **Replay**: a ring of the last joint steps of the whole batch (observation, actions, rewards,
  dones), preallocated once; the next observation of slot i is the observation of slot i + 1,
  so each observation is stored once. ``buffer_size`` counts UAV transitions (slots x B x N).
- **Update**: every ``train_freq`` joint steps after ``learning_starts`` UAV transitions, one
  gradient step of the Huber loss on ``batch_size`` samples with double-DQN targets
  ``r + gamma * (1 - done) * Q_target(o', argmax_a Q(o', a))``; the target network is copied
  every ``target_update`` gradient steps; gradients clipped to ``max_grad_norm``; Adam.
- **mixer: none** (independent DQN with shared parameters): a sample is one UAV's transition,
  its reward the UAV's own r_n (the paper's). **mixer: vdn** (Sunehag et al. 2018): a sample is
  one deployment's joint transition, ``Q_tot = sum_n Q(o_n, a_n)`` over its real UAVs, trained on
  the team reward r_sys divided by the number of UAVs; each UAV acting greedily on its own term
  maximises ``Q_tot``.
- An episode's end is terminal for success and for a spent battery alike, as in
  :mod:`uavrl.agents.ppo_batch`: the battery left is in the observation.

Threads: as :mod:`uavrl.agents.ppo_batch` (numba's threads for the batch, ``torch_threads`` for
the networks, default 1).

**pipeline: true** (default ``false``): the joint step of collect call k (the Q call that picks
its actions, the simulator's step, the next observation) runs on a second thread while the
gradient step of call k runs (the simulator's and the observation's compiled kernels and torch's
operators release the GIL, so the two overlap on two cores), as ``ppo_batch``'s ``pipeline``
does with its rollout. The step acts with a copy of the Q-network taken before that gradient
step: the weights the step acts with without the pipeline too (there a call's gradient step
comes after its step). It draws its exploration from its own ``torch.Generator`` (seeded from the
agent's seed); the gradient step's samples are drawn and gathered from the ring before the step
starts (the transitions of the calls before k, not k's own: the one difference from the
unpipelined order besides the random draws), on the agent's generator, so a pipelined run is
deterministic for a seed whatever the threads' interleaving (it equals the same order run on one
thread bit for bit). The gradient steps fall on the same calls as without the pipeline
(``learning_starts``, ``train_freq``); every call joins its step, so a checkpoint between two
calls holds no half-done work (the acting generator's state is saved beside the other). With
``pipeline: false`` nothing of this exists and every number is the same as before the option.

Reproducibility: every random number (the batch's episode seeds, the exploration draws, the
replay samples) comes from one ``torch.Generator`` seeded by the agent's seed. A checkpoint
holds the networks, the optimiser, the generator, the replay ring, the B deployments
mid-episode and the observation now, as tensors only (``torch.save``, read back with
``weights_only=True``), and the counters as JSON; a resumed run equals the uninterrupted one.

Defaults: CleanRL's DQN values (lr 2.5e-4 raised to 5e-4, Huber loss, a hard target copy)
scaled to the batch: one gradient step of 256 samples per joint step of B = 32 x N UAVs, not
tuned.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn
from uavrl.agents.base import Agent, Finished
from uavrl.agents.env_view import training_batch
from uavrl.agents.mappo import layer_init
from uavrl.agents.ppo_batch import PIPELINE_SEED_OFFSET, Background, observe_into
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
from uavrl.engine.ego import EGO_FEATURES
from uavrl.engine.simulator import N_ACTIONS, EpisodeStats, Simulator


def q_network(inputs: int, hidden: int) -> nn.Sequential:
    """Two ReLU hidden layers of ``hidden`` units, one Q-value per action."""
    return nn.Sequential(
        layer_init(nn.Linear(inputs, hidden)),
        nn.ReLU(),
        layer_init(nn.Linear(hidden, hidden)),
        nn.ReLU(),
        layer_init(nn.Linear(hidden, N_ACTIONS), std=1.0),
    )


def td_targets(
    rewards: torch.Tensor,
    dones: torch.Tensor,
    next_online: torch.Tensor,
    next_target: torch.Tensor,
    gamma: float,
) -> torch.Tensor:
    """Double-DQN targets ``r + gamma (1 - done) Q_target(o', argmax_a Q_online(o', a))``.

    ``next_online`` and ``next_target``: (..., A) Q-values of the next observation."""
    best = next_online.argmax(dim=-1, keepdim=True)
    return rewards + gamma * (1.0 - dones) * next_target.gather(-1, best).squeeze(-1)


class DQNBatchAgent(Agent):
    """DQN (or VDN with ``mixer: vdn``, the ``vdn_batch`` configuration) with one Q-network for
    every UAV, on the batch."""

    name = "dqn_batch"
    pure_act = True  # act: the greedy action of the network, nothing kept between calls
    observation_mode = "ego"
    file_suffix = ".pt"
    any_n_uavs: ClassVar[bool] = True  # the saved Q-network acts on any number of UAVs
    defaults: ClassVar[dict[str, Any]] = {
        "n_envs": 32,
        "hidden": 64,
        "learning_rate": 5.0e-4,
        "gamma": 0.99,
        "buffer_size": 100_000,
        "batch_size": 256,
        "learning_starts": 10_000,
        "train_freq": 1,
        "target_update": 250,
        "exploration_fraction": 0.5,
        "epsilon_start": 1.0,
        "epsilon_end": 0.05,
        "max_grad_norm": 10.0,
        "mixer": "none",
        "torch_threads": 1,
        "pipeline": False,
    }
    param_checks: ClassVar[dict[str, Any]] = {
        "n_envs": Number(1, 4096, integer=True),
        "hidden": Number(1, 4096, integer=True),
        "learning_rate": Number(0.0, 1.0, low_open=True),
        "gamma": Number(0.0, 1.0),
        "buffer_size": Number(1, 100_000_000, integer=True),
        "batch_size": Number(1, 1_000_000, integer=True),
        "learning_starts": Number(0, 1_000_000_000, integer=True),
        "train_freq": Number(1, 100_000, integer=True),
        "target_update": Number(1, 10_000_000, integer=True),
        "exploration_fraction": Number(0.0, 1.0),
        "epsilon_start": Number(0.0, 1.0),
        "epsilon_end": Number(0.0, 1.0),
        "max_grad_norm": Number(0.0, 1e6, low_open=True),
        "mixer": Choice(("none", "vdn")),
        "torch_threads": Number(1, 256, integer=True),
        "pipeline": Flag(),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        p = self.params
        torch.set_num_threads(int(p["torch_threads"]))
        torch.manual_seed(self.seed)  # only the initial weights draw from the global RNG
        self.vdn = p["mixer"] == "vdn"
        self.q = q_network(EGO_FEATURES, int(p["hidden"]))
        self.q_target = q_network(EGO_FEATURES, int(p["hidden"]))
        self.q_target.load_state_dict(self.q.state_dict())
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=float(p["learning_rate"]), fused=True)
        self.generator = torch.Generator().manual_seed(self.seed)
        self.batch: Any = None  # built at the first learn() (evaluation never needs it)
        self.pos = 0  # the ring slot that holds the observation now
        self.filled = 0  # complete transitions in the ring (at most slots - 1)
        self.steps = 0  # joint steps of the batch taken
        self.gradient_steps = 0
        self._restored: dict[str, Any] | None = None
        # wall-clock (s) of each part of training, for uavrl bench --learners' shares
        self.timing = {"simulator": 0.0, "observation": 0.0, "inference": 0.0, "update": 0.0}
        self.pipeline = bool(p["pipeline"])
        if self.pipeline:  # the behaviour network and the step's own random numbers
            self.q_act = q_network(EGO_FEATURES, int(p["hidden"]))
            self.q_act.requires_grad_(False)
            self.act_generator = torch.Generator().manual_seed(self.seed + PIPELINE_SEED_OFFSET)
            self.timing["wait"] = 0.0  # the gradient step's thread waiting for the step after it

    # -- acting ---------------------------------------------------------------------------------
    def act(self, observation: np.ndarray, simulator: Simulator) -> np.ndarray:
        """The greedy joint action: each UAV's highest Q-value (any number of UAVs)."""
        with torch.inference_mode():
            q = self.q(torch.tensor(observation, dtype=torch.float32))
        return q.argmax(dim=1).numpy().astype(np.int64)

    def epsilon(self) -> float:
        """Exploration now: linear from epsilon_start to epsilon_end over the first
        ``exploration_fraction`` of the planned episodes, then epsilon_end."""
        p = self.params
        start, end = float(p["epsilon_start"]), float(p["epsilon_end"])
        span = float(p["exploration_fraction"]) * max(self.total_episodes or self._target, self._target, 1)
        return end if span <= 0 else start + (end - start) * min(self.episode / span, 1.0)

    # -- the batch and the ring -----------------------------------------------------------------
    def _start(self) -> None:
        """Build the B deployments and the replay ring, and reset the batch once."""
        p = self.params
        self.batch = training_batch(self.simulator, int(p["n_envs"]), field=f"agents.{self.name}.n_envs")
        b, n = self.batch.n_envs, self.batch.n_uavs
        slots = max(int(p["buffer_size"]) // int(self.batch.n_uavs_each.sum()), 2)
        self.mask = torch.as_tensor(self.batch.mask)  # (B, N) real UAVs
        self.n_real = self.mask.sum(dim=1).clamp(min=1).to(torch.float32)  # (B,)
        self.real = torch.as_tensor(np.flatnonzero(self.batch.mask))  # flat (b, n) of real UAVs
        self.ring = {
            "obs": torch.zeros((slots, b, n, EGO_FEATURES)),
            "actions": torch.zeros((slots, b, n), dtype=torch.int64),
            "rewards": torch.zeros((slots, b, n)),
            "team": torch.zeros((slots, b)),
            "dones": torch.zeros((slots, b)),
        }
        if self._restored is None:
            seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
            self.batch.reset(seed=seed)
            self.ring["obs"][self.pos].numpy()[...] = self.batch.observations("ego")
        else:  # a checkpoint: its ring, its deployments mid-episode
            if not (self.pos < slots and self.filled <= slots):
                raise ValueError(
                    f"pos = {self.pos} and filled = {self.filled} are not within the ring's {slots} slots"
                )
            ring, where = self._restored["ring"], self._restored["where"]
            if not isinstance(ring, dict):
                raise ValueError(f"the ring is a {type(ring).__name__}, not a mapping of tensors")
            bounds = {"obs": (-1.0, 1.0), "actions": (0, N_ACTIONS - 1), "dones": (0.0, 1.0)}
            for key, buf in self.ring.items():  # exactly the ring's shape: copy_ would broadcast
                value = checked_tensor(ring, key, tuple(buf.shape), where, buf.dtype, bounds.get(key))
                buf.copy_(value)
            arrays = {k: v.numpy() for k, v in self._restored["batch"].items()}
            self.batch.restore_snapshot(arrays, self._restored["batch_rng"])
            self._restored = None

    # -- learning -------------------------------------------------------------------------------
    def collect(self) -> list[Finished]:
        """One epsilon-greedy joint step of the batch and, when due, one gradient step; the
        episodes the step finished (the base class records them and owns the budget)."""
        if self.batch is None:
            self._start()
        if self.pipeline:
            return [Finished(stats, loss, eps) for stats, loss, eps in self._collect_pipelined()]
        p = self.params
        finished = self._step(self.q, self.generator, self.epsilon())
        due = self.steps * int(self.batch.n_uavs_each.sum()) >= int(p["learning_starts"])
        if due and self.steps % int(p["train_freq"]) == 0:
            t0 = time.perf_counter()
            self._update()
            self.timing["update"] += time.perf_counter() - t0
        epsilon = self.epsilon()
        return [Finished(stats, loss, epsilon) for stats, loss in finished]

    def _collect_pipelined(self) -> list[tuple[EpisodeStats, float, float]]:
        """:meth:`collect` with the joint step on a second thread beside the gradient step: the
        step acts with the Q-network before this gradient step, whose samples are gathered from
        the ring before the step writes into it."""
        p = self.params
        taken = self.steps + 1  # the joint steps taken once this call's step is
        due = taken * int(self.batch.n_uavs_each.sum()) >= int(p["learning_starts"])
        sample = self._sample() if due and taken % int(p["train_freq"]) == 0 and self.filled > 0 else None
        with torch.no_grad():
            for q, w in zip(self.q_act.parameters(), self.q.parameters(), strict=True):
                q.copy_(w)
        epsilon = self.epsilon()
        job = Background(
            lambda args: self._step(*args),
            (self.q_act, self.act_generator, epsilon),
            int(p["torch_threads"]),
        )
        t0 = time.perf_counter()
        try:
            if sample is not None:
                self._learn(*sample)
        finally:
            t1 = time.perf_counter()
            finished = job.result()  # always joined: the ring is then the step's
            self.timing["update"] += t1 - t0
            self.timing["wait"] += time.perf_counter() - t1
        epsilon = self.epsilon()
        return [(stats, loss, epsilon) for stats, loss in finished]

    def _step(self, q: nn.Module, gen: torch.Generator, epsilon: float) -> list[tuple[EpisodeStats, float]]:
        """One epsilon-greedy joint step of the B deployments into the ring, acting with ``q``
        and drawing from ``gen`` (the pipeline's: the behaviour network and its generator);
        the episodes that ended."""
        batch, ring, clock = self.batch, self.ring, time.perf_counter
        slots = ring["obs"].shape[0]
        t0 = clock()
        with torch.inference_mode():
            greedy = q(ring["obs"][self.pos]).argmax(dim=-1)  # (B, N): every UAV in one call
            explore = torch.rand(greedy.shape, generator=gen) < epsilon
            random = torch.randint(0, N_ACTIONS, greedy.shape, generator=gen)
            action = torch.where(explore, random, greedy)
            ring["actions"][self.pos] = action
        t1 = clock()
        res = batch.step(action.numpy())
        t2 = clock()
        ring["rewards"][self.pos].numpy()[...] = res.rewards
        ring["team"][self.pos].numpy()[...] = res.system_rewards
        ring["dones"][self.pos].numpy()[...] = res.done
        finished = [self._finished(res, int(b)) for b in np.flatnonzero(res.done)]
        t3 = clock()
        self.pos = (self.pos + 1) % slots
        observe_into(batch, "ego", ring["obs"][self.pos])
        self.filled = min(self.filled + 1, slots - 1)
        self.steps += 1
        self.timing["inference"] += t1 - t0
        self.timing["simulator"] += t2 - t1
        self.timing["observation"] += clock() - t3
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

    def _sample_slots(self, k: int) -> tuple[torch.Tensor, torch.Tensor]:
        """``k`` complete transitions' ring slots, uniform, and the slots after them."""
        slots = self.ring["obs"].shape[0]
        back = torch.randint(0, self.filled, (k,), generator=self.generator)
        slot = (self.pos - 1 - back) % slots  # the back-th most recent complete transition
        return slot, (slot + 1) % slots

    def _update(self) -> None:
        """One gradient step of the Huber TD loss (per UAV, or per deployment's sum with VDN)."""
        self._learn(*self._sample())

    def _sample(self) -> tuple[torch.Tensor, ...]:
        """``batch_size`` transitions drawn from the ring and gathered (copies): observations,
        next observations, actions, rewards, dones and (VDN) the real-UAV mask."""
        ring = self.ring
        k = int(self.params["batch_size"])
        slot, after = self._sample_slots(k)
        if self.vdn:  # (k, N, ...) joint transitions of one deployment each, summed over its UAVs
            b = torch.randint(0, ring["obs"].shape[1], (k,), generator=self.generator)
            obs, nxt = ring["obs"][slot, b], ring["obs"][after, b]
            actions, mask = ring["actions"][slot, b], self.mask[b].to(torch.float32)
            rewards = ring["team"][slot, b] / self.n_real[b]
            dones = ring["dones"][slot, b]
            return obs, nxt, actions, rewards, dones, mask
        # (k, ...) single UAV transitions of real UAVs
        n = ring["obs"].shape[2]
        flat = self.real[torch.randint(0, len(self.real), (k,), generator=self.generator)]
        b, u = flat // n, flat % n
        obs, nxt = ring["obs"][slot, b, u], ring["obs"][after, b, u]
        actions, rewards, dones = (
            ring["actions"][slot, b, u],
            ring["rewards"][slot, b, u],
            ring["dones"][slot, b],
        )
        return obs, nxt, actions, rewards, dones, None

    def _learn(
        self,
        obs: torch.Tensor,
        nxt: torch.Tensor,
        actions: torch.Tensor,
        rewards: torch.Tensor,
        dones: torch.Tensor,
        mask: torch.Tensor | None,
    ) -> None:
        """One gradient step on the transitions :meth:`_sample` gathered."""
        p = self.params
        gamma = float(p["gamma"])
        with torch.no_grad():
            online, target = self.q(nxt), self.q_target(nxt)
            if mask is not None:  # VDN: sum over the real UAVs of each UAV's double-DQN value
                best = online.argmax(dim=-1, keepdim=True)
                next_q = (target.gather(-1, best).squeeze(-1) * mask).sum(dim=1)
                y = rewards + gamma * (1.0 - dones) * next_q
            else:
                y = td_targets(rewards, dones, online, target, gamma)
        q = self.q(obs).gather(-1, actions[..., None]).squeeze(-1)
        if mask is not None:
            q = (q * mask).sum(dim=1)
        loss = nn.functional.smooth_l1_loss(q, y)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.q.parameters(), float(p["max_grad_norm"]))
        self.optimizer.step()
        self.gradient_steps += 1
        if self.gradient_steps % int(p["target_update"]) == 0:
            self.q_target.load_state_dict(self.q.state_dict())

    # -- files ----------------------------------------------------------------------------------
    def _meta(self) -> dict[str, Any]:
        return {"observation": "ego", "features": EGO_FEATURES, "hidden": int(self.params["hidden"])}

    def save(self, path: str | Path) -> None:
        """The Q-network's state_dict and what it was built for (``torch.save``, no pickles)."""
        save_network(path, "q", self.q.state_dict(), self._meta())

    def load(self, path: str | Path) -> None:
        """Read what :meth:`save` wrote (``weights_only=True``)."""
        self.q.load_state_dict(load_network(path, "q", self._meta(), f"a {self.name} Q-network"))

    def checkpoint(self, path: str | Path) -> None:
        """Networks, optimiser, generator, the ring, the B deployments mid-episode, the counters."""
        state: dict[str, Any] = {
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
        }
        if self.pipeline:
            state["act_generator"] = self.act_generator.get_state()
        counters: dict[str, Any] = {
            **self.counters(),
            "pos": self.pos,
            "filled": self.filled,
            "steps": self.steps,
            "gradient_steps": self.gradient_steps,
            "meta": self._meta(),
        }
        if self.batch is not None:
            arrays, rng_states = self.batch.snapshot()
            state["batch"] = {k: torch.as_tensor(v) for k, v in arrays.items()}
            state["ring"] = self.ring
            counters["batch_rng"] = rng_states
        write_checkpoint(path, state, counters)

    def restore(self, path: str | Path) -> None:
        """Read what :meth:`checkpoint` wrote; training then continues exactly."""
        state, counters = read_checkpoint(path, self._meta(), f"a {self.name} checkpoint")
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.generator.set_state(state["generator"])
        if self.pipeline and "act_generator" in state:
            self.act_generator.set_state(state["act_generator"])
        self.restore_counters(counters)
        keys = ("pos", "filled", "steps", "gradient_steps")
        for key, value in checked_counts(counters, keys, Path(path) / "counters.json").items():
            setattr(self, key, value)
        if "batch" in state:
            self._restored = {
                "ring": state["ring"],
                "batch": state["batch"],
                "batch_rng": counters["batch_rng"],
                "where": Path(path) / "state.pt",
            }
            self.batch = None
            self._start()
