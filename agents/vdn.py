"""VDN in PyTorch, written the CleanRL way: one file, the algorithm top to bottom.

Value decomposition (Sunehag et al., 2018, "Value-Decomposition Networks For Cooperative
Multi-Agent Learning") for the N UAVs of one simulator:

- **one Q-network shared by every UAV** (parameter sharing): ``Q(o_n, id_n, a)`` over the UAV's
  own observation (``rich`` by default, 9 features, see :mod:`uavrl.engine.observation`; the replay
  buffer holds two observations per joint transition, so ``local``'s 260 features cost 29x the
  memory) and its one-hot index;
- **the joint value is the sum** ``Q_tot(o, a) = sum_n Q(o_n, id_n, a_n)``, trained by TD on the
  team reward (the paper's system reward r_sys, divided by N so that it lies in [-1, 0]); each
  UAV then acts greedily on its own term, so decentralised greedy actions maximise ``Q_tot``;
- double-DQN targets: ``r + gamma * sum_n Q_target(o'_n, argmax_a Q(o'_n, a))``, zero after a
  success (terminal), bootstrapped after a battery-out (a time limit);
- a replay buffer of joint transitions, epsilon-greedy exploration decayed linearly over the
  first ``exploration_fraction`` of the training budget's joint steps, a hard target update
  every ``target_update`` gradient steps, the Huber loss, Adam.

It is the agent template's (:mod:`uavrl.agents.base`) shape: :meth:`VDNAgent.train_episode`
plays one episode and learns during it; the base class owns the loop, the counters and the
records.

Reproducibility: every random number (the episode seeds, the exploration draws, the replay
samples) comes from one ``torch.Generator`` seeded by the agent's seed. With ``device: cpu`` and
``torch_threads: 1`` two runs with one seed are bit-identical, and a run resumed from a
checkpoint (networks, optimiser, generator, the replay buffer and the counters, all tensors:
``torch.save``, read back with ``weights_only=True``) equals the uninterrupted run.

Defaults: CleanRL's DQN values scaled to this task's episodes (300 joint steps), not tuned.
Losses are written under ``<log_dir>/vdn`` (``losses/td_loss``, ``losses/q_values``,
``charts/epsilon``); the harness writes the tags every agent shares.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray
from torch import nn
from uavrl.agents.base import Agent
from uavrl.agents.devices import DeviceName
from uavrl.agents.env_view import observe_env

from uavrl.core.config import Choice, Number
from uavrl.core.errors import ConfigError, FileError, short_repr
from uavrl.core.io import atomic_path, atomic_write_text
from uavrl.core.loaders import check_count, check_number, read_json, read_torch
from uavrl.engine.observation import FEATURES, check_mode
from uavrl.engine.simulator import N_ACTIONS, Simulator


def q_network(inputs: int, hidden: int) -> nn.Sequential:
    """Two ReLU hidden layers of ``hidden`` units, one output per action."""
    layers = [nn.Linear(inputs, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU()]
    return nn.Sequential(*layers, nn.Linear(hidden, N_ACTIONS))


class VDNAgent(Agent):
    """VDN: one Q-network shared by the UAVs, the joint value their sum, TD on the team reward."""

    name = "vdn"
    observation_mode = "rich"
    file_suffix = ".pt"
    defaults = {
        "observation": "rich",
        "hidden": 128,
        "learning_rate": 5.0e-4,
        "gamma": 0.95,
        "buffer_size": 20_000,
        "batch_size": 128,
        "learning_starts": 1_000,
        "train_freq": 4,
        "target_update": 250,
        "exploration_fraction": 0.5,
        "epsilon_start": 1.0,
        "epsilon_end": 0.05,
        "max_grad_norm": 10.0,
        "device": "cpu",
        "torch_threads": 1,
    }
    param_checks = {
        "observation": Choice(tuple(FEATURES)),
        "hidden": Number(1, 4096, integer=True),
        "learning_rate": Number(0.0, 1.0, low_open=True),
        "gamma": Number(0.0, 1.0),
        "buffer_size": Number(1, 10_000_000, integer=True),
        "batch_size": Number(1, 100_000, integer=True),
        "learning_starts": Number(0, 10_000_000, integer=True),
        "train_freq": Number(1, 100_000, integer=True),
        "target_update": Number(1, 10_000_000, integer=True),
        "exploration_fraction": Number(0.0, 1.0, low_open=True),
        "epsilon_start": Number(0.0, 1.0),
        "epsilon_end": Number(0.0, 1.0),
        "max_grad_norm": Number(0.0, 1e6, low_open=True),
        "torch_threads": Number(1, 256, integer=True),
        "device": DeviceName(),
    }

    def __init__(self, simulator: Simulator, params: dict[str, Any] | None = None, seed: int = 0):
        super().__init__(simulator, params, seed)  # checks every hyperparameter (param_checks)
        p = self.params
        if str(p["device"]).startswith("cuda") and not torch.cuda.is_available():
            raise ConfigError(f"agents.{self.name}.device", p["device"], "'cpu' (no CUDA device is visible)")
        self.observation_mode = check_mode(p["observation"])
        torch.set_num_threads(int(p["torch_threads"]))
        self.device = torch.device(p["device"])
        self.n = simulator.n_uavs
        self.ids = torch.eye(self.n, device=self.device)  # one-hot UAV index, appended to inputs
        features = FEATURES[self.observation_mode]
        torch.manual_seed(self.seed)  # only the initial weights below draw from the global RNG
        self.q = q_network(features + self.n, int(p["hidden"])).to(self.device)
        self.q_target = q_network(features + self.n, int(p["hidden"])).to(self.device)
        self.q_target.load_state_dict(self.q.state_dict())
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=float(p["learning_rate"]))
        self.generator = torch.Generator(device="cpu").manual_seed(self.seed)
        size = int(p["buffer_size"])
        self.buffer = {  # joint transitions; ``filled`` of them, the next written at ``cursor``
            "obs": torch.zeros((size, self.n, features)),
            "actions": torch.zeros((size, self.n), dtype=torch.int64),
            "rewards": torch.zeros(size),
            "next_obs": torch.zeros((size, self.n, features)),
            "terminal": torch.zeros(size, dtype=torch.bool),
        }
        self.cursor = 0
        self.filled = 0
        self.gradient_steps = 0
        self.epsilon = float(p["epsilon_start"])
        self._writer: Any = None

    # -- hooks ----------------------------------------------------------------------------------
    def set_log_dir(self, path: str | Path) -> None:
        """Write the losses under ``path/vdn``."""
        from torch.utils.tensorboard import SummaryWriter

        super().set_log_dir(path)
        # its steps are gradient steps: on a resume, drop only what came after the checkpoint
        self._writer = SummaryWriter(str(Path(path) / "vdn"), purge_step=self.gradient_steps + 1)

    # -- acting ---------------------------------------------------------------------------------
    def _inputs(self, obs: torch.Tensor) -> torch.Tensor:
        """(..., N, F) observations -> (..., N, F + N) with each UAV's one-hot index."""
        return torch.cat([obs, self.ids.expand(*obs.shape[:-2], -1, -1)], dim=-1)

    def _greedy(self, obs: NDArray[np.float32]) -> torch.Tensor:
        with torch.no_grad():
            q = self.q(self._inputs(torch.as_tensor(obs, device=self.device)))
        return q.argmax(dim=-1).cpu()

    def act(self, observation: NDArray[np.float32], simulator: Simulator) -> NDArray[np.int64]:
        """The greedy joint action: each UAV's best action on its own term of Q_tot."""
        return self._greedy(observation).numpy().astype(np.int64)

    def epsilon_at(self, env_steps: int) -> float:
        """Linear decay over the first exploration_fraction of the budget's joint steps."""
        p = self.params
        episodes = max(self.total_episodes or 0, self._target, 1)  # without plan(): learn's target
        budget = episodes * int(self.simulator.config.uav.battery_steps)
        frac = min(env_steps / max(float(p["exploration_fraction"]) * budget, 1.0), 1.0)
        return float(p["epsilon_start"]) + frac * (float(p["epsilon_end"]) - float(p["epsilon_start"]))

    # -- learning -------------------------------------------------------------------------------
    def train_episode(self, simulator: Simulator) -> float:
        """One episode with epsilon-greedy actions, a gradient step every ``train_freq`` steps."""
        p = self.params
        seed = int(torch.randint(0, 2**62, (1,), generator=self.generator))
        simulator.reset(seed=seed)
        obs = observe_env(simulator, self.observation_mode)
        steps = 0
        while not simulator.done:
            self.epsilon = self.epsilon_at(self.env_steps + steps)
            actions = self._greedy(obs)
            explore = torch.rand(self.n, generator=self.generator) < self.epsilon
            random = torch.randint(0, N_ACTIONS, (self.n,), generator=self.generator)
            actions = torch.where(explore, random, actions)
            result = simulator.step(actions.numpy().astype(np.int64))
            next_obs = observe_env(simulator, self.observation_mode)
            self._store(obs, actions, result.system_reward / self.n, next_obs, result.terminated)
            obs = next_obs
            steps += 1
            if self.filled >= max(int(p["learning_starts"]), int(p["batch_size"])) and (
                (self.env_steps + steps) % int(p["train_freq"]) == 0
            ):
                self._gradient_step()
        return self.epsilon

    def _store(self, obs, actions, reward: float, next_obs, terminal: bool) -> None:
        b, i = self.buffer, self.cursor
        b["obs"][i] = torch.as_tensor(obs)
        b["actions"][i] = actions
        b["rewards"][i] = reward
        b["next_obs"][i] = torch.as_tensor(next_obs)
        b["terminal"][i] = bool(terminal)
        self.cursor = (i + 1) % b["rewards"].shape[0]
        self.filled = min(self.filled + 1, b["rewards"].shape[0])

    def joint_target(
        self, rewards: torch.Tensor, next_obs: torch.Tensor, terminal: torch.Tensor
    ) -> torch.Tensor:
        """(B,) TD targets r + gamma * sum_n Q_target(o'_n, argmax_a Q(o'_n, a)), r alone if terminal.

        ``next_obs`` (B, N, F + N) with the one-hot indices (double DQN: the online network picks
        each UAV's action, the target network values it).
        """
        with torch.no_grad():
            best = self.q(next_obs).argmax(dim=-1, keepdim=True)
            next_tot = self.q_target(next_obs).gather(-1, best).squeeze(-1).sum(dim=1)
            return rewards + float(self.params["gamma"]) * torch.where(terminal, 0.0, next_tot)

    def _gradient_step(self) -> None:
        """One Adam step on the Huber TD loss of Q_tot over a replay minibatch."""
        p, dev = self.params, self.device
        idx = torch.randint(0, self.filled, (int(p["batch_size"]),), generator=self.generator)
        obs = self._inputs(self.buffer["obs"][idx].to(dev))  # (B, N, F + N)
        next_obs = self._inputs(self.buffer["next_obs"][idx].to(dev))
        actions = self.buffer["actions"][idx].to(dev)
        rewards = self.buffer["rewards"][idx].to(dev)
        terminal = self.buffer["terminal"][idx].to(dev)
        target = self.joint_target(rewards, next_obs, terminal)
        q_taken = self.q(obs).gather(-1, actions[..., None]).squeeze(-1)  # (B, N)
        q_tot = q_taken.sum(dim=1)
        loss = nn.functional.smooth_l1_loss(q_tot, target)
        self.optimizer.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.q.parameters(), float(p["max_grad_norm"]))
        self.optimizer.step()
        self.gradient_steps += 1
        if self.gradient_steps % int(p["target_update"]) == 0:
            self.q_target.load_state_dict(self.q.state_dict())
        if self._writer is not None and self.gradient_steps % 50 == 0:
            self._writer.add_scalar("losses/td_loss", float(loss.detach()), self.gradient_steps)
            self._writer.add_scalar("losses/q_values", float(q_tot.detach().mean()), self.gradient_steps)
            self._writer.add_scalar("charts/epsilon", self.epsilon, self.gradient_steps)

    # -- files ----------------------------------------------------------------------------------
    def _meta(self) -> dict[str, Any]:
        return {"observation": self.observation_mode, "n_uavs": self.n, "hidden": int(self.params["hidden"])}

    def save(self, path: str | Path) -> None:
        """The Q-network's state_dict and what it was built for (``torch.save``, no pickles)."""
        with atomic_path(path) as tmp:
            torch.save({"q": self.q.state_dict(), "meta": self._meta()}, tmp)

    def load(self, path: str | Path) -> None:
        """Read what :meth:`save` wrote (``weights_only=True``)."""
        data = read_torch(path, "agent file")  # on the CPU: load_state_dict moves it
        if not isinstance(data, dict) or data.get("meta") != self._meta():
            held = data.get("meta") if isinstance(data, dict) else type(data).__name__
            expected = f"a VDN Q-network for {self._meta()} (it holds {short_repr(held, 80)})"
            raise ConfigError("agent file", str(path), expected)
        try:
            self.q.load_state_dict(data["q"])
        except (KeyError, TypeError, ValueError, RuntimeError) as exc:
            raise FileError(
                "agent file", path, f"damaged ({type(exc).__name__})", "a VDN Q-network file"
            ) from None

    def checkpoint(self, path: str | Path) -> None:
        """Networks, optimiser, generator, replay buffer and counters, in the directory ``path``."""
        path = Path(path)
        path.mkdir(parents=True, exist_ok=True)
        state = {
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "generator": self.generator.get_state(),
            "buffer": self.buffer,
        }
        with atomic_path(path / "state.pt") as tmp:
            torch.save(state, tmp)
        counters = {
            **self.counters(),
            "cursor": self.cursor,
            "filled": self.filled,
            "gradient_steps": self.gradient_steps,
            "epsilon": self.epsilon,
            "meta": self._meta(),
        }
        atomic_write_text(path / "counters.json", json.dumps(counters))

    def restore(self, path: str | Path) -> None:
        """Read what :meth:`checkpoint` wrote; training then continues exactly."""
        path = Path(path)
        counters = read_json(path / "counters.json", "checkpoint file", dict)
        if counters.get("meta") != self._meta():
            raise ConfigError("checkpoint", str(path), f"a VDN checkpoint for {self._meta()}")
        # on the CPU: the generator's state and the replay buffer live there (the networks' and
        # the optimiser's tensors move to the device as they are loaded)
        state = read_torch(path / "state.pt", "checkpoint file")
        where = path / "counters.json"
        for key in ("cursor", "filled", "gradient_steps", "episode", "env_steps"):
            check_count(counters.get(key), where, "checkpoint file", key)
        check_number(counters.get("elapsed"), where, "checkpoint file", "elapsed", 0.0)
        check_number(counters.get("epsilon"), where, "checkpoint file", "epsilon", 0.0, 1.0)
        buffer = state.get("buffer") if isinstance(state, dict) else None
        if not isinstance(buffer, dict) or any(
            key not in self.buffer or getattr(value, "shape", None) != self.buffer[key].shape
            for key, value in buffer.items()
        ):  # checked before anything is overwritten
            raise ConfigError("checkpoint", str(path), "a replay buffer of this agent's buffer_size")
        try:
            self.q.load_state_dict(state["q"])
            self.q_target.load_state_dict(state["q_target"])
            self.optimizer.load_state_dict(state["optimizer"])
            self.generator.set_state(state["generator"])
        except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as exc:
            raise FileError(
                "checkpoint file", path / "state.pt", f"damaged ({type(exc).__name__})", "a VDN checkpoint"
            ) from None
        self.buffer = dict(state["buffer"])
        self.restore_counters(counters)
        self.cursor, self.filled = int(counters["cursor"]), int(counters["filled"])
        self.gradient_steps, self.epsilon = int(counters["gradient_steps"]), float(counters["epsilon"])
