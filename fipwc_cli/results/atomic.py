"""Atomic, durable file writes: write a hidden temporary, fsync it, rename it into place, fsync the folder.

A file under its final name is therefore complete after a process kill (the rename is atomic), and after a
machine crash too on a file system that honours fsync (ext4, xfs, btrfs, APFS, NTFS do; some network and FUSE
file systems do not, and there a crash may still leave an empty or old file). :func:`atomic_dir` does the same
for a folder of files (a training checkpoint: model and replay buffer as one unit).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path


def tmp_name(path: Path) -> Path:
    """The hidden temporary of ``path`` for this process (``.NAME.tmp-PID``; readers and pyarrow skip it)."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


def fsync_path(path: Path) -> None:
    """Flush a file's (or a folder's) content to the disk; a no-op where the OS cannot (best effort)."""
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if path.is_dir() else 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:  # e.g. a folder on Windows, or a file system without fsync
        pass
    finally:
        os.close(fd)


def atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp)``, fsync tmp, rename tmp → path (same folder, so the rename is atomic), fsync the folder."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_name(path)
    try:
        write(tmp)
        fsync_path(tmp)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise named(e, path) from e
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_path(path.parent)


def named(e: OSError, path: Path) -> OSError:
    """``e`` with the file it was writing: a write that fails on a full disk (a file object's ``write``, pyarrow)
    carries no file name, and the one-line error should say which file could not be written."""
    if e.filename is not None:
        return e
    return type(e)(e.errno, e.strerror or str(e), str(path)) if e.errno is not None else OSError(
        None, str(e) or type(e).__name__, str(path))


def atomic_dir(path: Path, write: Callable[[Path], None]) -> None:
    """Call ``write(tmp_folder)``, fsync every file in it, then rename the folder to ``path`` (replacing an older
    one of that name): the folder exists under its final name only with all its files complete."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = tmp_name(path)
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir()
    try:
        write(tmp)
        for f in tmp.rglob("*"):
            if f.is_file():
                fsync_path(f)
        fsync_path(tmp)
        if path.exists():  # a folder cannot be renamed over a non-empty one: move the old one aside first
            old = path.with_name(f".{path.name}.old-{os.getpid()}")
            os.replace(path, old)
            os.replace(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, path)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    fsync_path(path.parent)


def write_text(path: Path, text: str) -> None:
    atomic_write(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json(path: Path, obj) -> None:
    write_text(path, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def write_pointer(path: Path, target: Path) -> None:
    """A pointer file (``study_dir.txt``, ``model_dir.txt`` in a Hydra job folder): ``target``'s absolute path
    on one line, written atomically; :func:`fipwc_cli.results.catalog.studies_in` follows the study pointers."""
    write_text(path, str(Path(target).resolve()) + "\n")
