"""The version of the code that computes a study's numbers, recorded with every part it writes.

A study's folder is keyed by its identity, a hash of its configuration (and of any model file it loads), so a
study stored by one version of fipwc used to be reused, resumed or assembled from shards by another: after an
upgrade, or with shards on machines whose installs differ, the numbers of the old code (or a mix of both) came
back with exit 0. :func:`code_version` is the SHA-256 of the package's Python sources, except the modules that only
present numbers or take input (:data:`PRESENTATION`); every part's manifest entry records it, and a part or a
stored study computed by other code is recomputed, never used (:mod:`fipwc_cli.results.resume`). Any change to a
counted source file changes it, a comment included: a stored study is then recomputed, which is the safe side.
A wheel and an editable install of one commit hold the same files, so they share studies.
"""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1]

# Relative to the package: what parses options, renders reports or tunes presets changes no stored number (a tuned
# preset enters a study's identity through its values).
PRESENTATION = ("cli.py", "cli_options.py", "api.py", "commands/", "report/", "tune/")


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 over the counted ``*.py`` files of the package, in path order (path and bytes of each)."""
    h = hashlib.sha256()
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE).as_posix()
        if "__pycache__" in rel or rel.startswith(PRESENTATION):
            continue
        h.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()
