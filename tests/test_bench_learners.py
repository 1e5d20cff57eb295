"""uavrl bench --learners' page: every learner's rate beside the simulator alone, the ratios, the shares."""

from __future__ import annotations

from uavrl.experiments.bench_learners import LEARNERS, PIPELINED, report


def test_the_page_has_a_row_and_shares_per_learner_and_the_ratios_of_one_run(monkeypatch):
    import numba

    monkeypatch.setattr(numba, "threading_layer", lambda: "tbb")  # no parallel call ran in this test
    shares = {"share_simulator": 0.25, "share_observation": 0.25, "share_inference": 0.1, "share_update": 0.3}
    rows = {"sim": [1000.0, 3000.0, 2000.0], "sim_ego": [500.0] * 3, "mappo": [100.0] * 3, "sb3": [50.0] * 3}
    for i, name in enumerate(LEARNERS):
        rows[name] = [{"transitions_per_s": 100.0 * (i + 1), **shares}] * 3
    params = {"ppo_batch": {"n_envs": 64, "critic": "local"}, "dqn_batch": {"n_envs": 64, "mixer": "none"}}
    text = "\n".join(report(rows, 64, False, params, {}, 1.0))
    assert "| batched simulator alone (random actions) | 2,000 | 1.000 |" in text  # the median round
    assert "| `dqn_batch` training (shared Q-network) | 500 | 0.250 |" in text
    # ppo_batch 100 against MAPPO 100 and SB3 50; ppo_batch_1x16 at 300
    assert "against MAPPO: 1.00x; against SB3 PPO on the batched VecEnv: 2.00x" in text
    assert "minibatches': 16}`: 3.00x its rate" in text
    assert text.count("| 25% | 25% | 10% | 30% | 10% |") == len(LEARNERS) - len(PIPELINED)
    assert "uavrl bench --learners --out docs/benchmarks-learners.md" in text  # the command, on the page


def test_the_page_states_cpu_per_transition_the_floor_and_the_pipelined_threads_shares(monkeypatch):
    import numba

    monkeypatch.setattr(numba, "threading_layer", lambda: "tbb")
    shares = {"share_simulator": 0.3, "share_observation": 0.3, "share_inference": 0.2, "share_update": 0.6}
    rows = {"sim": [2e6] * 3, "sim_ego": [8e5] * 3, "mappo": [1e5] * 3, "sb3": [1e5] * 3}
    for name in LEARNERS:
        rows[name] = [{"transitions_per_s": 1e5, "cpu_us": 9.0, **shares}] * 3
    rows["ppo_batch_throughput"] = [
        {"transitions_per_s": r, "cpu_us": 5.0, **shares, "share_wait": 0.4} for r in (3e5, 5e5, 4e5)
    ]
    rows["cpu"] = [{"sim": 0.5, "sim_ego": 1.0, "sb3": 12.0}] * 3
    params = {"ppo_batch": {"n_envs": 64, "critic": "local"}, "dqn_batch": {"n_envs": 64, "mixer": "none"}}
    text = "\n".join(report(rows, 64, False, params, {}, 1.0))
    assert "| batched simulator alone (random actions) | 2,000,000 | 1.000 | 0.50 |" in text
    assert "| SB3 PPO on the batched VecEnv | 100,000 | 0.050 | 12.00 |" in text
    assert "| MAPPO (`agents/mappo.py`) training | 100,000 | 0.050 | not measured |" in text
    assert "| `ppo_batch@ppo_batch_throughput.yaml` training (pipelined) | 400,000 | 0.200 | 5.00 |" in text
    assert "`ppo_batch@ppo_batch_throughput.yaml` 400,000 (1.00 of it)" in text  # the median round
    assert "At or above it: `ppo_batch@ppo_batch_throughput.yaml` training (pipelined)." in text
    # the second throughput file: its own row, its place in the floor sentence
    assert (
        "| `ppo_batch@ppo_batch_throughput_1x8.yaml` training (pipelined) | 100,000 | 0.050 | 9.00 |" in text
    )
    assert "`ppo_batch@ppo_batch_throughput_1x8.yaml` 100,000 (0.25);" in text
    # dqn_batch's pipeline: its row and its ratio to the unpipelined dqn_batch
    assert "| `dqn_batch` with `{'pipeline': True}` (the joint step beside the update) | 100,000 |" in text
    assert "`dqn_batch` with its pipeline: 1.00x its rate." in text
    # the throughput file with its rollout on one numba thread, beside the file as it is
    assert "| `ppo_batch@ppo_batch_throughput.yaml` with `{'rollout_threads': 1}` | 100,000 |" in text
    assert "with `{'rollout_threads': 1}` (its rollout on one numba thread) 0.25x its rate." in text
    # the pipelined row: the rollout's parts and the update's overlap, the wait beside them
    assert (
        "| `ppo_batch@ppo_batch_throughput.yaml` training (pipelined) | 30% | 30% | 20% | 60% | 40% |" in text
    )


