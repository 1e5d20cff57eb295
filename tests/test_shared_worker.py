"""The runs one process does one after another (``uavrl run --jobs 1``) share one evaluation
worker: started once, kept between runs, discarded after a run that failed; the worker keeps the
worlds of the configuration it evaluates and drops the others' past :data:`MAX_BUILT`. (That the
shared worker's evaluations are the ones each run's own worker gives: test_harness's
``test_results_do_not_depend_on_jobs``, whose pool runs each start their own.)"""

from __future__ import annotations

import json

from uavrl.experiments import eval_worker, runner
from uavrl.experiments.launch import launch
from uavrl.experiments.spec import parse_experiment

from tests.test_harness import spec_dict
from uavrl.core.config import preset


class Counted:
    """A stand-in for the evaluation worker's handle: counts its starts and closes."""

    started = 0
    closed = 0

    def __init__(self) -> None:
        Counted.started += 1

    def close(self) -> None:
        Counted.closed += 1


def test_the_runs_of_one_process_start_one_evaluation_worker(tmp_path, monkeypatch):
    started = []
    real = runner.EvalWorker

    def counted() -> eval_worker.EvalWorker:
        started.append(1)
        return real()

    monkeypatch.setattr(runner, "EvalWorker", counted)
    runs = parse_experiment(spec_dict(tmp_path, agents=["tabular"], seeds=[0, 1, 2], episodes=3)).runs()
    launch(runs, jobs=1, show_progress=False)
    assert len(started) == 1  # for three learning-track runs
    for r in runs:
        assert json.loads((r.run_dir / "run.json").read_text())["status"] == "finished"
        assert runner.records.read_csv(r.run_dir / "eval.csv")  # each evaluated through it


def test_a_shared_worker_outlives_a_run_but_not_a_failed_one(monkeypatch):
    monkeypatch.setattr(runner, "EvalWorker", Counted)
    Counted.started = Counted.closed = 0
    shared = runner.SharedWorker()
    first = shared.get()
    assert shared.get() is first and Counted.started == 1
    shared.close()
    assert Counted.closed == 1
    again = shared.get()  # the next run starts a new one
    assert again is not first and Counted.started == 2
    shared.discard()
    own = runner.SharedWorker()  # a run's own worker (no shared one) is ended with the run
    own.get()
    own.close()
    assert (Counted.started, Counted.closed) == (3, 3)


def test_an_evaluator_keeps_a_shared_worker_unless_its_run_failed(monkeypatch):
    monkeypatch.setattr(runner, "EvalWorker", Counted)
    Counted.started = Counted.closed = 0
    shared = runner.SharedWorker()
    shared.get()
    evaluator = runner.Evaluator.__new__(runner.Evaluator)  # the worker part only
    evaluator._own, evaluator._slot = None, shared
    evaluator.close()
    assert Counted.closed == 0 and shared.get() is not None and Counted.started == 1
    evaluator.close(failed=True)  # it may have been left inside an evaluation
    assert Counted.closed == 1
    shared.get()
    assert Counted.started == 2


def test_a_worker_starting_an_evaluation_drops_other_configurations_past_the_bound():
    cfg = preset("paper").with_overrides({"users.n_users": 40})
    mine = json.dumps(cfg.to_dict(), sort_keys=True)
    sims = {("other", k): object() for k in range(eval_worker.MAX_BUILT)}
    sims[(mine, 3)] = kept = object()
    start = {"config": cfg.to_dict(), "episodes": 1, "episode_seeds": [0], "mode": "position", "layouts": [3]}
    eval_worker._Evaluation(start, sims)
    assert sims == {(mine, 3): kept}
    few = {("other", 0): object(), (mine, 3): kept}
    eval_worker._Evaluation(start, few)  # under the bound: nothing dropped
    assert len(few) == 2
