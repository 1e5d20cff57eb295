"""TensorBoard as a person sees it: two agents of one small experiment, the scalars page opened in
headless Chromium, the shared tags and both runs on it.

Skipped (with the reason) when no Chromium is installed (Debian: ``apt-get install chromium``) or
TensorBoard is missing.
"""

from __future__ import annotations

import contextlib
import shutil
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import yaml
from uavrl.experiments.cli import main
from uavrl.experiments.records import EPISODE_TAGS

BROWSER = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(BROWSER is None, reason="no Chromium to look with (apt-get install -y chromium)"),
]
# the colours TensorBoard gives its first two runs (the run selector's checkboxes and curves)
RUN_COLOURS = ((255, 112, 67), (0, 119, 187))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _chromium(url: str, *args: str) -> subprocess.CompletedProcess:
    cmd = [
        BROWSER,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--window-size=1400,1000",
        "--virtual-time-budget=20000",
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def tensorboard(tmp_path_factory):
    pytest.importorskip("tensorboard")
    root = tmp_path_factory.mktemp("tb")
    spec = {
        "name": "tbview",
        "output": str(root / "exp"),
        "seeds": [0],
        "budget": {"episodes": 4, "eval_episodes": 1},
        "scenarios": [
            {"name": "paper", "preset": "paper", "overrides": {"uav.battery_steps": 10, "users.n_users": 120}}
        ],
        "agents": ["random_walk", "mec_hover"],
    }
    (root / "tiny.yaml").write_text(yaml.safe_dump(spec))
    assert main(["run", str(root / "tiny.yaml"), "--no-summary"]) == 0
    port = _free_port()
    exe = Path(sys.executable).with_name("tensorboard")
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "tensorboard.main"]
    proc = subprocess.Popen(
        [*cmd, "--logdir", str(root / "exp"), "--host", "127.0.0.1", "--port", str(port)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(120):
            with contextlib.suppress(OSError):
                urllib.request.urlopen(f"{url}/data/runs", timeout=2).read()
                break
            if proc.poll() is not None:
                pytest.fail("tensorboard exited at start")
            time.sleep(1)
        else:
            pytest.fail("tensorboard did not answer within 120 s")
        yield url, root
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_scalars_page_shows_the_shared_tags_of_both_agents(tensorboard):
    url, root = tensorboard
    # the page as rendered (the time-series dashboard renders tags and runs into the DOM)
    dom = _chromium(f"{url}/#timeseries", "--dump-dom").stdout
    runs = ["paper/random_walk/seed0/tb", "paper/mec_hover/seed0/tb"]
    for run in runs:
        assert run in dom, f"run {run} not on the page"
    for tag in EPISODE_TAGS.values():
        assert tag in dom, f"tag {tag} not on the page"
    # the scalars page as an image: both runs' colours are drawn in the chart area
    shot = root / "scalars.png"
    _chromium(f"{url}/#scalars", f"--screenshot={shot}")
    from PIL import Image

    pixels = np.asarray(Image.open(shot).convert("RGB")).astype(int)
    charts = pixels[200:, 350:]  # right of the run selector, below the header
    for colour in RUN_COLOURS:
        near = (np.abs(charts - np.array(colour)).sum(axis=2) < 30).sum()
        assert near > 200, f"run colour {colour} not drawn ({near} pixels)"
