"""Nothing is executed from a run directory: a planted SB3 ``agent.zip`` and ``replay.pkl`` whose
payloads would create a file stay unloaded by ``evaluate`` and ``--resume``; pickles in the files
uavrl does read (``agent.pt``, ``arrays.npz``) are refused with one line."""

from __future__ import annotations

import base64
import json
import os
import pickle
import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from uavrl.experiments.cli import main


class Payload:
    """Unpickling this creates the file ``marker``."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def malicious_sb3_zip(path: Path, payload: bytes) -> None:
    """An archive in SB3's save format whose ``data`` holds a cloudpickle'd object."""
    data = {"policy_class": {":type:": "<class 'type'>", ":serialized:": base64.b64encode(payload).decode()}}
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps(data))
        z.writestr("_stable_baselines3_version", "2.0.0")


@pytest.fixture()
def planted(tmp_path) -> tuple[Path, Path, bytes]:
    run = tmp_path / "dqn"
    argv = ["train", "--agent", "dqn", "--episodes", "2", "--eval-episodes", "1"]
    assert main([*argv, "-o", "uav.battery_steps=5", "--out", str(run)]) == 0
    marker = tmp_path / "pwned"
    payload = pickle.dumps(Payload(marker))
    # the payloads are live: SB3's own loader and pickle do run them
    malicious_sb3_zip(tmp_path / "probe.zip", payload)
    from stable_baselines3.common.save_util import load_from_zip_file

    load_from_zip_file(tmp_path / "probe.zip")
    assert marker.exists()
    marker.unlink()
    pickle.loads(payload)
    assert marker.exists()
    marker.unlink()
    # plant them where SB3's save/load would put them
    malicious_sb3_zip(run / "agent.zip", payload)
    ckpt = run / "checkpoint" / json.loads((run / "checkpoint" / "commit.json").read_text())["checkpoint"]
    for where in (run / "checkpoint", ckpt / "agent", run):
        (where / "replay.pkl").write_bytes(payload)
    malicious_sb3_zip(ckpt / "agent" / "model.zip", payload)
    return run, marker, payload


def test_evaluate_and_resume_never_load_a_planted_pickle(planted, capsys):
    run, marker, _ = planted
    assert main(["evaluate", str(run), "--episodes", "1"]) == 0
    assert not marker.exists()
    commit = run / "checkpoint" / "commit.json"
    commit.write_text(json.dumps({**json.loads(commit.read_text()), "finished": False}))
    assert main(["train", "--resume", str(run)]) == 0
    assert "finished: 2 episodes" in capsys.readouterr().out
    assert not marker.exists()


def test_a_pickle_in_the_files_uavrl_reads_is_refused_in_one_line(planted, capsys):
    import torch

    run, marker, payload = planted
    good = (run / "agent.pt").read_bytes()
    torch.save({"format": "uavrl-sb3-policy-1", "policy": Payload(marker)}, run / "agent.pt")
    capsys.readouterr()
    assert main(["evaluate", str(run), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "agent file" in err and "objects other than tensors" in err and len(err.strip().splitlines()) == 1
    assert not marker.exists()
    (run / "agent.pt").write_bytes(good)
    commit = run / "checkpoint" / "commit.json"
    state = json.loads(commit.read_text())
    commit.write_text(json.dumps({**state, "finished": False}))
    arrays = run / "checkpoint" / state["checkpoint"] / "agent" / "arrays.npz"
    kept = arrays.read_bytes()
    np.savez(arrays, np_keys=np.array([Payload(marker)], dtype=object))
    for target in ("arrays.npz", "state.pt"):
        if target == "state.pt":
            arrays.write_bytes(kept)
            state_pt = arrays.parent / "state.pt"
            shutil.copy(state_pt, arrays.parent / "state.bak")
            torch.save({"format": "uavrl-sb3-policy-1", "policy": Payload(marker)}, state_pt)
        assert main(["train", "--resume", str(run)]) == 2
        err = capsys.readouterr().err
        assert "checkpoint file" in err and len(err.strip().splitlines()) == 1, err
        assert not marker.exists()
