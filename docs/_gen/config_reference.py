"""Build-time page ``reference/configuration.md``: every key of the structured-config schemas
(``fipwc_cli/config.py`` and the controller schemas of ``fipwc_cli.controllers.registry.CONTROLLERS``) and every
preset YAML under ``conf/``, read from the code and the files themselves, so the page cannot go stale."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import mkdocs_gen_files

sys.path.insert(0, str(Path(__file__).resolve().parent))

from schema_tables import schema_table, source_path

from fipwc_cli import config
from fipwc_cli.controllers.registry import CONTROLLERS

REPO = Path(__file__).resolve().parents[2]
CONF = REPO / "conf"


def _schemas(root: type) -> list[tuple[str, type]]:
    """(node path, dataclass) for ``root`` and every dataclass nested in it, depth first."""
    out, todo = [], [("", root)]
    while todo:
        path, cls = todo.pop(0)
        out.append((path or "(root)", cls))
        for f in dataclasses.fields(cls):
            if f.default_factory is not dataclasses.MISSING and dataclasses.is_dataclass(v := f.default_factory()):
                todo.append((f"{path}.{f.name}" if path else f.name, type(v)))
    return out


def _schema_section() -> list[str]:
    out = ["## Schemas (`fipwc_cli/config.py`)", "",
           "`conf/config.yaml` lists `base_config` (the `Config` dataclass) first in its defaults, so every key "
           "below is typed: an unknown key or a wrong type fails at start-up with a one-line error. A default of "
           "*set in `conf/`* means the schema only types the key and the value comes from the group's preset "
           "(the paper's numbers live in the YAML presets and the domain dataclasses, never in the schema).", ""]
    for path, cls in _schemas(config.Config):
        out += [f"### `{path}` — `{cls.__name__}`", "", schema_table(cls), ""]
    return out


def _controller_section() -> list[str]:
    out = ["## Controller schemas (`fipwc_cli.controllers.registry.CONTROLLERS`)", "",
           "The `controller` node is typed per kind: each preset in `conf/controller/` lists `<name>_schema` in "
           "its defaults, and that schema accepts only its own keys.", ""]
    for k in CONTROLLERS.values():
        users = sorted(p.stem for p in (CONF / "controller").glob("*.yaml")
                       if f"{k.name}_schema" in p.read_text(encoding="utf-8"))
        out += [f"### `{k.name}_schema` — {k.title or k.name}", "",
                f"`{k.schema.__module__}.{k.schema.__name__}` (`{source_path(k.schema, REPO)}`); "
                f"{'learned' if k.learned else 'classical'}, {'with' if k.memory else 'without'} per-run memory; "
                f"presets: {', '.join(f'`{u}`' for u in users) or 'none'}.", "", schema_table(k.schema), ""]
    return out


def _preset_section() -> list[str]:
    out = ["## Presets (`conf/`)", "",
           "Each file is shown as it ships (it is also packaged in the wheel as `fipwc_cli/conf/`). Pick one "
           "with `GROUP=OPTION` (`disturbance=no_zdot`); override any key with `key=value`.", ""]
    files = sorted(CONF.rglob("*.yaml"), key=lambda p: (p.parent != CONF, p.relative_to(CONF).as_posix()))
    group = None
    for p in files:
        rel = p.relative_to(CONF)
        g = rel.parent.as_posix() if rel.parent != Path(".") else "(root)"
        if g != group:
            out += [f"### `{g}`", ""]
            group = g
        body = p.read_text(encoding="utf-8").rstrip().replace("\n", "\n    ")
        out += [f'??? note "conf/{rel.as_posix()}"', "", "    ```yaml", f"    {body}", "    ```", ""]
    return out


def render() -> str:
    out = ["# Configuration reference", "",
           "Generated at build time from the structured-config schemas, the controller registry and the presets "
           "in `conf/`. Typer options are shorthands for these keys (`--runs 10000` is `mc.runs=10000`); see the "
           "[CLI reference](cli.md).", ""]
    return "\n".join(out + _schema_section() + _controller_section() + _preset_section())


with mkdocs_gen_files.open("reference/configuration.md", "w") as f:
    f.write(render())
