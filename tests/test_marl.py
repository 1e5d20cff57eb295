"""The TorchRL face and the BenchMARL task (the ``marl`` extra; skipped when it is not installed)."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("torchrl", reason="the marl extra (pip install .[marl]) is not installed: no torchrl")

from uavrl.envs.pettingzoo_env import UAVBSParallelEnv  # noqa: E402
from uavrl.envs.torchrl_env import GROUP, make_torchrl_env  # noqa: E402

pytestmark = pytest.mark.filterwarnings(
    "ignore:PettingZoo in TorchRL is tested:UserWarning", "ignore::DeprecationWarning:torchrl.*"
)

SMALL = {"users.n_users": 120, "uav.battery_steps": 12}


def test_torchrl_env_steps_as_the_pettingzoo_face():
    """Same actions, same rewards, observations and episode end as the PettingZoo face."""
    env = make_torchrl_env(overrides=SMALL)
    twin = UAVBSParallelEnv(overrides=SMALL)
    td = env.reset()
    obs, _ = twin.reset()
    n = len(twin.possible_agents)
    assert td[GROUP, "observation"].shape == (n, 3)
    np.testing.assert_allclose(td[GROUP, "observation"].numpy(), np.stack(list(obs.values())))
    rng = np.random.default_rng(0)
    for t in range(12):
        actions = rng.integers(0, 7, n)
        td[GROUP, "action"] = torch.as_tensor(actions)
        td = env.step(td)
        obs, rewards, term, trunc, _ = twin.step(
            {a: int(actions[k]) for k, a in enumerate(twin.possible_agents)}
        )
        nxt = td["next"]
        np.testing.assert_allclose(nxt[GROUP, "reward"].numpy()[:, 0], list(rewards.values()), rtol=1e-6)
        np.testing.assert_allclose(nxt[GROUP, "observation"].numpy(), np.stack(list(obs.values())))
        assert bool(nxt["done"]) == (any(term.values()) or any(trunc.values()))
        if bool(nxt["done"]):
            assert t == 11 or any(term.values())  # the battery of 12 steps ends it at the latest
            break
        td = td["next"]


ALGORITHMS = ["MappoConfig", "IppoConfig", "VdnConfig", "QmixConfig"]
"""BenchMARL's on-policy (MAPPO, IPPO) and off-policy value-factorisation (VDN, QMIX) learners."""


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_benchmarl_algorithm_runs_a_few_iterations(tmp_path, algorithm):
    pytest.importorskip("benchmarl", reason="the marl extra (pip install .[marl]) is not installed")
    import benchmarl.algorithms
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from uavrl.envs.benchmarl_task import UavrlTask

    algorithm_config = getattr(benchmarl.algorithms, algorithm).get_from_yaml()
    task = UavrlTask.PAPER.get_task({"preset": "paper", "overrides": SMALL, "scenario_seed": 0})
    cfg = ExperimentConfig.get_from_yaml()
    cfg.sampling_device = cfg.train_device = cfg.buffer_device = "cpu"
    cfg.max_n_iters, cfg.max_n_frames = 2, None
    cfg.on_policy_collected_frames_per_batch = 48
    cfg.on_policy_n_envs_per_worker = 2
    cfg.on_policy_n_minibatch_iters = 1
    cfg.on_policy_minibatch_size = 24
    cfg.off_policy_collected_frames_per_batch = 48
    cfg.off_policy_n_envs_per_worker = 2
    cfg.off_policy_n_optimizer_steps = 2
    cfg.off_policy_train_batch_size = 24
    cfg.off_policy_memory_size = 1000
    cfg.off_policy_init_random_frames = 0
    cfg.evaluation = cfg.render = cfg.create_json = False
    cfg.loggers = []
    cfg.checkpoint_interval = 0
    cfg.save_folder = str(tmp_path)
    experiment = Experiment(
        task=task,
        algorithm_config=algorithm_config,
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=cfg,
    )
    learned = [p for loss in experiment.losses.values() for p in loss.parameters()]
    before = [p.detach().clone() for p in learned]
    experiment.run()
    assert experiment.n_iters_performed == 2
    assert experiment.total_frames == 96
    assert any(not torch.equal(a, b) for a, b in zip(before, learned))  # something was trained
