"""Where the Hydra configs live, and whether a folder can be written (imports nothing heavy: ``fipwc --help``
uses it).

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


def controller_preset(name: str, out_dir: str | None = None, _seen: tuple[str, ...] = ()) -> dict:
    """The controller config of preset ``name`` as a plain dict: the package's ``conf/controller/<name>.yaml``, else
    ``<out_dir>/conf/controller/<name>.yaml`` (``fipwc tune``'s presets), searched in Hydra's order. A preset that
    inherits another (``defaults: [mpc, _self_]``, as ``mpc_oracle`` does) gets that preset's keys under its own, as
    Hydra composes it; the ``<kind>_schema`` entries add no values (each preset's file or its parent's holds them)."""
    from omegaconf import OmegaConf

    from fipwc_cli.errors import ConfigError

    folders = [conf_dir() / "controller", *([Path(out_dir) / "conf" / "controller"] if out_dir else [])]
    path = next((f / f"{name}.yaml" for f in folders if (f / f"{name}.yaml").is_file()), None)
    if path is None:
        avail = sorted({p.stem for f in folders for p in f.glob("*.yaml")})
        raise ConfigError(f"unknown controller preset {name!r}; choose one of {avail}")
    if name in _seen:
        raise ConfigError(f"controller preset {name!r} inherits itself ({' -> '.join([*_seen, name])}); fix its "
                          "defaults list")
    d = OmegaConf.to_container(OmegaConf.load(path), resolve=True)
    parents = [e for e in d.pop("defaults", None) or [] if isinstance(e, str) and e != "_self_"
               and not e.endswith("_schema")]
    merged = OmegaConf.create({})
    for parent in parents:
        merged = OmegaConf.merge(merged, controller_preset(parent, out_dir, (*_seen, name)))
    return OmegaConf.to_container(OmegaConf.merge(merged, d), resolve=True)


MIN_FREE_BYTES = 50 * 2**20


def _can_create_file_in(folder) -> bool:
    """Whether a file can really be created in ``folder``: ``os.access`` says yes to root on a read-only
    file system's folders, so try it (an anonymous temporary, gone when closed: nothing is left behind)."""
    import tempfile

    try:
        with tempfile.TemporaryFile(dir=folder):
            return True
    except OSError:
        return False


def check_writable(path: str, key: str) -> None:
    """The folder ``path`` (config key ``key``) can be created and written, with some free space."""
    import os
    import shutil
    from pathlib import Path

    from fipwc_cli.errors import ConfigError

    p = Path(path).absolute()
    anc = p
    while not anc.exists():
        anc = anc.parent
    fix = f"pass --out DIR (or {key}=DIR) with a folder you can write"
    if not anc.is_dir():
        raise ConfigError(f"{key}={path!r} cannot be created: {anc} is a file, not a folder; {fix}")
    if not os.access(anc, os.W_OK | os.X_OK) or not _can_create_file_in(anc):
        where = "" if anc == p else f" (its nearest existing folder {anc} is not)"
        raise ConfigError(f"{key}={path!r} is not writable{where}: nothing was written; {fix}")
    free = shutil.disk_usage(anc).free
    if free < MIN_FREE_BYTES:
        raise ConfigError(f"{key}={path!r}: only {free / 2**20:.1f} MiB free on its disk; free some space "
                          f"or choose another folder with --out DIR")
