"""A lock that holds across machines on a shared file system: an atomic ``mkdir`` with a heartbeat (a lease).

``flock`` (:mod:`fipwc_cli.results.lock`) is the kernel's and is released when its process dies, however it dies,
but on a network file system it may not exclude a process on another machine: NFS mounted with ``nolock`` keeps
the locks local to each client, and some parallel file systems refuse ``flock`` or ignore it. The shards of one
study (:mod:`fipwc_cli.results.shards`) run on many machines, so their locks rely only on what every shared file
system makes atomic (NFSv3 and v4, Lustre, GPFS, CephFS): ``mkdir`` of a folder that may exist, and ``rename``.
They rely on neither ``flock`` nor the machines' clocks agreeing.

* **Taking it**: ``mkdir <name>.lease``; whoever creates the folder holds the lease, and writes ``owner.json``
  (host, pid, a random token, a beat count) into it.
* **Holding it**: a daemon thread rewrites ``owner.json`` every ``stale_s / 4`` seconds with the count
  incremented, and checks that the token is still its own (else the lease was lost: :meth:`Lease.check` raises).
* **A dead holder**: a waiter watches the beat count on its *own* monotonic clock; a lease whose count has not
  moved for ``stale_s`` seconds (default :data:`STALE_S`, ``FIPWC_LEASE_STALE_S`` overrides it) is stale. A holder
  on this host whose pid is gone is stale at once. A stale lease is broken by renaming its folder to a unique
  name (one breaker wins the rename) and removing it; then the waiter tries ``mkdir`` again.
* **A lost lease**: if a breaker took the lease of a live but stalled holder (a process paused longer than
  ``stale_s``), the holder finds its token gone at its next beat or :meth:`Lease.check`, and stops with a
  :class:`StudyError` before it writes a manifest. What it wrote before is still safe to use: parts are written
  atomically, are bit-identical whoever computes them (common random numbers), and every reader verifies them
  against a manifest's SHA-256.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import socket
import threading
import time
from contextlib import contextmanager
from pathlib import Path

from fipwc_cli.errors import StudyError, UserError
from fipwc_cli.logs import info

STALE_S = 60.0
SUFFIX = ".lease"
OWNER = "owner.json"
POLL_S = 0.2


def stale_after() -> float:
    """Seconds without a heartbeat after which a lease is stale (``FIPWC_LEASE_STALE_S``, else :data:`STALE_S`)."""
    try:
        return max(0.5, float(os.environ.get("FIPWC_LEASE_STALE_S", STALE_S)))
    except ValueError:
        return STALE_S


def _read_owner(folder: Path) -> dict | None:
    try:
        got = json.loads((folder / OWNER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return got if isinstance(got, dict) else None


def describe(owner: dict | None) -> str:
    """``process P on host H`` for a lease's owner (or 'an unknown process')."""
    if not owner:
        return "an unknown process"
    return f"process {owner.get('pid')} on host {owner.get('host')}"


