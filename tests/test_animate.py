"""The animation of a changing world: a GIF and a strip of frames are written and readable."""

from __future__ import annotations

import dataclasses

import numpy as np
from PIL import Image

from uavrl.core.config import Config
from uavrl.engine.simulator import Simulator
from uavrl.viz.animate import record_frames, write_gif, write_strip
from uavrl.world.aftershock import apply_failure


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


def test_an_agents_episode_in_a_changing_world_shows_walkers_and_failed_tbss(tmp_path):
    from uavrl.agents import registry

    from uavrl.viz.animate import render_episode

    cfg = Config().with_overrides(
        {
            "uav.battery_steps": 8,
            "world.step_duration_s": 60.0,
            "users.on_grid": False,
            "mobility.user_model": "random_waypoint",
            "mobility.tbs_user_model": "random_waypoint",
            "aftershock.aftershock_mode": "schedule",
            "aftershock.schedule_s": [180.0],
            "aftershock.schedule_tbs": [1],
        }
    )
    sim = Simulator(cfg, record_trajectory=False)
    agent = registry.make_direct("mec_hover", sim, {}, 0)
    frames = render_episode(agent, sim, 3, tmp_path / "e.png", tmp_path / "e.gif", every=4)
    assert [f.step for f in frames] == [0, 4, 8]
    first, last = frames[0].deployment.scenario, frames[-1].deployment.scenario
    assert first.tbs_working[1] and not last.tbs_working[1]  # the frames see the aftershock
    served_by_tbs = first.serving_tbs() >= 0
    moved = (first.users_xy_m != last.users_xy_m).any(axis=1)
    assert moved[served_by_tbs].any() and moved[frames[0].deployment.target_users].any()  # both walk
    with Image.open(tmp_path / "e.gif") as gif:
        assert gif.n_frames == len(frames)
    with Image.open(tmp_path / "e.png") as png:
        assert png.size[0] > 2.5 * png.size[1]  # the frames side by side
