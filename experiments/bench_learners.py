"""``uavrl bench --learners``: end-to-end training throughput beside the simulator alone.

At paper scale (the ``paper`` preset: 8 UAVs, 200 targets, B = 64 batched copies), in UAV
transitions (UAV-steps) per second, every figure of one run taken in the same interleaved rounds
(the machine is shared: its speed moves between rounds by more than the effects measured, so
the ratios are what to read):

- the batched simulator alone (random actions drawn beforehand), and with the ``ego``
  observation that the batched learners act on;
- ``ppo_batch`` and ``mappo_batch`` (:mod:`uavrl.agents.ppo_batch`) training, rollout and PPO
  update included, with the share of their wall-clock spent in the simulator step, the
  observations, the actor/critic calls of the rollout and the update; ``ppo_batch`` with a
  quarter of the update's arithmetic (1 epoch of 16 minibatches) beside its defaults;
- ``dqn_batch`` and ``vdn_batch`` (:mod:`uavrl.agents.dqn_batch`) training, Q calls and gradient
  steps included, with the same shares;
- ``ppo_batch`` and ``mappo_batch`` with the shipped ``agents/configs/ppo_batch_fast.yaml``
  (bfloat16 matrix products: the fastest configuration measured to learn as well as the
  defaults, ``docs/learners/batched-ppo.md``), with the same shares;
- ``ppo_batch`` with its defaults and the pipelined rollout (``pipeline: true``: the next rollout on
  a second thread beside the update), and ``ppo_batch`` and ``mappo_batch`` with the shipped
  ``agents/configs/ppo_batch_throughput.yaml`` (the throughput configuration: the pipelined rollout,
  one epoch of 4 minibatches in bfloat16, 64 copies x 16 steps a rollout: the file's own
  ``n_envs``, the bench's B), with the shares of each thread;
- the CPU time (every thread of the process) per UAV transition of every row;
- the earlier MAPPO (:mod:`uavrl.agents.mappo`, position observations, one epoch) and SB3 PPO
  on the batched VecEnv (n_epochs = 1, batch 256), as in ``uavrl bench --batched``;
- the arithmetic floor: the matrix products' rate measured at the update's shapes in float32
  and bfloat16, and the rate of UAV transitions that the PPO update's multiply-adds alone
  would allow at it (:func:`ppo_flops`); beside it the PPO update alone, in CPU time of its
  one thread per UAV transition (:func:`update_alone_us`), and the part of it the matrix
  products would take at the measured rate.

Written to ``docs/benchmarks-learners.md``.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any

import numba
import numpy as np
from uavrl.experiments.bench import load_now, load_sentence, machine

from uavrl.core.config import preset
from uavrl.core.io import atomic_write_text
from uavrl.engine.batched import BatchedSimulator
from uavrl.engine.ego import EGO_FEATURES
from uavrl.engine.simulator import N_ACTIONS, Simulator

N_ENVS = 64
THROUGHPUT_PARAMS = {"hidden": 32, "update_epochs": 1, "minibatches": 2}
"""A lighter update (``ppo_batch`` with these): how fast the engine lets a PPO learner go when the
update is small; the default parameters are the ones the results pages train with."""
QUARTER_UPDATE = {"update_epochs": 1, "minibatches": 16}
"""``ppo_batch``'s 16 gradient steps per rollout on a quarter of the samples each (its defaults: 4
epochs of 4): a quarter of the update's arithmetic; level with the defaults at 160 episodes of
paper-voice-v1 layouts, below them at 320 (docs/learners/batched-ppo.md)."""
FAST_FILE = "ppo_batch_fast"
"""The shipped parameter file (``agents/configs/``) of the fastest ``ppo_batch`` measured to learn
as well as its defaults on paper-voice-v1 (``docs/learners/batched-ppo.md``)."""
THROUGHPUT_FILE = "ppo_batch_throughput"
"""The shipped parameter file (``agents/configs/``) of the throughput configuration: the update cut
to the issue's 400,000 transitions/s floor and the pipelined rollout (its learning against the
defaults: ``docs/learners/batched-ppo.md``)."""
THROUGHPUT_1X8_FILE = "ppo_batch_throughput_1x8"
"""The second throughput configuration (``agents/configs/``): one epoch of 8 minibatches at 4e-3,
pipelined in bfloat16 (its learning against the defaults: its header)."""
ONE_ROLLOUT_THREAD = {"rollout_threads": 1}
"""The pipelined rollout on one of numba's threads (the update's thread keeps the other core)."""
FLOOR = 400_000
"""The issue's floor: end-to-end UAV transitions/s at paper scale on 2 cores, the update included."""
COMMAND = "uavrl bench --learners --out docs/benchmarks-learners.md"
"""The command that writes the page (printed on it)."""
LEARNERS = (
    "ppo_batch",
    "mappo_batch",
    "ppo_batch_1x16",
    "ppo_batch_light",
    "dqn_batch",
    "vdn_batch",
    "ppo_batch_fast",
    "mappo_batch_fast",
    "ppo_batch_pipelined",
    "ppo_batch_throughput",
    "mappo_batch_throughput",
    "ppo_batch_throughput_1x8",
    "ppo_batch_throughput_1t",
    "dqn_batch_pipelined",
    "ppo_batch_isolated",
    "ppo_batch_throughput_isolated",
)
PIPELINED = (
    "ppo_batch_pipelined",
    "ppo_batch_throughput",
    "mappo_batch_throughput",
    "ppo_batch_throughput_1x8",
    "ppo_batch_throughput_1t",
    "dqn_batch_pipelined",
    "ppo_batch_throughput_isolated",
)
"""The rows whose rollout (DQN: joint step) runs on a second thread beside the update (their
shares overlap)."""