def _pid_gone(owner: dict) -> bool:
    """The owner ran on this host and its process no longer exists (a reused pid reads as alive: then the
    heartbeat decides)."""
    if owner.get("host") != socket.gethostname() or not isinstance(owner.get("pid"), int):
        return False
    try:
        os.kill(owner["pid"], 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    return False


class Lease:
    """A lease held on ``folder`` (created by :func:`acquire`); :meth:`release` gives it back."""

    def __init__(self, folder: Path, what: str, stale_s: float) -> None:
        self.folder, self.what, self.stale_s = folder, what, stale_s
        self.token = secrets.token_hex(8)
        self.beat = 0
        self.lost = False
        self._stop = threading.Event()
        self._write_owner()
        self._thread = threading.Thread(target=self._heartbeat, name="fipwc-lease", daemon=True)
        self._thread.start()

    def _write_owner(self) -> None:
        tmp = self.folder / f".{OWNER}.tmp-{os.getpid()}"
        tmp.write_text(json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": self.token,
                                   "beat": self.beat}), encoding="utf-8")
        os.replace(tmp, self.folder / OWNER)

    def _heartbeat(self) -> None:
        while not self._stop.wait(self.stale_s / 4):
            if not self.still_mine():
                self.lost = True
                return
            self.beat += 1
            try:
                self._write_owner()
            except OSError:  # the folder was taken away between the check and the write
                self.lost = True
                return

    def still_mine(self) -> bool:
        owner = _read_owner(self.folder)
        return bool(owner) and owner.get("token") == self.token

    def check(self) -> None:
        """Raise :class:`StudyError` if the lease was lost (taken by another process as stale)."""
        if self.lost or not self.still_mine():
            self.lost = True
            raise StudyError(f"{self.what} lost its lock {self.folder} to {describe(_read_owner(self.folder))} "
                             f"(this process was paused for more than {self.stale_s:g} s?); its finished parts "
                             f"are kept: rerun the same command to continue")

    def release(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        if not self.lost and self.still_mine():
            _remove(self.folder)


def _remove(folder: Path) -> None:
    """Take ``folder`` away by renaming it first (atomic: a concurrent taker sees it gone, never half-removed)."""
    gone = folder.with_name(f"{folder.name}.gone-{secrets.token_hex(4)}")
    try:
        os.rename(folder, gone)
    except OSError:
        return
    shutil.rmtree(gone, ignore_errors=True)


def _try_break(folder: Path, token: str | None) -> None:
    """Break the stale lease ``folder`` whose owner had ``token``: rename it away, then check that what was
    renamed is that lease (a concurrent breaker may have broken it and taken a fresh one meanwhile: that one is
    put back, if its place is still free)."""
    now = _read_owner(folder)
    if (now or {}).get("token") != token:
        return  # it changed since it was judged stale: not stale
    gone = folder.with_name(f"{folder.name}.stale-{secrets.token_hex(4)}")
    try:
        os.rename(folder, gone)
    except OSError:
        return  # another breaker won
    if (_read_owner(gone) or {}).get("token") != token:
        try:
            os.rename(gone, folder)  # a fresh lease was taken away: put it back (its holder re-checks its token)
        except OSError:
            pass
        return
    shutil.rmtree(gone, ignore_errors=True)


WAITING = "waiting for it to finish"  # what a waiter says it awaits, unless its caller knows better


def acquire(path: Path, what: str, wait: bool = True, stale_s: float | None = None, waiting: str = WAITING) -> Lease:
    """Take the lease ``<path>.lease``: wait for its holder (saying once whom, and ``waiting``: what is awaited)
    when ``wait``, else raise a one-line :class:`UserError` naming the holder. A stale lease (no heartbeat for
    ``stale_s`` seconds on this process's clock, or a holder on this host that is gone) is broken, saying so."""
    folder = Path(f"{path}{SUFFIX}")
    folder.parent.mkdir(parents=True, exist_ok=True)
    stale_s = stale_after() if stale_s is None else stale_s
    seen: tuple | None = None  # (token, beat) last seen, and since when (monotonic)
    said = False
    while True:
        try:
            folder.mkdir()
            return Lease(folder, what, stale_s)
        except FileExistsError:
            pass
        owner = _read_owner(folder)
        key = ((owner or {}).get("token"), (owner or {}).get("beat"))
        if seen is None or seen[0] != key:
            seen = (key, time.monotonic())
        dead = owner is not None and _pid_gone(owner)
        if dead or time.monotonic() - seen[1] > stale_s:
            info(f"{what}: its lock {folder.name} was held by {describe(owner)}, which "
                 f"{'is gone' if dead else f'has not renewed it for {stale_s:g} s'}; taking it over")
            _try_break(folder, key[0])
            seen = None
            continue
        if not wait:
            raise UserError(f"{what} is being written by {describe(owner)} (lock {folder}); wait for it to finish "
                            f"(or stop it) and rerun")
        if not said:
            info(f"{what} is being written by {describe(owner)}; {waiting} (Ctrl-C stops waiting)")
            said = True
        time.sleep(POLL_S)


@contextmanager
def held(path: Path, what: str, wait: bool = True, waiting: str = WAITING):
    """``with held(path, what) as lease:`` — the lease of ``path`` for the block (:func:`acquire`)."""
    lease = acquire(path, what, wait, waiting=waiting)
    try:
        yield lease
    finally:
        lease.release()


def live_holders(pattern_dir: Path, glob: str) -> list[str]:
    """Who holds the leases matching ``glob`` in ``pattern_dir`` now (those with an owner whose pid is not
    known to be gone); a heartbeat is not waited for, so a just-killed holder elsewhere still counts."""
    out = []
    for f in sorted(Path(pattern_dir).glob(glob)):
        owner = _read_owner(f)
        if f.is_dir() and owner is not None and not _pid_gone(owner):
            out.append(f"{f.name[:-len(SUFFIX)]} ({describe(owner)})")
    return out
