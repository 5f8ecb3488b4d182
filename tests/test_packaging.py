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


def test_shipped_policies_carry_their_model_and_readme_and_no_training_logs():
    """``shipped:NAME`` loads ``policies/NAME/model.zip``: every shipped policy's model file and README are package
    data, and its learning curve and CSV logs (which only the repository needs) are not."""
    kw = _setup_kwargs()
    pkg = REPO / "fipwc_cli"
    shipped = {p.relative_to(pkg).as_posix() for pat in ast.literal_eval(kw["package_data"])["fipwc_cli"]
               for p in pkg.glob(pat) if p.is_file()}
    names = sorted(d.name for d in (pkg / "policies").iterdir() if (d / "model.zip").is_file())
    assert names, "no shipped policy found"
    for name in names:
        assert {f"policies/{name}/model.zip", f"policies/{name}/README.md"} <= shipped, name
    assert not [f for f in shipped if f.endswith((".png", ".csv"))], shipped
