"""The animation of a changing world: a GIF and a strip of frames are written and readable."""

from __future__ import annotations

import dataclasses

import numpy as np
from PIL import Image

from uavrl.aftershock import apply_failure
from uavrl.animate import record_frames, write_gif, write_strip
from uavrl.config import Config
from uavrl.simulator import Simulator


def test_gif_and_strip_show_every_frame(tmp_path):
    sim = Simulator(Config().with_overrides(battery_steps=6), record_trajectory=False)
    frames = record_frames(sim, lambda s: np.zeros(s.n_uavs, dtype=np.int64), seed=0, every=2)
    assert [f.step for f in frames] == [0, 2, 4, 6]
    # a frame whose world has lost a TBS draws it as crashed
    failed, _ = apply_failure(frames[-1].deployment, 1, frames[-1].uav_xyz_m)
    frames[-1] = dataclasses.replace(frames[-1], deployment=failed)
    write_gif(frames, tmp_path / "a.gif", fps=2)
    write_strip(frames, tmp_path / "a.png", panels=3)
    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.n_frames == len(frames)
    with Image.open(tmp_path / "a.png") as png:
        assert png.size[0] > 2.5 * png.size[1]  # three panels side by side
