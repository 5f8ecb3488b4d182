r"""Compiled NLP functions for the MPC (``controller.jit: true``): the C code of the functions that CasADi's
solver evaluates (the NLP, its gradient, the constraint Jacobian and the Lagrangian's Hessian), compiled once per
problem into a shared library kept in a cache, and handed to the same ``nlpsol`` plugin through a
``casadi.Importer``.

The generated code performs the same operations in the same order as CasADi's SX virtual machine, so without
``-ffast-math`` (and with gcc's default x86-64 target, which has no fused multiply-add) the solver's iterates and
the study's numbers are the same bits (tests/test_mpc_solvers.py; ``benchmarks/mpc_solvers.py`` compares whole runs).

**Cache.** The library's name is the SHA-256 of the generated code, the compiler command and CasADi's version, so
any change of the problem (horizon, plant constants, weights, scenario) compiles a new one and a stale library is
never loaded. It lives in ``$FIPWC_JIT_CACHE``, else ``$XDG_CACHE_HOME/fipwc/mpc_jit`` (``~/.cache/...``), never in
the repository. Several processes may build the same problem at once: an ``flock`` on a lock file next to it lets
one compile while the others wait and then load its library; the library is written under a temporary name and
renamed into place (atomic on POSIX), so a reader never sees a partial file, also where ``flock`` does not hold
(some network file systems), where at worst two processes compile the same library.

The compile is a one-off cost per problem and machine: about 3 minutes with gcc ``-O1`` for the presets (163–221 s
on the loaded 2-core machine of docs/benchmarks.md; 15–17 MB of straight-line C, most of it the Hessian, and about
1.8 GB of compiler memory), after which a build takes a few seconds (the code is generated again to find its
library).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import subprocess
import tempfile
from pathlib import Path

from fipwc_cli.errors import ControllerError

CC = os.environ.get("CC", "gcc")
FLAGS = ("-O1", "-fPIC", "-shared")
"""gcc flags: -O1 gives most of the speed of -O3 at a fraction of its compile time on this code (docs/benchmarks.md);
no -ffast-math or -march=native, which would change the bits."""
CODEGEN_OPTIONS = {"with_header": False}


def cache_dir() -> Path:
    """The folder of compiled libraries: ``$FIPWC_JIT_CACHE``, else ``$XDG_CACHE_HOME/fipwc/mpc_jit``."""
    env = os.environ.get("FIPWC_JIT_CACHE")
    if env:
        return Path(env)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "fipwc" / "mpc_jit"


def source(ca, solver) -> str:
    """The C code of ``solver``'s NLP (its oracle) and of every function it evaluates (its dependencies)."""
    cg = ca.CodeGenerator("fipwc_mpc_jit", CODEGEN_OPTIONS)
    cg.add(solver.oracle())
    for name in solver.get_function():
        cg.add(solver.get_function(name))
    return cg.dump()


def _key(ca, code: str) -> str:
    h = hashlib.sha256()
    for part in (ca.__version__, CC, *FLAGS, code):
        h.update(part.encode())
        h.update(b"\0")
    return h.hexdigest()[:32]


@contextlib.contextmanager
def _locked(path: Path):
    """An exclusive ``flock`` on ``path`` (a no-op where the file system refuses it)."""
    with open(path, "a+") as fh:
        try:
            import fcntl

            fcntl.flock(fh, fcntl.LOCK_EX)
        except (ImportError, OSError):  # no flock here: the atomic rename alone keeps the cache valid
            pass
        yield


def _compile(code: str, target: Path) -> None:
    """gcc ``FLAGS`` on ``code`` (read from stdin) into ``target``, written under a temporary name and renamed."""
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.", suffix=".so")
    os.close(fd)
    try:
        r = subprocess.run([CC, *FLAGS, "-x", "c", "-", "-o", tmp, "-lm"], input=code, capture_output=True,
                           text=True)
        if r.returncode:
            why = (r.stderr.strip().splitlines() or [""])[-1]
            raise ControllerError(f"controller.jit: the C compiler {CC!r} failed (exit {r.returncode}) {why}; "
                                  "set controller.jit=false")
        os.replace(tmp, target)
    except FileNotFoundError:
        raise ControllerError(f"controller.jit needs a C compiler ({CC!r} not found; set $CC); "
                              "or set controller.jit=false") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.remove(tmp)


def library(ca, solver) -> tuple[Path, bool]:
    """The compiled library of ``solver``'s functions, compiled now unless the cache has it: ``(path, compiled)``."""
    code = source(ca, solver)
    folder = cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    target = folder / f"mpc_{_key(ca, code)}.so"
    if target.exists():
        return target, False
    with _locked(folder / f"{target.stem}.lock"):
        if target.exists():  # another process compiled it while this one waited
            return target, False
        _compile(code, target)
    return target, True


def compiled_solver(ca, name: str, plugin: str, nlp: dict, options: dict):
    """``nlpsol(name, plugin)`` on ``nlp`` whose functions run compiled: ``(solver, compiled)``, with ``compiled``
    true when this call ran the compiler (false: loaded from the cache)."""
    plain = ca.nlpsol(name, plugin, nlp, options)
    path, compiled = library(ca, plain)
    return ca.nlpsol(name, plugin, ca.Importer(str(path), "dll"), options), compiled