def test_the_update_flops_are_what_torch_counts_in_a_forward_and_backward():
    """ppo_flops against torch's own count of the matrix products (FlopCounterMode) of the actor
    and critic forward and backward on a minibatch, per sample and epoch, and by hand."""
    import torch
    from torch.utils.flop_counter import FlopCounterMode
    from uavrl.agents.mappo import FastTanh, mlp
    from uavrl.experiments.bench_learners import ppo_flops

    rows, f, h, a = 32, 71, 64, 7
    for critic, critic_in in (("local", f), ("central", 2 * f)):
        actor = mlp(f, h, a, out_std=0.01, activation=FastTanh)
        value = mlp(critic_in, h, 1, out_std=1.0, activation=FastTanh)
        obs, big = torch.randn(rows, f), torch.randn(rows, critic_in)
        with FlopCounterMode(display=False) as counter:
            loss = torch.log_softmax(actor(obs), 1).sum() + value(big).sum()
            loss.backward()
        params = {"hidden": h, "update_epochs": 3, "critic": critic}
        got = ppo_flops(params, f, a)
        assert got["update"] == 3 * counter.get_total_flops() / rows
        with FlopCounterMode(display=False) as counter, torch.no_grad():
            actor(obs), value(big)
        assert got["rollout"] == counter.get_total_flops() / rows
    # by hand, the local critic at 4 epochs: forward 17,792 multiply-adds (actor 9,088, critic
    # 8,704), backward 17,792 (weights) + 8,704 (inputs of layers 2 and 3): 44,288 an epoch
    assert ppo_flops({"hidden": 64, "update_epochs": 4}, 71, 7)["update"] == 2 * 44_288 * 4


def test_the_page_states_the_arithmetic_floor_beside_the_measured_rate(monkeypatch):
    import numba

    monkeypatch.setattr(numba, "threading_layer", lambda: "tbb")
    shares = {"share_simulator": 0.25, "share_observation": 0.25, "share_inference": 0.1, "share_update": 0.3}
    rows = {"sim": [1000.0] * 3, "sim_ego": [500.0] * 3, "mappo": [100.0] * 3, "sb3": [50.0] * 3}
    for name in LEARNERS:
        rows[name] = [{"transitions_per_s": 100.0, **shares}] * 3
    rows["gemm"] = [{"fp32": 50e9, "bf16": 200e9}] * 3
    base = {"n_envs": 64, "hidden": 64, "update_epochs": 4, "critic": "local"}
    fast = {**base, "precision": "bf16"}
    params = {
        "ppo_batch": base,
        "dqn_batch": {"n_envs": 64, "mixer": "none"},
        "ppo_batch_fast": fast,
        "mappo_batch_fast": {**fast, "critic": "central"},
    }
    text = "\n".join(report(rows, 64, False, params, {}, 1.0))
    # 354,304 FLOP per transition at 50 GFLOP/s: 141,122 transitions/s on one core (141,121.7)
    assert "| `ppo_batch` | 354,304 | 141,122 | 282,243 | 100 |" in text
    assert "| `ppo_batch_fast` (bfloat16) | 354,304 | 564,487 | 1,128,974 | 100 |" in text
    assert "(precision: bf16)" in text


def test_the_page_states_the_update_alone_beside_its_matrix_products(monkeypatch):
    import numba

    monkeypatch.setattr(numba, "threading_layer", lambda: "tbb")
    shares = {"share_simulator": 0.25, "share_observation": 0.25, "share_inference": 0.1, "share_update": 0.3}
    rows = {"sim": [1000.0] * 3, "sim_ego": [500.0] * 3, "mappo": [100.0] * 3, "sb3": [50.0] * 3}
    for name in LEARNERS:
        rows[name] = [{"transitions_per_s": 100.0, **shares}] * 3
    rows["gemm"] = [{"fp32": 50e9, "bf16": 200e9}] * 3
    alone = [8.0, 10.0, 30.0]  # the median round's 10 us per transition
    rows["update_alone"] = [{"ppo_batch": us, "ppo_batch_fast": us / 2} for us in alone]
    base = {"n_envs": 64, "hidden": 64, "update_epochs": 4, "critic": "local"}
    params = {"ppo_batch": base, "dqn_batch": {"n_envs": 64}, "ppo_batch_fast": {**base, "precision": "bf16"}}
    text = "\n".join(report(rows, 64, False, params, {}, 1.0))
    # 354,304 FLOP at 50 GFLOP/s: 7.09 us of the 10 (2.91 left); bf16 at 200 GFLOP/s: 1.77 of 5
    assert "| `ppo_batch` | 10.00 | 100,000 | 7.09 | 2.91 |" in text
    assert "| `ppo_batch_fast` | 5.00 | 200,000 | 1.77 | 3.23 |" in text
    assert "mappo_batch_fast` |" not in text.split("The PPO update alone")[1]  # not timed: no row
