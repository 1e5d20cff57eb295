"""Each finished seed of a study kept on disk, so a killed study resumes from the seeds it finished.

``learner_results`` writes every finished run (one seed, or one seed on one layout) atomically to
``<out>.seeds/seed<S>[-layout<L>].json`` beside its ``--out`` file, with the study's settings
(:func:`study_spec`); ``--resume`` reads back those whose settings equal the command's and trains
only the others (every file is read and checked before the first seed trains, so a damaged or
foreign one is refused at once, not after hours). Once ``--out`` is written the command's own
files are removed as one unit (:func:`remove_finished`), and the folder with them when nothing else
is left in it (a finished seed of another ``--seeds`` list stays).
"""

from __future__ import annotations

import contextlib
import json
import math
import re
from pathlib import Path
from typing import Any

from uavrl.core.errors import ConfigError
from uavrl.core.io import atomic_write_text, strict_json
from uavrl.core.loaders import parse_json, read_bytes

MAX_SEED_FILE_BYTES = 64 * 1024 * 1024
"""The largest per-seed file read back (bytes; a run of 100 evaluations on 50 layouts is ~0.5 MB)."""

SEED_NAME = re.compile(r"seed\d+(-layout-?\d+)?\.json")
"""The name of a finished-seed file (:func:`seed_file`)."""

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


def read_finished(
    path: Path,
    spec: dict[str, Any],
    seed: int | None = None,
    trained_on: int | None = None,
    layouts: list[int] | None = None,
) -> dict[str, Any] | None:
    """The run stored at ``path`` (None when there is none); refused in one line when the file is
    unreadable (a FileError), was written by a study of other settings (naming the first that
    differs), or does not hold the run of ``seed`` (and ``trained_on``) scored on ``layouts``."""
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
    _check_run(path, run, seed, trained_on, layouts)
    for field in BY_LAYOUT:
        run[field] = {int(k): v for k, v in run[field].items()}
    return run


def _is_number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _check_run(
    path: Path, run: dict[str, Any], seed: int | None, trained_on: int | None, layouts: list[int] | None
) -> None:
    """Refuse (one line naming the file and the field) a stored run that is not the one this
    command would have trained: its seed, its training layout, its per-layout scores (finite
    numbers on exactly ``layouts``) and its curve (evaluations with finite means)."""

    def bad(field: str, allowed: str) -> ConfigError:
        return ConfigError("--resume", str(path), f"a finished seed of this study ({field}: {allowed})")

    if seed is not None and run.get("seed") != seed:
        raise bad("seed", f"{seed}, the file has {run.get('seed')!r}")
    if seed is not None and run.get("trained_on") != trained_on:
        raise bad("trained_on", f"{trained_on}, the file has {run.get('trained_on')!r}")
    want = None if layouts is None else sorted(str(int(x)) for x in layouts)
    for field in BY_LAYOUT:
        scores = run.get(field)
        if not isinstance(scores, dict) or not all(
            isinstance(k, str) and k.lstrip("-").isdigit() and _is_number(v) for k, v in scores.items()
        ):
            raise bad(field, "finite scores keyed by layout")
        if want is not None and sorted(str(int(k)) for k in scores) != want:
            raise bad(field, f"scores on the layouts {want}, the file has {sorted(scores)}")
    curve = run.get("curve")
    if not isinstance(curve, list) or not curve:
        raise bad("curve", "a non-empty list of evaluations")
    for c in curve:
        if not isinstance(c, dict) or not all(
            _is_number(c.get(k)) for k in ("episodes", "uav_transitions", "train_seconds", "mean")
        ):
            raise bad("curve", "evaluations with finite episodes, uav_transitions, train_seconds, mean")


REMOVING = "removing.json"
"""The list of a finished study's seed files, written (atomically) before any is removed."""


def remove_finished(paths: list[Path]) -> None:
    """Remove the study's finished-seed files once its result is written, and their folder when
    nothing else is left in it (a finished seed of another ``--seeds`` list stays).

    One unit: the names are first written to :data:`REMOVING` in the folder, then the files and it
    are removed; a study killed part-way leaves that list, and the next study in the folder ends
    the removal (:func:`finish_removal`) before it looks for finished seeds, so a part of a
    reported study's seeds is never taken for the finished seeds of an interrupted one."""
    by_folder: dict[Path, list[str]] = {}
    for path in paths:
        by_folder.setdefault(Path(path).parent, []).append(Path(path).name)
    for folder, names in by_folder.items():
        if folder.is_dir():
            atomic_write_text(folder / REMOVING, json.dumps(sorted(names)) + "\n")
            finish_removal(folder)


def finish_removal(folder: Path) -> None:
    """End a removal :func:`remove_finished` began in ``folder`` (nothing when it began none): the
    seed files its list names, the list, and the folder when nothing else is left in it. A list
    that is not one of seed file names is refused in one line, and nothing is removed."""
    folder = Path(folder)
    marker = folder / REMOVING
    if not marker.exists():
        return
    what = "seed removal list"
    names = parse_json(read_bytes(marker, what, MAX_SEED_FILE_BYTES), marker, what, list)
    if not all(isinstance(n, str) and SEED_NAME.fullmatch(n) for n in names):
        raise ConfigError("--out", str(marker), "a list of seed file names (seed<S>[-layout<L>].json)")
    for name in names:
        (folder / name).unlink(missing_ok=True)
    marker.unlink()
    with contextlib.suppress(OSError):  # absent, or it holds other files
        folder.rmdir()
