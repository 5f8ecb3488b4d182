"""Where the Hydra configs live (imports nothing heavy: ``fipwc --help`` uses it).

``FIPWC_CONF_DIR`` if set; else ``fipwc_cli/conf`` inside an installed wheel (the repository's top-level
``conf/`` is mapped there at build time, see ``setup.py``); else the repository's ``conf/`` (a source
checkout or an editable install).
"""

from __future__ import annotations

import os
from pathlib import Path

_PKG = Path(__file__).resolve().parent


def conf_dir() -> Path:
    env = os.environ.get("FIPWC_CONF_DIR")
    if env:
        return Path(env)
    packaged = _PKG / "conf"
    return packaged if (packaged / "config.yaml").is_file() else _PKG.parent / "conf"