def fast_params(name: str = FAST_FILE) -> dict[str, Any]:
    """The hyperparameters of ``agents/configs/<name>.yaml`` (default ``ppo_batch_fast``)."""
    from uavrl.agents.variants import read_params, shipped_file

    return read_params(shipped_file(name, "uavrl bench --learners"), "parameter file")


def ppo_flops(params: dict[str, Any], features: int, actions: int) -> dict[str, float]:
    """Floating-point operations per UAV transition of ``ppo_batch`` with ``params`` (2 per
    multiply-add of its linear layers; the activations, the losses and Adam not counted).

    Actor ``features -> hidden -> hidden -> actions``, critic ``inputs -> hidden -> hidden -> 1``
    (``inputs`` = 2 x features with the central critic). The rollout runs both forward once per
    transition; each update epoch runs both forward and backward once per sample: the backward
    computes every weight's gradient (the forward's multiply-adds again) and the inputs' gradients
    of the second and third layers (the observation needs none)."""
    h = int(params["hidden"])
    critic_in = 2 * features if params.get("critic") == "central" else features
    actor = features * h + h * h + h * actions
    critic = critic_in * h + h * h + h
    backward_inputs = (h * h + h * actions) + (h * h + h)
    forward = actor + critic
    epoch = forward + forward + backward_inputs
    return {"rollout": 2.0 * forward, "update": 2.0 * epoch * int(params["update_epochs"])}


