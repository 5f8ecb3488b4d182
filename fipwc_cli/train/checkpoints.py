"""Training checkpoints: one folder per checkpoint, written atomically, holding the run's whole state.

``<run>/checkpoints/ckpt_<N>/`` (N: decisions for SB3 learners, generations for ES) holds the learner's state
(SB3: ``model.zip`` and ``replay_buffer.pkl``; ES: ``state.pkl`` and the mean θ's ``model.zip``), ``state.json``
(N, the best validation mean at full precision and its step) and ``run/``: a copy of the run folder's logs and
best model as they were at N (``evaluations.csv``, ``progress.csv``, ``monitor*.csv``, ``es_log.csv``,
``best_model.zip``). The folder is written under a hidden name and renamed
(:func:`~fipwc_cli.results.atomic.atomic_dir`), so a checkpoint under its final name is complete, model and
buffer together. ``--resume`` continues from the newest one and first puts its ``run/`` files back, so a killed
run's log rows and best model from after the checkpoint are not duplicated or kept. The newest
``train.keep_checkpoints`` are kept.
"""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path

from fipwc_cli.results.atomic import atomic_dir, atomic_write

FOLDER = "checkpoints"
NAME = re.compile(r"^ckpt_(\d+)$")
STATE = "state.json"
RUN_FILES = ("evaluations.csv", "progress.csv", "es_log.csv", "best_model.zip")


def run_files(d: Path) -> list[Path]:
    """The run folder's files a checkpoint snapshots (logs and the best model)."""
    return [p for p in (*[d / n for n in RUN_FILES], *sorted(d.glob("monitor*.csv"))) if p.is_file()]


def all_checkpoints(d: Path) -> list[tuple[Path, int]]:
    """Complete checkpoints of run ``d``, oldest first."""
    found = [(p, int(m.group(1))) for p in (d / FOLDER).glob("ckpt_*")
             if (m := NAME.match(p.name)) and (p / STATE).is_file()]
    return sorted(found, key=lambda t: t[1])


def latest(d: Path) -> tuple[Path, int] | None:
    found = all_checkpoints(d)
    return found[-1] if found else None


def legacy(d: Path) -> list[Path]:
    """Checkpoints in the format before atomic checkpoint folders (``ckpt_<N>_steps.zip`` files), not resumed."""
    return sorted((d / FOLDER).glob("ckpt_*_steps.zip"))


def save(d: Path, steps: int, write_state: Callable[[Path], None], meta: dict, keep: int,
         amend: Callable[[Path], None] | None = None) -> Path:
    """Write checkpoint ``ckpt_<steps>`` of run ``d``: ``write_state(folder)`` writes the learner's files, the
    run's logs are copied into ``folder/run`` (then ``amend(folder/run)`` may add to them), ``meta`` goes to
    state.json. Older checkpoints beyond the newest ``keep`` are removed."""
    def write(tmp: Path) -> None:
        write_state(tmp)
        snap = tmp / "run"
        snap.mkdir()
        for f in run_files(d):
            shutil.copyfile(f, snap / f.name)
        if amend is not None:
            amend(snap)
        (tmp / STATE).write_text(json.dumps({"steps": int(steps), **meta}, indent=2) + "\n")

    path = d / FOLDER / f"ckpt_{int(steps)}"
    atomic_dir(path, write)
    prune(d, keep)
    return path


def prune(d: Path, keep: int) -> None:
    for p, _ in all_checkpoints(d)[:-max(1, int(keep))]:
        shutil.rmtree(p, ignore_errors=True)


def read_state(ckpt: Path) -> dict:
    return json.loads((ckpt / STATE).read_text())


def restore_run_files(d: Path, ckpt: Path) -> None:
    """Put the checkpoint's copy of the logs and best model back into the run folder (module docstring)."""
    snap = ckpt / "run"
    kept = {p.name for p in snap.iterdir()} if snap.is_dir() else set()
    for f in run_files(d):
        if f.name not in kept:
            f.unlink()
    for name in sorted(kept):
        publish(snap / name, d / name)


def publish(src: Path, dest: Path) -> None:
    """Copy ``src`` to ``dest`` atomically."""
    atomic_write(dest, lambda p: shutil.copyfile(src, p))
