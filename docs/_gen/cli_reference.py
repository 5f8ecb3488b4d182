"""Build-time page ``reference/cli.md``: the ``--help`` of every ``fipwc`` command, rendered from the Typer app
itself (``typer.main.get_command(fipwc_cli.cli.app)``), so the page cannot go stale."""

from __future__ import annotations

import mkdocs_gen_files
import typer.main

from fipwc_cli.cli import app

WIDTH = 110


def _help(cmd, path: list[str], parent=None) -> str:
    ctx = cmd.make_context(path[-1], [], parent=parent, resilient_parsing=True, max_content_width=WIDTH,
                           terminal_width=WIDTH)
    return cmd.get_help(ctx), ctx


def _walk(cmd, path: list[str], parent, out: list[str]) -> None:
    text, ctx = _help(cmd, path, parent)
    level = "#" * min(len(path) + 1, 4)
    out += [f"{level} `{' '.join(path)}`", "", "```text", text.rstrip(), "```", ""]
    for name, sub in getattr(cmd, "commands", {}).items():
        if not getattr(sub, "hidden", False):
            _walk(sub, [*path, name], ctx, out)


def render() -> str:
    out = ["# CLI reference", "",
           "Generated at build time from the Typer app (`fipwc_cli.cli.app`): each section is that command's "
           "`--help`. Every command also takes Hydra overrides as positional arguments (`key=value`, "
           "`group=option`); the [configuration reference](configuration.md) lists the keys and presets.", ""]
    _walk(typer.main.get_command(app), ["fipwc"], None, out)
    return "\n".join(out)


with mkdocs_gen_files.open("reference/cli.md", "w") as f:
    f.write(render())
