"""Building environments in forked children: no OpenMP pool may survive a fork.

Each case runs in a fresh interpreter under a timeout, so a regression (the child waiting forever
at an OpenMP barrier in scikit-learn's clustering) fails the test instead of hanging the suite.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="no fork on Windows")


def run_isolated(code: str, timeout_s: float = 120.0) -> str:
    """Run ``code`` in a fresh interpreter; fail (not hang) if it does not finish in time.

    The interpreter leads its own process group, so a timeout ends its forked children too.
    """
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["OMP_NUM_THREADS"] = "2"  # a pool of more than one thread, as on any multi-core machine
    proc = subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=ROOT,
        start_new_session=True,
    )
    try:
        out, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"deadlock: the forked environments did not come up within {timeout_s:.0f} s")
    assert proc.returncode == 0, err[-3000:]
    return out


def test_async_vector_env_builds_under_fork_after_parent_clustered():
    out = run_isolated(
        """
        import gymnasium as gym
        from uavrl.envs.gym_env import UAVBSEnv

        UAVBSEnv(n_users=120)  # the parent clusters first, as a user building one env would
        envs = gym.vector.AsyncVectorEnv(
            [lambda: UAVBSEnv(n_users=120) for _ in range(2)], context="fork"
        )
        obs, _ = envs.reset(seed=0)
        obs, r, term, trunc, _ = envs.step(envs.action_space.sample())
        envs.close()
        print("ok", obs.shape, r.shape)
        """
    )
    assert out.startswith("ok (2,")


def test_children_cluster_safely_after_the_parent_ran_threaded_sklearn():
    """A parent that ran scikit-learn's OpenMP code on many threads itself: the children still build."""
    out = run_isolated(
        """
        import gymnasium as gym
        import numpy as np
        from sklearn.cluster import Birch
        from uavrl.envs.gym_env import UAVBSEnv

        pts = np.random.default_rng(0).uniform(size=(4000, 2))
        Birch(threshold=0.01, n_clusters=None).fit(pts)  # threaded: leaves a pool alive
        envs = gym.vector.AsyncVectorEnv(
            [lambda: UAVBSEnv(n_users=120) for _ in range(2)], context="fork"
        )
        envs.reset(seed=0)
        envs.close()
        print("ok")
        """
    )
    assert out.strip() == "ok"
