"""The marl-eval export, checked field by field against marl-eval's documented raw-data layout.

marl-eval's README ("Data Structure for Raw Experiment data") and its ``DiagnoseData`` checks:
``{environment: {task: {algorithm: {run_k: {step_k: {"step_count": int, metric: [value per
evaluation episode], ...}, ..., "absolute_metrics": {metric: [10 x the evaluation episodes]}}}}}}``,
keys lower case, no comma in an algorithm's name, the same algorithms, runs, steps and metrics
everywhere, and ``absolute_metrics`` the last key of a run (``create_matrices_for_rliable`` takes
``steps[-1]`` as the absolute metrics).
"""

from __future__ import annotations

import json
import math

import pytest
from uavrl.experiments.board.export import MARL_EVAL_ENV, MARL_EVAL_METRICS
from uavrl.experiments.leaderboard import run_leaderboard

from uavrl.tasks.registry import get_task


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("board")
    run_leaderboard(
        ["paper-1level"],
        ["mec_hover", "tabular_coarse"],
        out,
        layouts=2,
        sensitivity=False,
        budget_steps=[500, 2000],
    )
    return json.loads((out / "report" / "leaderboard" / "marl_eval.json").read_text())


def test_the_export_has_marl_evals_documented_layout(exported):
    task = get_task("paper-1level")
    assert list(exported) == [MARL_EVAL_ENV]
    tasks = exported[MARL_EVAL_ENV]
    assert list(tasks) == [task.id]
    algorithms = tasks[task.id]
    # the certified bound is a row wherever the bound cache covers every layout of the cell
    assert {"mec_hover", "tabular_coarse", "planner", "bound"} <= set(algorithms)
    assert set(algorithms) <= {"mec_hover", "tabular_coarse", "planner", "bound", "certified"}
    for name, runs in algorithms.items():
        assert name == name.lower() and "," not in name
        assert list(runs) == [f"run_{k}" for k in range(1, len(runs) + 1)]
        for run in runs.values():
            keys = list(run)
            assert keys[-1] == "absolute_metrics"
            assert keys[:-1] == [f"step_{k}" for k in range(1, len(keys))]
            counts = []
            for step in keys[:-1]:
                entry = run[step]
                assert set(entry) == {"step_count", *MARL_EVAL_METRICS}
                assert isinstance(entry["step_count"], int) and not isinstance(entry["step_count"], bool)
                counts.append(entry["step_count"])
                for metric in MARL_EVAL_METRICS:
                    values = entry[metric]
                    assert isinstance(values, list) and len(values) == task.eval_episodes
                    assert all(isinstance(v, float) and math.isfinite(v) for v in values)
            assert counts == sorted(counts)
            absolute = run["absolute_metrics"]
            assert set(absolute) == set(MARL_EVAL_METRICS)
            assert all(isinstance(v, float) and math.isfinite(v) for m in absolute.values() for v in m)


def test_every_algorithm_has_the_same_runs_steps_and_metrics(exported):
    """What DiagnoseData checks before marl-eval aggregates (check_runs, check_steps,
    check_metric); and a learner's absolute metric has 10x its evaluation episodes."""
    (algorithms,) = exported[MARL_EVAL_ENV].values()
    n_runs = {len(runs) for runs in algorithms.values()}
    n_steps = {len(run) for runs in algorithms.values() for run in runs.values()}
    metrics = {
        tuple(sorted(set(e) - {"step_count"}))
        for r in algorithms.values()
        for run in r.values()
        for e in run.values()
    }
    assert n_runs == {2} and n_steps == {3} and metrics == {tuple(sorted(MARL_EVAL_METRICS))}
    learner = algorithms["tabular_coarse"]["run_1"]
    assert len(learner["absolute_metrics"]["coverage"]) == 10 * len(learner["step_1"]["coverage"])
    # the learner's step counts are the UAV transitions it trained (>= each budget point)
    assert learner["step_1"]["step_count"] >= 500 and learner["step_2"]["step_count"] >= 2000


MARL_EVAL_MISSING = (
    "marl-eval is not installed. Its package id-marl-eval pins pandas==1.4.4, which has no wheel "
    "for Python 3.11 and whose sdist does not build here, so it is no extra of this project. Its "
    "loader needs only numpy and colorama: pip install --no-deps id-marl-eval colorama"
)


def test_marl_evals_own_pipeline_reads_the_export(exported):
    """marl-eval's loader and aggregation (``data_process_pipeline``, then the (runs x tasks) and
    (runs x tasks x steps) matrices its rliable tools take) read the export, and the matrices
    hold each run's mean of the values the export carries."""
    dp = pytest.importorskip("marl_eval.utils.data_processing_utils", reason=MARL_EVAL_MISSING)
    raw = json.loads(json.dumps(exported))  # the pipeline changes its input
    processed = dp.data_process_pipeline(raw, metrics_to_normalize=[])
    final, curves = dp.create_matrices_for_rliable(processed, MARL_EVAL_ENV, metrics_to_normalize=[])
    (task,) = exported[MARL_EVAL_ENV]
    algorithms = exported[MARL_EVAL_ENV][task]
    assert sorted(curves["extra"]["algorithm_list"]) == sorted(algorithms)
    for metric in MARL_EVAL_METRICS:
        for algo, runs in algorithms.items():
            ordered = [runs[k] for k in sorted(runs, key=lambda k: int(k.split("_")[1]))]
            want = [sum(r["absolute_metrics"][metric]) / len(r["absolute_metrics"][metric]) for r in ordered]
            got = final[f"mean_{metric}"][algo]
            assert got.shape == (len(runs), 1)
            assert sorted(got[:, 0].tolist()) == pytest.approx(sorted(want))
            steps = [k for k in ordered[0] if k.startswith("step_")]
            assert curves[f"mean_{metric}"][algo].shape == (len(runs), 1, len(steps))
            for j, step in enumerate(steps):
                vals = [sum(r[step][metric]) / len(r[step][metric]) for r in ordered]
                assert sorted(curves[f"mean_{metric}"][algo][:, 0, j].tolist()) == pytest.approx(sorted(vals))
