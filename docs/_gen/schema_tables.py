"""Markdown tables of dataclass schemas, read from the dataclasses and their source lines (shared by the
generators of the configuration reference and of the controller registry table).

A field's comment is the ``# ...`` at the end of its line, or the comment lines right above it."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import textwrap
import tokenize
from pathlib import Path
from typing import Any

from omegaconf import MISSING


def _comments(cls: type) -> dict[str, str]:
    """Field name → the comment on its line, or the comment lines just above it."""
    src = textwrap.dedent(inspect.getsource(cls))
    lines = src.splitlines()
    trailing: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            trailing[tok.start[0]] = tok.string.lstrip("#").strip()
    out: dict[str, str] = {}
    for node in ast.parse(src).body[0].body:
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            n = node.lineno
            text = trailing.get(n) if not lines[n - 1].lstrip().startswith("#") else None
            if text is None:  # comment lines right above the field
                above, k = [], n - 1
                while k >= 1 and lines[k - 1].lstrip().startswith("#"):
                    above.insert(0, lines[k - 1].lstrip().lstrip("#").strip())
                    k -= 1
                text = " ".join(above)
            out[node.target.id] = text
    return out


def _type(t: Any) -> str:
    s = t if isinstance(t, str) else getattr(t, "__name__", str(t))
    return s.replace("typing.", "")


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        if f.default is MISSING or f.default == "???":
            return "set in `conf/`"
        return f"`{f.default!r}`" if f.default is not None else "`None`"
    if f.default_factory is not dataclasses.MISSING:
        v = f.default_factory()
        if dataclasses.is_dataclass(v):
            return f"`{type(v).__name__}`"
        return f"`{v!r}`"
    return "required"


def _cell(s: str) -> str:
    return s.replace("|", "\\|").replace("\n", " ").replace("<", "&lt;").replace(">", "&gt;").replace("*", "\\*")


def schema_table(cls: type) -> str:
    """A Markdown table of the fields of the dataclass ``cls``: key, type, default, comment."""
    notes = _comments(cls)
    rows = ["| key | type | default | meaning |", "|---|---|---|---|"]
    for f in dataclasses.fields(cls):
        note = _cell(notes.get(f.name, ""))
        rows.append(f"| `{f.name}` | `{_cell(_type(f.type))}` | {_cell(_default(f))} | {note} |")
    return "\n".join(rows)


def source_path(obj: Any, root: Path) -> str:
    """The repository-relative path of the file that defines ``obj``."""
    return Path(inspect.getsourcefile(obj)).resolve().relative_to(root).as_posix()
