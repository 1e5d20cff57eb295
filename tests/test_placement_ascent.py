"""``placement_ascent``: the window ascent ends where no single UAV's move within its window
serves more UEs (checked by brute force with the simulator's own what-if evaluation), never below
its start; the command refuses bad input in one line before any search."""

from __future__ import annotations

import pytest
from uavrl.experiments import placement_ascent as pa

from uavrl.core.errors import ConfigError
from uavrl.tasks import planner

SMALL = {"channel.rate_threshold_bps": 8000.0}


@pytest.mark.parametrize("window", [1, 2])
def test_the_window_ascent_ends_at_a_local_optimum_of_its_window(small_urban, window):
    sim = small_urban(SMALL, seed=10)
    start = sim.fixed_start.copy()
    pos = pa.window_ascent(sim, start, window)
    total = int(sim.evaluate_at(pos).sum())
    assert total >= int(sim.evaluate_at(start).sum())
    levels = range(sim.grid.n_levels)
    for n in range(sim.n_uavs):  # brute force: every node within the window, every level
        for dx in range(-window, window + 1):
            for dy in range(-window, window + 1):
                x, y = int(pos[n, 0]) + dx, int(pos[n, 1]) + dy
                if not sim.masks.allowed(n, x, y):
                    continue
                for z in levels:
                    trial = pos.copy()
                    trial[n] = (x, y, z)
                    if len({tuple(p) for p in trial}) < len(trial):
                        continue  # another UAV's node
                    assert int(sim.evaluate_at(trial).sum()) <= total


def test_a_wider_window_reaches_the_full_ascent_on_a_small_area(small_urban):
    # a window wider than every area scans each area whole: the plan's first ascent from the
    # same start (its lattice is every node on these small areas)
    sim = small_urban(SMALL, seed=10)
    centres = planner.circle_centres(sim)
    wide = pa.window_ascent(sim, centres, 10_000)
    full = planner.plan(sim, restarts=0)
    assert int(sim.evaluate_at(wide).sum()) == full.served


@pytest.mark.parametrize(
    "argv, field",
    [
        (["--task", "paper-rate-v1", "--windows", "0,3"], "--windows"),
        (["--task", "paper-rate-v1", "--windows", "3,3"], "--windows"),
        (["--task", "paper-rate-v1", "--windows", "a"], "--windows"),
        (["--task", "paper-rate-v1", "--layouts", "11"], "--layouts"),
        (["--task", "aftershock-v2"], "--task"),
    ],
)
def test_bad_input_is_refused_before_any_search(argv, field, tmp_path, monkeypatch):
    monkeypatch.setattr(pa, "layout_row", lambda *a: pytest.fail("searched"))
    with pytest.raises(ConfigError) as err:
        pa.main([*argv, "--md", str(tmp_path / "a.md")])
    assert field in str(err.value) and not (tmp_path / "a.md").exists()


def test_the_page_has_a_row_per_layout_and_the_mean(tmp_path, monkeypatch):
    def row(task, layout, windows):
        return {
            "layout": layout,
            "circle": 0.7,
            "from_circle": {"1": 0.7, "3": 0.8},
            "from_deployment": {"1": 0.1, "3": 0.3},
            "full_ascent": 0.9 + 0.01 * (layout % 2),
            "reference_offset_nodes": 10.0,
            "reference_offset_levels": 1.0,
        }

    monkeypatch.setattr(pa, "layout_row", row)
    page = tmp_path / "a.md"
    assert pa.main(["--task", "paper-rate-v1", "--layouts", "2", "--windows", "1,3", "--md", str(page)]) == 0
    text = page.read_text()
    assert "| circle centres | circle + w1 | circle + w3 | deploy + w1 | deploy + w3 |" in text
    assert "| mean | 0.700 | 0.700 | 0.800 | 0.100 | 0.300 | 0.905 | 10.0 | 1.0 |" in text
