"""Each finished seed of a study kept on disk, so a killed study resumes from the seeds it finished.

``learner_results`` writes every finished run (one seed, or one seed on one layout) atomically to
``<out>.seeds/seed<S>[-layout<L>].json`` beside its ``--out`` file, with the study's settings
(:func:`study_spec`); ``--resume`` reads back those whose settings equal the command's and trains
only the others. The folder is removed once ``--out`` is written.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.core.loaders import parse_json, read_bytes

MAX_SEED_FILE_BYTES = 64 * 1024 * 1024
"""The largest per-seed file read back (bytes; a run of 100 evaluations on 50 layouts is ~0.5 MB)."""

BY_LAYOUT = ("agent", "circle", "baseline")
"""The run's fields keyed by layout (integers in memory, strings in JSON)."""


def seeds_folder(out: Path) -> Path:
    """The folder beside ``out`` holding the study's finished seeds while it runs."""
    out = Path(out)
    return out.with_name(out.name + ".seeds")


def seed_file(folder: Path, seed: int, train_on: int | None) -> Path:
    """One run's file: ``seed<S>.json``, or ``seed<S>-layout<L>.json`` for a per-layout run."""
    where = "" if train_on is None else f"-layout{int(train_on)}"
    return Path(folder) / f"seed{int(seed)}{where}.json"


def study_spec(**settings: Any) -> dict[str, Any]:
    """The settings a finished run must share with the command to be reused (JSON-normalised)."""
    return json.loads(json.dumps(settings, sort_keys=True))


def write_finished(path: Path, spec: dict[str, Any], run: dict[str, Any]) -> None:
    """Write one finished run with the study's ``spec``, atomically (a kill keeps the old file)."""
    atomic_write_text(path, strict_json({"spec": spec, "run": run}) + "\n")


def read_finished(path: Path, spec: dict[str, Any]) -> dict[str, Any] | None:
    """The run stored at ``path`` (None when there is none); refused in one line when the file is
    unreadable (a FileError) or was written by a study of other settings (naming the first that
    differs)."""
    if not Path(path).exists():
        return None
    data = parse_json(read_bytes(path, "finished seed", MAX_SEED_FILE_BYTES), path, "finished seed", dict)
    stored, run = data.get("spec"), data.get("run")
    if not isinstance(stored, dict) or not isinstance(run, dict):
        raise ConfigError("--resume", str(path), "a finished seed of this study (it has no spec and run)")
    for key in sorted(set(spec) | set(stored)):
        if stored.get(key) != spec.get(key):
            raise ConfigError(
                "--resume",
                str(path),
                f"a finished seed of this command (it has {key}={stored.get(key)!r}, "
                f"the command {spec.get(key)!r}; remove {Path(path).parent} to start afresh)",
            )
    for field in BY_LAYOUT:
        if isinstance(run.get(field), dict):
            run[field] = {int(k): v for k, v in run[field].items()}
    return run


def remove_folder(folder: Path) -> None:
    """Remove the finished seeds once the study's result is written (absent: nothing to do)."""
    shutil.rmtree(folder, ignore_errors=True)
