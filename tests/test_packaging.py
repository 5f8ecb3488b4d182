"""What setup.py ships exists: each package-data pattern of a package matches at least one file."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _setup_kwargs() -> dict:
    tree = ast.parse((REPO / "setup.py").read_text(encoding="utf-8"))
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    return {k.arg: k.value for k in call.keywords}


def test_every_package_data_pattern_matches_a_file():
    kw = _setup_kwargs()
    dirs = ast.literal_eval(kw["package_dir"])
    data = ast.literal_eval(kw["package_data"])
    missing = [(pkg, pat) for pkg, pats in data.items() for pat in pats
               if not list((REPO / dirs.get(pkg, pkg.replace(".", "/"))).glob(pat))]
    assert not missing, f"setup.py ships patterns that match nothing: {missing}"
