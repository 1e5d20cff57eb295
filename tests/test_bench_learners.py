"""uavrl bench --learners' page: every learner's rate beside the simulator alone, the ratios, the shares."""

from __future__ import annotations

from uavrl.experiments.bench_learners import LEARNERS, report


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
    assert text.count("| 25% | 25% | 10% | 30% | 10% |") == len(LEARNERS)
