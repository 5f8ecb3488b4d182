"""MkDocs hooks (``hooks:`` in mkdocs.yml).

The comparison reports kept under ``docs/results_*/`` are ``fipwc compare`` output as it was written: their
"Studies" section links each study's copied ``studies/<id>/`` folder, which the repository leaves out (each holds
a 10,000-run Parquet file). On those report pages only, a link to a file that is not there is shown as its text,
and the section says where the studies come from; every other page's links are checked as usual
(``mkdocs build --strict`` fails on a broken one).

The docstrings are written with reST roles (``:func:`x```, ``:mod:`x```), which Markdown shows as text. On the API
reference pages the roles become cross-references (links where the target is documented on the site, plain code
otherwise), a ``.. math::`` marker is dropped (its block stays, as LaTeX source), and a paragraph's closing ``::``
(reST's "a literal block follows") reads as one colon."""

from __future__ import annotations

import re
from pathlib import Path

_LINK = re.compile(r"\[([^\]]+)\]\(((?:[^()\n]|\([^()\n]*\))+)\)")  # one level of (balanced) parentheses
_REPORT = re.compile(r"^results_[^/]+/README\.md$")
_NOTE = ("\n\n!!! note \"Study folders not in the repository\"\n    The `studies/` copies this report was rendered "
         "from are left out of the repository (each holds a study's Parquet files). Rerun the report's command "
         "(see [Reproducing the paper](../reproducing.md)) to get them; it reuses stored studies and writes the "
         "same tables.\n")


_ROLE = re.compile(r":(?:func|meth|class|mod|data|attr|exc|obj):<code>(~?)([\w.]+)</code>")


def _role(m: re.Match) -> str:
    ident = m.group(2)
    title = ident.rsplit(".", 1)[-1] if m.group(1) else ident
    return f'<autoref identifier="{ident}" optional><code>{title}</code></autoref>'


def on_page_content(html: str, page, config, files) -> str:
    if not page.file.src_uri.startswith("reference/api/"):
        return html
    html = _ROLE.sub(_role, html).replace("<p>.. math::</p>", "")
    return html.replace("::</p>", ":</p>")


def on_page_markdown(markdown: str, page, config, files) -> str:
    if not _REPORT.match(page.file.src_uri):
        return markdown
    here = Path(page.file.abs_src_path).parent

    def plain(m: re.Match) -> str:
        target = m.group(2).split("#", 1)[0]
        if "://" in target or not target or (here / target).exists():
            return m.group(0)
        return m.group(1)

    markdown = _LINK.sub(plain, markdown)
    return markdown.replace("\n## Studies\n", "\n## Studies" + _NOTE, 1)
