"""Build-time table of the controller registry, appended to ``controllers/index.md``: one row per entry of
``fipwc_cli.controllers.registry.CONTROLLERS`` and the presets that select it, read from the code and ``conf/``."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import mkdocs_gen_files

sys.path.insert(0, str(Path(__file__).resolve().parent))

from schema_tables import source_path

from fipwc_cli.controllers.registry import CONTROLLERS

REPO = Path(__file__).resolve().parents[2]


def render() -> str:
    rows = ["| `controller.name` | title in tables | kind | per-run memory | schema | keys besides `name`, `label` "
            "| presets (`conf/controller/`) |", "|---|---|---|---|---|---|---|"]
    for k in CONTROLLERS.values():
        keys = [f.name for f in dataclasses.fields(k.schema) if f.name not in ("name", "label")]
        presets = sorted(p.stem for p in (REPO / "conf" / "controller").glob("*.yaml")
                         if f"{k.name}_schema" in p.read_text(encoding="utf-8"))
        rows.append(f"| `{k.name}` | {k.title} | {'learned' if k.learned else 'classical'} | "
                    f"{'yes' if k.memory else 'no'} | `{k.schema.__name__}` (`{source_path(k.schema, REPO)}`) | "
                    f"{', '.join(f'`{x}`' for x in keys) or '—'} | {', '.join(f'`{p}`' for p in presets)} |")
    return "\n".join(["", *rows, "",
                      f"*{len(CONTROLLERS)} kinds, generated at build time from `CONTROLLERS`; every key is listed "
                      "with its type and default in the [configuration reference](../reference/configuration.md"
                      "#controller-schemas-fipwc_clicontrollersregistrycontrollers).*", ""])


with mkdocs_gen_files.open("controllers/index.md", "a") as f:
    f.write(render())
