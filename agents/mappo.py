"""MAPPO in PyTorch, written the CleanRL way: one file, the algorithm top to bottom.

Multi-agent PPO (Yu et al., 2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent
Games") for the N UAVs of one simulator:

- **one actor shared by every UAV** (parameter sharing): ``pi(a_n | o_n, id_n)``, where ``o_n`` is
  the UAV's own observation (``local`` by default, see :mod:`uavrl.engine.observation`) and ``id_n`` its
  one-hot index, so that one network can still act differently for different UAVs;
- **a centralised critic** ``V(s, id_n)`` over the global state ``s`` (every UAV's position,
  served and associated fractions, the battery, the coverage: :func:`uavrl.engine.observation.global_state`,
  which the PettingZoo face also exposes as ``state()``). It is used only in training; acting
  needs the actor alone (centralised training, decentralised execution);
- each UAV's reward is its own r_n (``reward: own``, the paper's) or the system reward r_sys
  (``reward: team``, a fully cooperative reading).

One rollout is one episode (battery_steps joint steps, N transitions each), followed by
``update_epochs`` epochs of clipped-PPO minibatch updates, with GAE(lambda) advantages.

With ``n_envs: B > 1`` a rollout is battery_steps joint steps of B copies of the training
deployment stepped together by :class:`uavrl.engine.batched.BatchedSimulator` (one compiled call a
step, B x N actions from one actor call), B x N x battery_steps transitions per update. On a
``per-episode`` task (a pool of P training layouts) copy b trains on layout b mod P where B is at
least P, and each copy draws a layout at every reset where B < P
(:meth:`~uavrl.engine.batched.BatchedSimulator.for_training`). Each
copy restarts by itself when its episode ends (no step is wasted), so episodes straddle
rollouts. Each rollout and its update is one ``collect()`` (the template's unit of work): it
returns the episodes the rollout finished, which the base class records up to the budget,
holding the rest for the next ``learn`` call (see :mod:`uavrl.agents.base`). A
successful episode ends in a terminal state (no bootstrap); a battery-out is a time limit (the
battery is in the critic's state, but not in the paper's), so the last value is bootstrapped.

Reproducibility: every random number (the episode seeds, the action samples, the minibatch
permutations) comes from one ``torch.Generator`` seeded by the agent's seed; nothing touches a
global RNG. With ``device: cpu`` and ``torch_threads: 1`` two runs with one seed are bit-identical,
and a run resumed from a checkpoint equals the uninterrupted run. Checkpoints hold state_dicts
and tensors only (``torch.save``, read back with ``weights_only=True``: no pickled objects) and
a JSON file of counters.

Defaults: CleanRL's PPO values except a learning rate of 1e-3, 8 update epochs and gamma 0.99,
chosen from two probe runs on ``paper`` (training layout 0, seed 0; greedy evaluation coverage
0.67 after 80 episodes with lr 3e-4, 4 epochs, gamma 0.95; 0.765 after 40 and 0.725 after 60
with these), not from a tuning study.

Losses and diagnostics are written under ``<log_dir>/mappo`` with CleanRL's tag names
(``losses/value_loss``, ``losses/policy_loss``, ``losses/entropy``, ``losses/approx_kl``,
``losses/clipfrac``, ``charts/learning_rate``); the harness writes the tags every agent shares.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from uavrl.agents.base import Agent, Finished
from uavrl.agents.devices import DeviceName
from uavrl.agents.env_view import global_state_env, observe_env, training_batch
from uavrl.agents.torch_files import checked_tensor

from uavrl.core.config import Choice, Flag, Number
from uavrl.core.errors import ConfigError, FileError, short_repr
from uavrl.core.io import atomic_path, atomic_write_text
from uavrl.core.loaders import check_count, check_number, read_json, read_torch
from uavrl.engine.observation import (
    FEATURES,
    OBSERVATION_MODES,
    check_mode,
    observation_bounds,
    state_size,
)
from uavrl.engine.simulator import N_ACTIONS, EpisodeStats, Simulator


def layer_init(layer: nn.Linear, std: float = float(np.sqrt(2)), bias: float = 0.0) -> nn.Linear:
    """Orthogonal weights and constant bias (CleanRL's initialisation)."""
    nn.init.orthogonal_(layer.weight, std)
    nn.init.constant_(layer.bias, bias)
    return layer


class _SigmoidTanh(torch.autograd.Function):
    """tanh(x) = 2 sigmoid(2x) - 1, with the backward of tanh: d tanh / dx = 1 - tanh(x)^2."""

    @staticmethod
    def forward(ctx: Any, x: torch.Tensor) -> torch.Tensor:
        y = torch.sigmoid(2.0 * x).mul_(2.0).sub_(1.0)
        ctx.save_for_backward(y)
        return y

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> torch.Tensor:
        (y,) = ctx.saved_tensors
        return torch.ops.aten.tanh_backward(grad, y)  # grad * (1 - y^2), one kernel


class FastTanh(nn.Module):
    """``nn.Tanh`` computed through the sigmoid: the same function (within 2e-7 in float32), and
    on the CPU torch build used here about 10x faster in the forward, where ``torch.tanh`` is not
    vectorised and took a third of a small PPO update's time. No parameters, so a network's
    state_dict is the same with either."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _SigmoidTanh.apply(x)


def mlp(
    inputs: int, hidden: int, outputs: int, out_std: float, activation: type[nn.Module] = nn.Tanh
) -> nn.Sequential:
    """Two hidden layers of ``hidden`` units, tanh by default (``activation``: ``FastTanh``
    computes the same function faster on the CPU)."""
    return nn.Sequential(
        layer_init(nn.Linear(inputs, hidden)),
        activation(),
        layer_init(nn.Linear(hidden, hidden)),
        activation(),
        layer_init(nn.Linear(hidden, outputs), std=out_std),
    )


PPO_UPDATE_CHECKS: dict[str, Any] = {
    "hidden": Number(1, 4096, integer=True),
    "learning_rate": Number(0.0, 1.0, low_open=True),
    "anneal_lr": Flag(),
    "gamma": Number(0.0, 1.0),
    "gae_lambda": Number(0.0, 1.0),
    "update_epochs": Number(1, 1000, integer=True),
    "minibatches": Number(1, 1000, integer=True),
    "clip_coef": Number(0.0, 10.0, low_open=True),
    "ent_coef": Number(0.0, 100.0),
    "vf_coef": Number(0.0, 100.0),
    "max_grad_norm": Number(0.0, 1e6, low_open=True),
    "reward": Choice(("own", "team")),
    "torch_threads": Number(1, 256, integer=True),
    "n_envs": Number(1, 4096, integer=True),
}
"""The ranges of the hyperparameters of a CleanRL-style PPO update, shared by MAPPO and ppo_batch."""


class MAPPOAgent(Agent):
    """MAPPO: a shared actor over each UAV's observation, a centralised critic over the state."""

    name = "mappo"
    observation_mode = "local"
    file_suffix = ".pt"
    defaults = {
        "observation": "local",
        "hidden": 128,
        "learning_rate": 1.0e-3,
        "anneal_lr": True,
        "gamma": 0.99,
        "gae_lambda": 0.95,
        "update_epochs": 8,
        "minibatches": 4,
        "clip_coef": 0.2,
        "ent_coef": 0.01,
        "vf_coef": 0.5,
        "max_grad_norm": 0.5,
        "reward": "own",
        "device": "cpu",
        "torch_threads": 1,
        "n_envs": 1,
    }
    param_checks = {"observation": Choice(OBSERVATION_MODES), **PPO_UPDATE_CHECKS, "device": DeviceName()}

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)
        p = self.params
        if str(p["device"]).startswith("cuda") and not torch.cuda.is_available():
            raise ConfigError(f"agents.{self.name}.device", p["device"], "'cpu' (no CUDA device is visible)")
        self.observation_mode = check_mode(p["observation"])
        torch.set_num_threads(int(p["torch_threads"]))
        self.device = torch.device(p["device"])
        self.n = simulator.n_uavs
        self.ids = torch.eye(self.n, device=self.device)  # one-hot UAV index, appended to inputs
        torch.manual_seed(self.seed)  # only the initial weights below draw from the global RNG
        obs_dim, state_dim = FEATURES[self.observation_mode], state_size(self.n)
        self.actor = mlp(obs_dim + self.n, int(p["hidden"]), N_ACTIONS, out_std=0.01).to(self.device)
        self.critic = mlp(state_dim + self.n, int(p["hidden"]), 1, out_std=1.0).to(self.device)
        self.optimizer = torch.optim.Adam(
            [*self.actor.parameters(), *self.critic.parameters()], lr=float(p["learning_rate"]), eps=1e-5
        )
        self.generator = torch.Generator(device="cpu").manual_seed(self.seed)
        self._writer: Any = None
        self.batch: Any = None
        if int(p["n_envs"]) > 1:  # else the lone simulator (on a pool: a new layout every episode)
            field = f"agents.{self.name}.n_envs"
            self.batch = training_batch(simulator, int(p["n_envs"]), field=field)
        self._batch_obs: NDArray[np.float32] | None = None

    # -- the hooks the harness calls ------------------------------------------------------------
    def set_log_dir(self, path: str | Path) -> None:
        """Write the losses under ``path/mappo``."""
        from torch.utils.tensorboard import SummaryWriter

        self._writer = SummaryWriter(str(Path(path) / "mappo"), purge_step=self.episode + 1)

    # -- acting ---------------------------------------------------------------------------------
    def _actor_input(self, obs: NDArray[np.float32]) -> torch.Tensor:
        return torch.cat([torch.as_tensor(obs, device=self.device), self.ids], dim=1)

    def _critic_input(self, states: torch.Tensor) -> torch.Tensor:
        """(T, S) states -> (T, N, S + N): one critic input per UAV."""
        t = states.shape[0]
        return torch.cat([states[:, None, :].expand(t, self.n, -1), self.ids.expand(t, -1, -1)], dim=2)

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        """The greedy joint action: each UAV's most probable action."""
        with torch.no_grad():
            logits = self.actor(self._actor_input(observation))
        return logits.argmax(dim=1).cpu().numpy().astype(np.int64)

    # -- learning -------------------------------------------------------------------------------
    def collect(self) -> list[Finished]:
        """One rollout and one PPO update: one episode of the lone simulator, or battery_steps
        joint steps of the B copies (the episodes that ended in them)."""
        if self.params["anneal_lr"]:
            total = max(self.total_episodes or self._target, self._target)
            lr = float(self.params["learning_rate"]) * (1.0 - self.episode / total)
            self.optimizer.param_groups[0]["lr"] = lr
        if self.batch is not None:
            batch, finished = self._rollout_batched()
            self._log(self._update(*batch), self.episode)
            return finished
        losses = self._update(*self._rollout())
        self._log(losses, self.episode + 1)
        sim = self.simulator
        return [Finished(sim.stats, sim.tbs_rate_loss()["mean_loss_fraction"])]

    def _rollout(self) -> tuple[torch.Tensor, ...]:
        """Play one episode with sampled actions; returns the flat batch of N x steps samples."""
        sim, dev = self.simulator, self.device
        seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
        sim.reset(seed=seed)
        obs_buf, state_buf, act_buf, logp_buf, rew_buf = [], [], [], [], []
        obs, state = observe_env(sim, self.observation_mode), global_state_env(sim)
        terminated = False
        while True:
            x = self._actor_input(obs)
            with torch.no_grad():
                logits = self.actor(x)
                probs = torch.softmax(logits, dim=1).cpu()
            action = torch.multinomial(probs, 1, generator=self.generator).squeeze(1)
            logp = torch.log_softmax(logits, dim=1).cpu().gather(1, action[:, None]).squeeze(1)
            result = sim.step(action.numpy().astype(np.int64))
            own = self.params["reward"] == "own"
            reward = result.rewards if own else np.full(self.n, result.system_reward)
            obs_buf.append(x)
            state_buf.append(torch.as_tensor(state))
            act_buf.append(action)
            logp_buf.append(logp)
            rew_buf.append(torch.as_tensor(reward, dtype=torch.float32))
            obs, state = observe_env(sim, self.observation_mode), global_state_env(sim)
            if result.terminated or result.truncated:
                terminated = result.terminated
                break
        states = torch.stack(state_buf).to(dev)
        rewards = torch.stack(rew_buf).to(dev)  # (T, N)
        with torch.no_grad():
            values = self.critic(self._critic_input(states)).squeeze(2)  # (T, N)
            last = self.critic(self._critic_input(torch.as_tensor(state, device=dev)[None])).squeeze(2)[0]
        if terminated:
            last = torch.zeros_like(last)  # nothing follows success: no bootstrap
        advantages = self._gae(rewards, values, last)
        returns = advantages + values
        return (
            torch.stack(obs_buf).reshape(-1, obs_buf[0].shape[1]),  # (T * N, F + N)
            self._critic_input(states).reshape(-1, states.shape[1] + self.n),
            torch.stack(act_buf).to(dev).reshape(-1),
            torch.stack(logp_buf).to(dev).reshape(-1),
            advantages.reshape(-1),
            returns.reshape(-1),
            values.reshape(-1),
        )

    def _rollout_batched(self) -> tuple[tuple[torch.Tensor, ...], list[Finished]]:
        """battery_steps joint steps of the B copies; the flat batch and the episodes that ended."""
        sim, batch, dev, n = self.simulator, self.batch, self.device, self.n
        b_count = batch.n_envs
        if self._batch_obs is None:
            seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
            batch.reset(seed=seed)
            self._batch_obs = batch.observations(self.observation_mode)
        own = self.params["reward"] == "own"
        obs, state = self._batch_obs, batch.global_states()
        obs_buf, state_buf, act_buf, logp_buf, rew_buf = [], [], [], [], []
        term_buf, trunc_buf, final_buf, finished = [], [], [], []
        for _ in range(int(sim.config.uav.battery_steps)):
            x = torch.cat([torch.as_tensor(obs, device=dev), self.ids.expand(b_count, -1, -1)], dim=2)
            with torch.no_grad():
                logits = self.actor(x).reshape(b_count * n, N_ACTIONS)
                probs = torch.softmax(logits, dim=1).cpu()
            action = torch.multinomial(probs, 1, generator=self.generator).squeeze(1)
            logp = torch.log_softmax(logits, dim=1).cpu().gather(1, action[:, None]).squeeze(1)
            res = batch.step(action.numpy().astype(np.int64).reshape(b_count, n))
            reward = res.rewards if own else np.repeat(res.system_rewards[:, None], n, axis=1)
            obs_buf.append(x)
            state_buf.append(torch.as_tensor(state))
            act_buf.append(action.reshape(b_count, n))
            logp_buf.append(logp.reshape(b_count, n))
            rew_buf.append(torch.as_tensor(reward, dtype=torch.float32))
            term_buf.append(torch.as_tensor(res.terminated))
            trunc_buf.append(torch.as_tensor(res.truncated))
            ended = np.flatnonzero(res.truncated)  # their last state is bootstrapped
            final_buf.append(torch.as_tensor(batch.final_global_states(res)[ended]))
            finished += [self._batched_record(res, b) for b in np.flatnonzero(res.done)]
            obs, state = batch.observations(self.observation_mode), batch.global_states()
        self._batch_obs = obs
        states = torch.stack(state_buf).to(dev)  # (T, B, S)
        with torch.no_grad():
            values = self._values(states)  # (T, B, N)
            last = self._values(torch.as_tensor(state, device=dev)[None])[0]
            truncated = torch.stack(trunc_buf).to(dev)  # (T, B)
            finals = torch.zeros_like(values)
            finals[truncated] = self._values(torch.cat(final_buf).to(dev)[None])[0]
        # what follows step t: nothing after success, V(last state) after a battery-out, else V(t + 1)
        terminated = torch.stack(term_buf).to(dev)[:, :, None]
        done = terminated | truncated[:, :, None]
        following = torch.cat([values[1:], last[None]])
        next_values = torch.where(terminated, 0.0, torch.where(done, finals, following))
        advantages = self._gae_masked(torch.stack(rew_buf).to(dev), values, next_values, done)
        returns = advantages + values
        s = states.shape[2]
        critic_in = torch.cat(
            [states[:, :, None, :].expand(-1, -1, n, -1), self.ids.expand(*states.shape[:2], -1, -1)], 3
        )
        flat = (
            torch.stack(obs_buf).reshape(-1, obs_buf[0].shape[2]),
            critic_in.reshape(-1, s + n),
            torch.stack(act_buf).to(dev).reshape(-1),
            torch.stack(logp_buf).to(dev).reshape(-1),
            advantages.reshape(-1),
            returns.reshape(-1),
            values.reshape(-1),
        )
        return flat, finished

    def _values(self, states: torch.Tensor) -> torch.Tensor:
        """(T, B, S) states -> (T, B, N) every UAV's value."""
        t, b = states.shape[:2]
        ids = self.ids.expand(t, b, -1, -1)
        return self.critic(torch.cat([states[:, :, None, :].expand(-1, -1, self.n, -1), ids], dim=3)).squeeze(
            3
        )

    def _gae_masked(
        self, rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        """GAE(lambda) over (T, B, N) with episode ends: the advantage does not run across ``done``."""
        gamma, lam = float(self.params["gamma"]), float(self.params["gae_lambda"])
        advantages = torch.zeros_like(rewards)
        running = torch.zeros_like(rewards[0])
        for t in reversed(range(rewards.shape[0])):
            delta = rewards[t] + gamma * next_values[t] - values[t]
            running = delta + gamma * lam * torch.where(done[t], 0.0, running)
            advantages[t] = running
        return advantages

    def _batched_record(self, res: Any, b: int) -> Finished:
        """Copy b's episode that ended at ``res``."""
        loss = self.batch.tbs_rate_loss(b, res.final_positions[b])["mean_loss_fraction"]
        stats = EpisodeStats(
            steps=int(res.episode_steps[b]),
            system_return=float(res.episode_returns[b]),
            uav_returns=res.final_uav_returns[b].copy(),
            coverage=float(res.coverage[b]),
            best_coverage=float(res.best_coverage[b]),
            success=bool(res.terminated[b]),
        )
        return Finished(stats, float(loss))

    def _gae(self, rewards: torch.Tensor, values: torch.Tensor, last: torch.Tensor) -> torch.Tensor:
        """GAE(lambda) advantages (T, N) of one episode; ``last`` is V after its last step."""
        gamma, lam = float(self.params["gamma"]), float(self.params["gae_lambda"])
        advantages = torch.zeros_like(rewards)
        running = torch.zeros_like(last)
        next_value = last
        for t in reversed(range(rewards.shape[0])):
            delta = rewards[t] + gamma * next_value - values[t]
            running = delta + gamma * lam * running
            advantages[t] = running
            next_value = values[t]
        return advantages

    def _update(
        self,
        obs: torch.Tensor,
        critic_in: torch.Tensor,
        actions: torch.Tensor,
        old_logp: torch.Tensor,
        advantages: torch.Tensor,
        returns: torch.Tensor,
        old_values: torch.Tensor,
    ) -> dict[str, float]:
        """``update_epochs`` epochs of clipped PPO over minibatches of the rollout."""
        p = self.params
        size = obs.shape[0]
        mb = max(size // int(p["minibatches"]), 1)
        clip = float(p["clip_coef"])
        keys = ("value_loss", "policy_loss", "entropy", "approx_kl", "clipfrac")
        stats: dict[str, list[float]] = {k: [] for k in keys}
        for _ in range(int(p["update_epochs"])):
            order = torch.randperm(size, generator=self.generator).to(self.device)
            for start in range(0, size, mb):
                idx = order[start : start + mb]
                logits = self.actor(obs[idx])
                logp_all = torch.log_softmax(logits, dim=1)
                logp = logp_all.gather(1, actions[idx, None]).squeeze(1)
                entropy = -(logp_all.exp() * logp_all).sum(dim=1).mean()
                log_ratio = logp - old_logp[idx]
                ratio = log_ratio.exp()
                adv = advantages[idx]
                if len(idx) > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                policy_loss = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - clip, 1 + clip)).mean()
                value = self.critic(critic_in[idx]).squeeze(1)
                v_clipped = old_values[idx] + torch.clamp(value - old_values[idx], -clip, clip)
                value_loss = torch.max((value - returns[idx]) ** 2, (v_clipped - returns[idx]) ** 2)
                value_loss = 0.5 * value_loss.mean()
                loss = policy_loss - float(p["ent_coef"]) * entropy + float(p["vf_coef"]) * value_loss
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(
                    [*self.actor.parameters(), *self.critic.parameters()], float(p["max_grad_norm"])
                )
                self.optimizer.step()
                with torch.no_grad():
                    stats["value_loss"].append(float(value_loss))
                    stats["policy_loss"].append(float(policy_loss))
                    stats["entropy"].append(float(entropy))
                    stats["approx_kl"].append(float(((ratio - 1) - log_ratio).mean()))
                    stats["clipfrac"].append(float(((ratio - 1).abs() > clip).float().mean()))
        return {k: float(np.mean(v)) for k, v in stats.items()}

    def _log(self, losses: dict[str, float], step: int) -> None:
        """The update's losses and learning rate at TensorBoard step ``step`` (an episode count)."""
        if self._writer is None:
            return
        for key, value in losses.items():
            self._writer.add_scalar(f"losses/{key}", value, step)
        self._writer.add_scalar("charts/learning_rate", self.optimizer.param_groups[0]["lr"], step)

    # -- files ----------------------------------------------------------------------------------
    def _meta(self) -> dict[str, Any]:
        return {"observation": self.observation_mode, "n_uavs": self.n, "hidden": int(self.params["hidden"])}

    def save(self, path: str | Path) -> None:
        """The actor's state_dict and what it was built for (``torch.save``, no pickled objects)."""
        with atomic_path(path) as tmp:
            torch.save({"actor": self.actor.state_dict(), "meta": self._meta()}, tmp)

    def load(self, path: str | Path) -> None:
        """Read what :meth:`save` wrote (``weights_only=True``)."""
        data = read_torch(path, "agent file")
        if not isinstance(data, dict) or data.get("meta") != self._meta():
            held = data.get("meta") if isinstance(data, dict) else type(data).__name__
            expected = f"a MAPPO actor for {self._meta()} (it holds {short_repr(held, 80)})"
            raise ConfigError("agent file", str(path), expected)
        try:
            self.actor.load_state_dict(data["actor"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise FileError(
                "agent file", path, f"damaged ({type(exc).__name__})", "a MAPPO actor file"
            ) from None

    def checkpoint(self, path: str | Path) -> None:
        """Networks, optimiser, generator state and counters, in the directory ``path``."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
        }
        counters: dict[str, Any] = self.counters()
        if self.batch is not None and self._batch_obs is not None:  # B copies stopped mid-episode
            arrays, rng_states = self.batch.snapshot()
            state["batch"] = {k: torch.as_tensor(v) for k, v in arrays.items()}
            state["batch_obs"] = torch.as_tensor(self._batch_obs)
            counters["batch_rng"] = rng_states
        with atomic_path(path / "state.pt") as tmp:
            torch.save(state, tmp)
        atomic_write_text(path / "counters.json", json.dumps({**counters, "meta": self._meta()}))

    def restore(self, path: str | Path) -> None:
        """Read what :meth:`checkpoint` wrote; training then continues exactly."""
        path = Path(path)
        # on the CPU: the generator's state lives there (load_state_dict moves the rest)
        state = read_torch(path / "state.pt", "checkpoint file")
        counters = read_json(path / "counters.json", "checkpoint file", dict)
        if counters.get("meta") != self._meta():
            raise FileError(
                "checkpoint", path, "another MAPPO's checkpoint", f"a checkpoint for {self._meta()}"
            )
        where = path / "counters.json"
        check_count(counters.get("episode"), where, "checkpoint file", "episode")
        check_count(counters.get("env_steps"), where, "checkpoint file", "env_steps")
        check_number(counters.get("elapsed"), where, "checkpoint file", "elapsed", 0.0)
        try:  # the rest of the base class's counters (uav_steps, held episodes): checked, nothing set
            Agent.restore_counters(SimpleNamespace(simulator=self.simulator), counters)  # type: ignore[arg-type]
        except ValueError as exc:
            raise FileError("checkpoint file", where, str(exc), "a MAPPO checkpoint") from None
        try:
            self.actor.load_state_dict(state["actor"])
            self.critic.load_state_dict(state["critic"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.generator.set_state(state["generator"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            raise FileError(
                "checkpoint file", path / "state.pt", f"damaged ({type(exc).__name__})", "a MAPPO checkpoint"
            ) from None
        self.restore_counters(counters)
        if self.batch is not None and "batch" in state:  # the B copies continue where they stopped
            shape = (self.batch.n_envs, self.n, FEATURES[self.observation_mode])
            bounds = observation_bounds(self.observation_mode)
            obs = checked_tensor(state, "batch_obs", shape, path / "state.pt", bounds=bounds)
            arrays = {k: v.numpy() for k, v in state["batch"].items()}
            self.batch.restore_snapshot(arrays, counters["batch_rng"])
            self._batch_obs = obs.numpy()