def gemm_rates(rows: int = 4096, features: int = 71, hidden: int = 64, repeats: int = 50) -> dict[str, float]:
    """FLOP/s of one thread's ``(rows x features) @ (features x hidden)`` and ``(rows x hidden) @
    (hidden x hidden)`` matrix products (the update's first two layers at its 4,096-row
    minibatches), in float32 and in bfloat16, per second of the thread's CPU time (on a shared
    machine the wall clock would also count the time other jobs held the core)."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    out = {}
    try:
        for name, dtype in (("fp32", torch.float32), ("bf16", torch.bfloat16)):
            g = torch.Generator().manual_seed(0)
            mats = [
                (torch.randn(rows, k, generator=g).to(dtype), torch.randn(k, hidden, generator=g).to(dtype))
                for k in (features, hidden)
            ]
            for a, b in mats:
                a @ b  # warm-up
            t0 = time.thread_time()
            for _ in range(repeats):
                for a, b in mats:
                    a @ b
            cpu = time.thread_time() - t0
            out[name] = repeats * sum(2.0 * rows * a.shape[1] * hidden for a, _ in mats) / cpu
    finally:
        torch.set_num_threads(threads)
    return out


UPDATE_ALONE = (
    "ppo_batch",
    "ppo_batch_fast",
    "mappo_batch",
    "mappo_batch_fast",
    "ppo_batch_throughput",
    "ppo_batch_throughput_1x8",
)
"""The learners whose PPO update is also timed alone (:func:`update_alone_us`)."""


def update_alone_us(agent: Any) -> float:
    """CPU time (us, of the calling thread: the update runs on torch's one thread) per UAV
    transition of one PPO update of ``agent`` on its last rollout (advantages included).

    The thread's CPU time, not the wall clock: on a shared machine it leaves out the time other
    jobs held the core. The update changes the agent's weights (a throughput measurement only)."""
    t0 = time.thread_time()
    agent._update(*agent._advantages())
    cpu = time.thread_time() - t0
    return 1e6 * cpu / agent.buf["actions"].numel()


def bench_simulator(
    batch: BatchedSimulator, actions: np.ndarray, observe: bool, cpu: dict[str, float] | None = None
) -> float:
    """UAV-steps/s of ``len(actions)`` batched steps (with the ``ego`` observation when ``observe``);
    ``cpu["us"]``, where given, is set to the process's CPU time (every thread) per UAV-step in us."""
    c0, t0 = time.process_time(), time.perf_counter()
    for a in actions:
        batch.step(a)
        if observe:
            batch.observations("ego")
    wall, steps = time.perf_counter() - t0, len(actions) * int(batch.n_uavs_each.sum())
    if cpu is not None:
        cpu["us"] = 1e6 * (time.process_time() - c0) / steps
    return steps / wall


def bench_learner(agent: Any, joint_steps: int) -> dict[str, float]:
    """Transitions/s of a batched learner's collect steps (PPO: a rollout of ``rollout_steps``
    joint steps and its update; DQN: one joint step and its gradient step) over at least
    ``joint_steps`` joint steps of the batch, its time shares and ``cpu_us``, the process's CPU
    time (every thread) per UAV transition. The finished episodes are not recorded (only the
    learner's work is timed)."""
    before = dict(agent.timing)
    per_collect = int(agent.params.get("rollout_steps", 1))
    done = 0
    c0, t0 = time.process_time(), time.perf_counter()
    while done < joint_steps:
        agent.collect()
        done += per_collect
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    transitions = done * int(agent.batch.n_uavs_each.sum())
    out = {"transitions_per_s": transitions / wall, "wall_s": wall, "cpu_us": 1e6 * cpu / transitions}
    for key, value in agent.timing.items():
        out[f"share_{key}"] = (value - before[key]) / wall
    return out


def bench_sb3_batched(n_envs: int, timesteps: int, cpu: dict[str, float] | None = None) -> float:
    """SB3 PPO transitions/s on the batched VecEnv (n_epochs = 1, batch 256, position observations);
    ``cpu["us"]``, where given, is set to the process's CPU time per transition in us."""
    from stable_baselines3 import PPO

    from uavrl.envs.sb3_vecenv import UAVVecEnv

    venv = UAVVecEnv(BatchedSimulator.copies(n_envs, preset("paper")))
    n_steps = max(timesteps // venv.num_envs, 16)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=n_steps * venv.num_envs)  # warm-up
    before, c0, t0 = model.num_timesteps, time.process_time(), time.perf_counter()
    model.learn(total_timesteps=n_steps * venv.num_envs, reset_num_timesteps=False)
    wall, done = time.perf_counter() - t0, model.num_timesteps - before
    if cpu is not None:
        cpu["us"] = 1e6 * (time.process_time() - c0) / done
    return done / wall


def run_learner_bench(quick: bool = False, out: Path | None = None) -> str:
    """Interleaved rounds of every measurement; print the page and write it to ``out``."""
    from uavrl.agents import registry
    from uavrl.experiments.bench_batched import MAPPO_PARAMS, bench_mappo

    if out is None:
        out = Path("runs/bench-learners-quick.md") if quick else Path("docs/benchmarks-learners.md")
    n_envs = 8 if quick else N_ENVS
    rounds = 1 if quick else 3
    joint_steps = 32 if quick else 128  # 4 rollouts of the PPOs' 32 steps
    cfg = preset("paper")
    batch = BatchedSimulator.copies(n_envs, cfg)
    batch.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 7, (60 if quick else 300, n_envs, batch.n_uavs))
    world = functools.partial(Simulator, cfg, 0, record_trajectory=False)  # each learner on its env view
    make = registry.make_barred
    throughput = fast_params(THROUGHPUT_FILE)
    agents = {
        "ppo_batch": make("ppo_batch", world, {"n_envs": n_envs}, 0),
        "mappo_batch": make("mappo_batch", world, {"n_envs": n_envs}, 0),
        "ppo_batch_1x16": make("ppo_batch", world, {"n_envs": n_envs, **QUARTER_UPDATE}, 0),
        "ppo_batch_light": make("ppo_batch", world, {"n_envs": n_envs, **THROUGHPUT_PARAMS}, 0),
        "dqn_batch": make("dqn_batch", world, {"n_envs": n_envs}, 0),
        "vdn_batch": make("vdn_batch", world, {"n_envs": n_envs}, 0),
        "ppo_batch_fast": make("ppo_batch", world, {**fast_params(), "n_envs": n_envs}, 0),
        "mappo_batch_fast": make("mappo_batch", world, {**fast_params(), "n_envs": n_envs}, 0),
        "ppo_batch_pipelined": make("ppo_batch", world, {"n_envs": n_envs, "pipeline": True}, 0),
        "ppo_batch_throughput": make("ppo_batch", world, {**throughput, "n_envs": n_envs}, 0),
        "mappo_batch_throughput": make("mappo_batch", world, {**throughput, "n_envs": n_envs}, 0),
        "ppo_batch_throughput_1x8": make(
            "ppo_batch", world, {**fast_params(THROUGHPUT_1X8_FILE), "n_envs": n_envs}, 0
        ),
        "ppo_batch_throughput_1t": make(
            "ppo_batch", world, {**throughput, "n_envs": n_envs, "rollout_threads": 1}, 0
        ),
        "dqn_batch_pipelined": make("dqn_batch", world, {"n_envs": n_envs, "pipeline": True}, 0),
        # the same learners with their world in a child process (uavrl.agents.env_process)
        "ppo_batch_isolated": make("ppo_batch", world, {"n_envs": n_envs}, 0, "process"),
        "ppo_batch_throughput_isolated": make(
            "ppo_batch", world, {**throughput, "n_envs": n_envs}, 0, "process"
        ),
    }
    for agent in agents.values():
        agent.plan(10**6)  # the annealing and exploration schedules' horizon
        agent.learn(1)  # builds the batch, compiles and fills DQN's ring past learning_starts
    bench_simulator(batch, actions[:5], True)
    keys = ("sim", "sim_ego", *LEARNERS, "mappo", "sb3", "gemm", "update_alone", "cpu")
    rows: dict[str, list[Any]] = {k: [] for k in keys}
    load_start = load_now()
    for r in range(rounds):
        print(f"round {r + 1}/{rounds} ...", flush=True)
        sim_cpu: dict[str, float] = {}
        ego_cpu: dict[str, float] = {}
        rows["sim"].append(bench_simulator(batch, actions, False, sim_cpu))
        rows["sim_ego"].append(bench_simulator(batch, actions, True, ego_cpu))
        rows["cpu"].append({"sim": sim_cpu["us"], "sim_ego": ego_cpu["us"]})
        for name, agent in agents.items():
            rows[name].append(bench_learner(agent, joint_steps))
        rows["mappo"].append(bench_mappo(n_envs, 1)["transitions_per_s"])
        sb3_cpu: dict[str, float] = {}
        rows["sb3"].append(bench_sb3_batched(n_envs, 2_048 if quick else 16_384, sb3_cpu))
        rows["cpu"][-1]["sb3"] = sb3_cpu["us"]
        rows["gemm"].append(gemm_rates(repeats=5 if quick else 50))
        rows["update_alone"].append({name: update_alone_us(agents[name]) for name in UPDATE_ALONE})
    params = {
        "ppo_batch": agents["ppo_batch"].params,
        "dqn_batch": agents["dqn_batch"].params,
        "ppo_batch_fast": agents["ppo_batch_fast"].params,
        "mappo_batch_fast": agents["mappo_batch_fast"].params,
        "ppo_batch_throughput": agents["ppo_batch_throughput"].params,
        "ppo_batch_throughput_1x8": agents["ppo_batch_throughput_1x8"].params,
    }
    text = "\n".join(report(rows, n_envs, quick, params, MAPPO_PARAMS, load_start))
    print(text)
    atomic_write_text(out, text + "\n")
    print(f"written to {out}")
    return text


def _median(values: list[float]) -> float:
    return float(np.median(values))


def report(
    rows: dict[str, list[Any]],
    n_envs: int,
    quick: bool,
    params: dict[str, dict[str, Any]],
    mappo_params: dict,
    load_start: float | None = None,
) -> list[str]:
    """The page: rates (median over rounds), ratios, and each batched learner's time shares.

    ``params``: the hyperparameters of ``ppo_batch`` and ``dqn_batch`` as timed. ``load_start``:
    the 1-minute load average when the measurement began (the page states it beside the load at
    the end)."""
    sim = _median(rows["sim"])
    rate = {k: _median(rows[k]) for k in ("sim", "sim_ego", "mappo", "sb3")}
    for name in LEARNERS:
        rate[name] = _median([x["transitions_per_s"] for x in rows[name]])
    shown = {k: v for k, v in params["ppo_batch"].items() if k not in ("critic",)}
    shown_dqn = {k: v for k, v in params["dqn_batch"].items() if k not in ("mixer",)}
    lines = [
        "# Benchmarks: the batched learners beside the simulator alone",
        "",
        f"Written by `{COMMAND if not quick else 'uavrl bench --learners --quick'}` on "
        f"{time.strftime('%Y-%m-%d')}. "
        f"Machine: {machine()}; numba threading layer {numba.threading_layer()}, "
        f"{numba.get_num_threads()} numba threads.",
        f"Paper scale: the `paper` preset, B = {n_envs} batched copies of 8 UAVs and 200 targets. "
        f"Every rate is the median of {len(rows['sim'])} interleaved rounds of one run; "
        + load_sentence(load_start, load_now()),
        "",
        f"`ppo_batch` and `mappo_batch` (`agents/ppo_batch.py`): `{shown}`, `ego` observations; "
        f"`dqn_batch` and `vdn_batch` (`agents/dqn_batch.py`): `{shown_dqn}`; "
        f"MAPPO (`agents/mappo.py`): `{mappo_params}`; SB3 PPO: n_epochs = 1, batch 256, the "
        "batched VecEnv, position observations. "
        f"`{THROUGHPUT_FILE}.yaml`: `{_shown(params, THROUGHPUT_FILE)}`.",
        "",
        "CPU us per transition: the process's CPU time (every thread: numba's, torch's and the "
        "pipelined rollout's) per UAV transition; on 2 cores a rate of R transitions/s needs at "
        f"most 2e6 / R of it ({FLOOR:,}/s: {2e6 / FLOOR:.1f} us).",
        "",
        "| what | UAV transitions/s | vs the simulator alone | CPU us per transition |",
        "|---|---|---|---|",
    ]
    names = {
        "sim": "batched simulator alone (random actions)",
        "sim_ego": "batched simulator + `ego` observation",
        "ppo_batch": "`ppo_batch` training (rollout + update)",
        "mappo_batch": "`mappo_batch` training (centralised critic)",
        "ppo_batch_1x16": f"`ppo_batch` with `{QUARTER_UPDATE}`",
        "ppo_batch_light": f"`ppo_batch` with `{THROUGHPUT_PARAMS}`",
        "dqn_batch": "`dqn_batch` training (shared Q-network)",
        "vdn_batch": "`vdn_batch` training (summed joint value)",
        "ppo_batch_fast": f"`ppo_batch@{FAST_FILE}.yaml` training",
        "mappo_batch_fast": f"`mappo_batch@{FAST_FILE}.yaml` training",
        "ppo_batch_pipelined": "`ppo_batch` with `{'pipeline': True}` (the rollout beside the update)",
        "ppo_batch_throughput": f"`ppo_batch@{THROUGHPUT_FILE}.yaml` training (pipelined)",
        "mappo_batch_throughput": f"`mappo_batch@{THROUGHPUT_FILE}.yaml` training (pipelined)",
        "ppo_batch_throughput_1x8": f"`ppo_batch@{THROUGHPUT_1X8_FILE}.yaml` training (pipelined)",
        "ppo_batch_throughput_1t": f"`ppo_batch@{THROUGHPUT_FILE}.yaml` with `{ONE_ROLLOUT_THREAD}`",
        "dqn_batch_pipelined": "`dqn_batch` with `{'pipeline': True}` (the joint step beside the update)",
        "ppo_batch_isolated": "`ppo_batch` training, its world in a child process (`--isolation process`; "
        "CPU: the learner's process only)",
        "ppo_batch_throughput_isolated": f"`ppo_batch@{THROUGHPUT_FILE}.yaml`, its world in a child "
        "process (CPU: the learner's process only)",
        "mappo": "MAPPO (`agents/mappo.py`) training",
        "sb3": "SB3 PPO on the batched VecEnv",
    }
    cpu = _cpu_us(rows)
    for key, label in names.items():
        us = f"{cpu[key]:.2f}" if key in cpu else "not measured"
        lines.append(f"| {label} | {rate[key]:,.0f} | {rate[key] / sim:.3f} | {us} |")
    lines += [
        "",
        f"`ppo_batch` against MAPPO: {rate['ppo_batch'] / rate['mappo']:.2f}x; against SB3 PPO on the "
        f"batched VecEnv: {rate['ppo_batch'] / rate['sb3']:.2f}x; with `{QUARTER_UPDATE}`: "
        f"{rate['ppo_batch_1x16'] / rate['ppo_batch']:.2f}x its rate; with `{FAST_FILE}.yaml` "
        f"({_fast_shown(params)}): {rate['ppo_batch_fast'] / rate['ppo_batch']:.2f}x its rate, "
        f"`mappo_batch` {rate['mappo_batch_fast'] / rate['mappo_batch']:.2f}x; against SB3 PPO "
        f"{rate['ppo_batch_fast'] / rate['sb3']:.2f}x. "
        f"The pipelined rollout alone: {rate['ppo_batch_pipelined'] / rate['ppo_batch']:.2f}x "
        f"`ppo_batch`'s rate. `{THROUGHPUT_FILE}.yaml`: "
        f"{rate['ppo_batch_throughput'] / rate['ppo_batch']:.2f}x "
        f"`ppo_batch`'s rate, {rate['ppo_batch_throughput'] / rate['sb3']:.2f}x SB3 PPO's, "
        f"{rate['ppo_batch_throughput'] / sim:.3f} of the simulator alone; `mappo_batch` with it "
        f"{rate['mappo_batch_throughput'] / rate['mappo_batch']:.2f}x its rate; with "
        f"`{ONE_ROLLOUT_THREAD}` (its rollout on one numba thread) "
        f"{rate['ppo_batch_throughput_1t'] / rate['ppo_batch_throughput']:.2f}x its rate. `dqn_batch` with "
        f"its pipeline: {rate['dqn_batch_pipelined'] / rate['dqn_batch']:.2f}x its rate.",
        "",
        f"**The floor ({FLOOR:,} UAV transitions/s end to end, the update included):** "
        + _floor_sentence(rate, names),
        "",
        "## Where a batched learner's wall-clock goes (median share over the rounds)",
        "",
        "| learner | simulator step | `ego` observation | rollout inference | update | rest |",
        "|---|---|---|---|---|---|",
    ]
    for name in (n for n in LEARNERS if n not in PIPELINED):
        shares = {k: _median([x[k] for x in rows[name]]) for k in rows[name][0] if k.startswith("share_")}
        parts = [shares[f"share_{k}"] for k in ("simulator", "observation", "inference", "update")]
        lines.append(
            f"| {names[name]} | "
            + " | ".join(f"{v:.0%}" for v in parts)
            + f" | {max(1 - sum(parts), 0):.0%} |"
        )
    lines += [""] + pipelined_lines(rows, names)
    lines += [
        "The learner's share of a training run is everything but the simulator step: "
        + ", ".join(
            f"{names[n]} {1 - _median([x['share_simulator'] for x in rows[n]]):.0%}" for n in LEARNERS
        )
        + ".",
        "",
    ]
    if rows.get("gemm"):
        lines += floor_lines(rows, rate, params)
    return lines


def _cpu_us(rows: dict[str, list[Any]]) -> dict[str, float]:
    """The median CPU us per transition of every row that measured it."""
    out: dict[str, float] = {}
    for key in ("sim", "sim_ego", "sb3"):
        got = [x[key] for x in rows.get("cpu") or [] if key in x]
        if got:
            out[key] = _median(got)
    for name in LEARNERS:
        got = [x["cpu_us"] for x in rows.get(name) or [] if "cpu_us" in x]
        if got:
            out[name] = _median(got)
    return out


def _floor_sentence(rate: dict[str, float], names: dict[str, str]) -> str:
    """Which rows reach the floor, and how far the throughput configuration is from it."""
    best = max(LEARNERS, key=lambda n: rate[n])
    over = [n for n in LEARNERS if rate[n] >= FLOOR]
    return (
        f"`ppo_batch@{THROUGHPUT_FILE}.yaml` {rate['ppo_batch_throughput']:,.0f} "
        f"({rate['ppo_batch_throughput'] / FLOOR:.2f} of it), `mappo_batch` with it "
        f"{rate['mappo_batch_throughput']:,.0f} ({rate['mappo_batch_throughput'] / FLOOR:.2f}); "
        f"`ppo_batch@{THROUGHPUT_1X8_FILE}.yaml` {rate['ppo_batch_throughput_1x8']:,.0f} "
        f"({rate['ppo_batch_throughput_1x8'] / FLOOR:.2f}); "
        f"the fastest batched learner in this run: {names[best]} at {rate[best]:,.0f}. "
        + (
            f"At or above it: {', '.join(names[n] for n in over)}."
            if over
            else "No learner reached it in this run."
        )
    )


def pipelined_lines(rows: dict[str, list[Any]], names: dict[str, str]) -> list[str]:
    """The pipelined learners' shares: the rollout's thread and the update's thread overlap, so
    each thread's parts are its own share of the wall-clock."""
    lines = [
        "The pipelined learners (the rollout, or DQN's joint step, on a second thread beside the "
        "update): each thread's "
        "parts as shares of the wall-clock; the two threads overlap, so the row does not sum to 100%. "
        "`waiting` is the update's thread waiting for the rollout after its update (0%: the update "
        "bounds the run; the rollout's share near 100%: the rollout does).",
        "",
        "| learner | rollout: simulator step | `ego` observation | inference | update | waiting |",
        "|---|---|---|---|---|---|",
    ]
    for name in PIPELINED:
        if not rows.get(name):
            continue
        shares = {
            k: _median([x.get(f"share_{k}", 0.0) for x in rows[name]])
            for k in ("simulator", "observation", "inference", "update", "wait")
        }
        lines.append(f"| {names[name]} | " + " | ".join(f"{v:.0%}" for v in shares.values()) + " |")
    lines.append("")
    return lines


def _shown(params: dict[str, dict[str, Any]], name: str) -> str:
    """A configuration's parameters that differ from ``ppo_batch``'s defaults as timed."""
    got, default = params.get(name, {}), params["ppo_batch"]
    return str({k: v for k, v in got.items() if default.get(k) != v and k != "n_envs"})


def _fast_shown(params: dict[str, dict[str, Any]]) -> str:
    fast, default = params.get("ppo_batch_fast", {}), params["ppo_batch"]
    return ", ".join(f"{k}: {v}" for k, v in fast.items() if default.get(k) != v and k != "n_envs") or "-"


def floor_lines(
    rows: dict[str, list[Any]], rate: dict[str, float], params: dict[str, dict[str, Any]]
) -> list[str]:
    """The arithmetic floor: the update's multiply-adds at the measured matrix-product rates."""

    gemm = {k: _median([x[k] for x in rows["gemm"]]) for k in ("fp32", "bf16")}
    lines = [
        "## The arithmetic floor",
        "",
        f"One thread's matrix products at the update's shapes (4,096 rows, {EGO_FEATURES} -> 64 and "
        f"64 -> 64), per second of its CPU time: float32 {gemm['fp32'] / 1e9:.0f} GFLOP/s, bfloat16 "
        f"{gemm['bf16'] / 1e9:.0f} GFLOP/s. The rate the PPO update's multiply-adds alone would allow "
        "at that rate, on one core and on two (perfect scaling, nothing else running: the simulator, "
        "the observation, the activations, the losses and Adam all cost more), beside the rate "
        "measured above:",
        "",
        "| learner | update FLOP per UAV transition | at that rate, 1 core | 2 cores | measured |",
        "|---|---|---|---|---|",
    ]
    base = params["ppo_batch"]
    cases = {
        "ppo_batch": base,
        "mappo_batch": {**base, "critic": "central"},
        "ppo_batch_fast": params.get("ppo_batch_fast"),
        "mappo_batch_fast": params.get("mappo_batch_fast"),
        "ppo_batch_throughput": params.get("ppo_batch_throughput"),
        "ppo_batch_throughput_1x8": params.get("ppo_batch_throughput_1x8"),
    }
    for name, p in cases.items():
        if not p:
            continue
        flops = ppo_flops(p, EGO_FEATURES, N_ACTIONS)["update"]
        speed = gemm["bf16" if p.get("precision") == "bf16" else "fp32"]
        lines.append(
            f"| `{name}`{' (bfloat16)' if p.get('precision') == 'bf16' else ''} | {flops:,.0f} | "
            f"{speed / flops:,.0f} | {2 * speed / flops:,.0f} | {rate[name]:,.0f} |"
        )
    lines.append("")
    if rows.get("update_alone"):
        lines += update_alone_lines(rows, gemm, cases)
    return lines


def update_alone_lines(
    rows: dict[str, list[Any]], gemm: dict[str, float], cases: dict[str, dict[str, Any] | None]
) -> list[str]:
    """The PPO update alone: CPU us per transition, the rate it alone allows on one core, and the
    part of it the matrix products take at the measured rate."""
    lines = [
        "The PPO update alone (one update on the learner's last rollout, advantages included; CPU "
        "time of its one thread per UAV transition, median over the rounds), beside the time its "
        "matrix products alone take at the rate above:",
        "",
        "| learner | update, us of CPU per transition | transitions/s it alone allows, 1 core "
        "| matrix products at that rate, us | the rest, us |",
        "|---|---|---|---|---|",
    ]
    for name in UPDATE_ALONE:
        p = cases.get(name)
        if not p or name not in rows["update_alone"][0]:
            continue
        us = _median([x[name] for x in rows["update_alone"]])
        flops = ppo_flops(p, EGO_FEATURES, N_ACTIONS)["update"]
        products = 1e6 * flops / gemm["bf16" if p.get("precision") == "bf16" else "fp32"]
        lines.append(
            f"| `{name}` | {us:.2f} | {1e6 / us:,.0f} | {products:.2f} | {max(us - products, 0):.2f} |"
        )
    lines.append("")
    return lines
