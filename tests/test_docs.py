"""The documentation site builds without a single warning: ``mkdocs build --strict`` fails on a broken link, a
missing page or anchor, an API reference (mkdocstrings) that does not resolve, or a build-time generator
(docs/_gen/) that fails. The generated references are checked against the code they come from."""

from __future__ import annotations

import os
import re
import subprocess
import sys

from tests.conftest import REPO, scaled


def test_the_site_builds_strict_with_generated_references(tmp_path):
    site = tmp_path / "site"
    env = {**os.environ, "DISABLE_MKDOCS_2_WARNING": "true", "NO_MKDOCS_2_WARNING": "1"}
    r = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(REPO / "mkdocs.yml"),
                        "-d", str(site)], cwd=REPO, capture_output=True, text=True, env=env, timeout=scaled(180))
    log = r.stdout + r.stderr
    assert r.returncode == 0, log[-4000:]
    assert "WARNING" not in log, log[-4000:]

    from fipwc_cli.controllers.registry import CONTROLLERS

    cli = (site / "reference" / "cli" / "index.html").read_text(encoding="utf-8")
    for command in ("mc", "simulate", "train", "evaluate", "compare", "tune", "studies", "studies show"):
        assert f"Usage: fipwc {command} " in cli, command
    conf = (site / "reference" / "configuration" / "index.html").read_text(encoding="utf-8")
    assert "chunk_size" in conf and "conf/controller/pd.yaml" in conf
    table = (site / "controllers" / "index.html").read_text(encoding="utf-8")
    assert all(f"<code>{name}</code>" in table for name in CONTROLLERS)
    api = (site / "reference" / "api" / "controllers" / "index.html").read_text(encoding="utf-8")
    assert 'id="fipwc_cli.controllers.base.Controller"' in api


# An "issue N" (or "task N") reference points to a tracker that is not in the repository: a reader cannot follow it.
_TRACKER_REF = re.compile(r"\b(?:issue|task)\s*#?\d+", re.IGNORECASE)


def test_no_tracker_references_in_code_tests_or_docs():
    roots = [REPO / "fipwc_cli", REPO / "tests", REPO / "docs", REPO / "conf", REPO / "benchmarks"]
    files = [REPO / "README.md", REPO / "CHANGELOG.md"]
    for root in roots:
        files += [p for p in root.rglob("*") if p.suffix in {".py", ".md", ".yaml", ".yml"} and p.is_file()]
    hits = []
    for path in files:
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if _TRACKER_REF.search(line):
                hits.append(f"{path.relative_to(REPO)}:{n}: {line.strip()[:80]}")
    assert not hits, "tracker references (say what the reference meant instead):\n" + "\n".join(hits)
