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


def _fenced_commands(text: str) -> list[str]:
    return [ln.strip() for block in re.findall(r"```bash\n(.*?)```", text, re.S) for ln in block.splitlines()
            if ln.strip()]


def test_ci_runs_the_readmes_test_command_and_it_includes_the_end_to_end_tier():
    """`.ci/run` runs the README's test command and nothing else, the getting-started page shows the same command,
    and it selects the end-to-end tier that the quick default run (`pytest -n 2`) leaves out."""
    readme = [c for c in _fenced_commands((REPO / "README.md").read_text()) if "pytest" in c]
    assert len(readme) == 1, readme
    ci = [ln.strip() for ln in (REPO / ".ci" / "run").read_text().splitlines()
          if ln.strip() and not ln.startswith("#") and not ln.startswith(("set ", "cd "))]
    assert ci == readme, (ci, readme)
    assert readme[0] in _fenced_commands((REPO / "docs" / "getting-started.md").read_text())
    assert readme[0].endswith("-m 'not slow'"), readme[0]
    addopts = re.search(r'^addopts = "(.*)"$', (REPO / "pyproject.toml").read_text(), re.M).group(1)
    assert "not e2e" in addopts and "not slow" in addopts, addopts
    from tests.conftest import E2E_FILES

    missing = sorted(f for f in E2E_FILES if not (REPO / "tests" / f).is_file())
    assert not missing, f"E2E_FILES names files that do not exist: {missing}"
