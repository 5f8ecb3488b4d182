"""The command layer flows one way (docs/architecture.md, "Layers"): cli → validate/tasks → commands → services → model.

Imports are read with ``ast`` (module level and inside functions alike: a lazy import is still a
dependency), so the test needs no import of the package and runs in well under a second.
"""

from __future__ import annotations

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "fipwc_cli"
COMMAND_CODE = ("fipwc_cli.cli", "fipwc_cli.tasks", "fipwc_cli.validate", "fipwc_cli.commands")
# Services and the model: none of them may reach up into command code.
BELOW = ("fipwc_cli.report", "fipwc_cli.sim", "fipwc_cli.model", "fipwc_cli.results", "fipwc_cli.controllers",
         "fipwc_cli.builders", "fipwc_cli.errors", "fipwc_cli.paths", "fipwc_cli.algorithms", "fipwc_cli.tune",
         "fipwc_cli.montecarlo", "fipwc_cli.study_chunks", "fipwc_cli.study_finish", "fipwc_cli.study_shards",
         "fipwc_cli.study_ray", "fipwc_cli.train", "fipwc_cli.composition", "fipwc_cli.logs",
         "fipwc_cli.progress", "fipwc_cli.config")
# The modules of the old circle (cli, tasks, validate, report/compare, report/render) and their neighbours.
ACYCLIC = (*COMMAND_CODE, "fipwc_cli.report", "fipwc_cli.results", "fipwc_cli.montecarlo", "fipwc_cli.study_chunks",
           "fipwc_cli.study_finish", "fipwc_cli.study_shards", "fipwc_cli.study_ray", "fipwc_cli.composition",
           "fipwc_cli.logs", "fipwc_cli.progress")


def _name(p: Path) -> str:
    parts = list(p.relative_to(PKG.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_name(p): p for p in PKG.rglob("*.py") if "conf" not in p.relative_to(PKG).parts}


def _under(mod: str, prefixes) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


def _resolve(target: str) -> str | None:
    while target and target not in MODULES:
        target = target.rpartition(".")[0]
    return target or None


def imports_of(mod: str) -> set[str]:
    """The fipwc_cli modules ``mod`` imports (``from pkg import name`` counts as ``pkg.name`` if a module)."""
    p = MODULES[mod]
    pkg = mod if p.name == "__init__.py" else mod.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                base = ".".join([*up, *([node.module] if node.module else [])])
            found.update(f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base for a in node.names)
            found.add(base)  # `from pkg import mod` runs pkg/__init__ first: an edge to the package too
    out = {_resolve(t) for t in found if t.startswith("fipwc_cli")}
    return {m for m in out if m and m not in (mod, "fipwc_cli")}


GRAPH = {m: imports_of(m) for m in MODULES}


def test_services_and_model_never_import_command_code():
    bad = {m: sorted(d for d in deps if _under(d, COMMAND_CODE))
           for m, deps in GRAPH.items() if _under(m, BELOW)}
    assert not {m: d for m, d in bad.items() if d}, "a service imports command code"


def test_report_renders_without_command_code_or_simulation():
    for m, deps in GRAPH.items():
        if _under(m, ("fipwc_cli.report",)):
            assert not [d for d in deps if _under(d, (*COMMAND_CODE, "fipwc_cli.montecarlo", "fipwc_cli.sim"))], m


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One import cycle of ``graph`` as a path ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done

    def visit(m: str, path: list[str]) -> list[str] | None:
        state[m] = 1
        for d in sorted(graph.get(m, ())):
            if state.get(d) == 1:
                return [*path[path.index(d):], d]
            if d not in state and (c := visit(d, [*path, d])):
                return c
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m, [m])):
            return c
    return None


def test_no_import_cycles_in_the_command_layer_and_its_services():
    sub = {m: {d for d in deps if _under(d, ACYCLIC)} for m, deps in GRAPH.items() if _under(m, ACYCLIC)}
    assert find_cycle(sub) is None, " -> ".join(find_cycle(sub))


def test_the_checker_sees_cycles_and_lazy_imports():
    """The old circle (validate imported cli lazily; report.render and report.compare imported each other)
    would be caught: function-local imports count, and a cycle is found."""
    assert "fipwc_cli.paths" in GRAPH["fipwc_cli.composition"]  # a lazy import inside compose()
    assert "fipwc_cli.commands.dispatch" in GRAPH["fipwc_cli.validate"]  # a lazy import inside check_config()
    # `from fipwc_cli.commands import mc` (in commands/compare.py) runs commands/__init__ first: when that
    # __init__ imported compare, this was the cycle commands ↔ commands.compare.
    assert "fipwc_cli.commands" in GRAPH["fipwc_cli.commands.compare"]
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_cycles_between_packages():
    """Package by package (controllers, sim, search, train, tune, ...), imports go one way: the engine's
    controllers never reach back into the simulator or the searches that use them (the tuning scripts that
    did, controllers/tune_pd and tune_nonlinear, now live in fipwc_cli/tune)."""
    top = lambda m: ".".join(m.split(".")[:2])  # noqa: E731
    pkgs: dict[str, set[str]] = {}
    for m, deps in GRAPH.items():
        pkgs.setdefault(top(m), set()).update(top(d) for d in deps if top(d) != top(m))
    assert find_cycle(pkgs) is None, " -> ".join(find_cycle(pkgs))
    assert not pkgs["fipwc_cli.controllers"] & {"fipwc_cli.sim", "fipwc_cli.train",
                                                "fipwc_cli.tune"}


def test_no_import_cycle_between_any_two_modules():
    """Module by module, across the whole package, imports inside functions included, there is no
    cycle (the old ones: controllers ↔ controllers.action ↔ controllers.policy; train.es ↔ train.evaluation ↔
    train.presets)."""
    assert find_cycle(GRAPH) is None, " -> ".join(find_cycle(GRAPH))


def test_no_two_modules_share_a_file_name():
    names: dict[str, list[str]] = {}
    for m, p in MODULES.items():
        if p.name != "__init__.py":
            names.setdefault(p.name, []).append(m)
    assert not {n: ms for n, ms in names.items() if len(ms) > 1}


MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 80


def _long_functions(tree: ast.AST, limit: int) -> list[tuple[str, int]]:
    """``(name, lines)`` of every function longer than ``limit`` lines, its docstring included."""
    return [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(tree)
            if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef) and n.end_lineno - n.lineno + 1 > limit]


def test_modules_and_functions_are_small_enough_to_hold_in_ones_head():
    """No module over 400 lines and no function over 80 (docstring included); the offenders are listed."""
    big = {m: n for m, p in MODULES.items() if (n := len(p.read_text(encoding="utf-8").splitlines()))
           > MAX_MODULE_LINES}
    long = {f"{m}.{f}": n for m, p in MODULES.items()
            for f, n in _long_functions(ast.parse(p.read_text(encoding="utf-8")), MAX_FUNCTION_LINES)}
    assert not big and not long, f"modules over {MAX_MODULE_LINES} lines: {big}; functions over " \
                                 f"{MAX_FUNCTION_LINES} lines: {long}"


def test_the_size_check_sees_a_long_function():
    src = "def f():\n" + "    x = 1\n" * 85
    assert _long_functions(ast.parse(src), MAX_FUNCTION_LINES) == [("f", 86)]
