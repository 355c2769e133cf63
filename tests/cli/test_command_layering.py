"""The command line's layering, counting imports inside functions: `forestboard.commands` only parses
arguments and calls into `app`, `evaluation` or `view`, which never import a command; no module of
`forestboard` takes part in an import cycle."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "forestboard"


def _name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _graph() -> dict[str, set[str]]:
    """Module -> the forestboard modules it imports anywhere in its body."""
    modules = {_name(p): p for p in PACKAGE.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                found.add(node.module)
                found.update(f"{node.module}.{a.name}" for a in node.names)
        graph[name] = {m for m in found if m in modules and m != name}
    return graph


def _cycle_through(graph: dict[str, set[str]], start: str) -> list[str] | None:
    """A path of imports from `start` back to itself, or None."""
    stack, seen = [(start, [start])], set()
    while stack:
        node, path = stack.pop()
        for nxt in graph[node]:
            if nxt == start:
                return [*path, start]
            if nxt not in seen:
                seen.add(nxt)
                stack.append((nxt, [*path, nxt]))
    return None


def test_no_module_of_the_command_line_is_in_an_import_cycle() -> None:
    graph = _graph()
    cycles = [c for m in sorted(graph) if (c := _cycle_through(graph, m)) is not None]
    assert not cycles, f"import cycle: {' -> '.join(cycles[0])}"


def test_only_the_table_imports_commands_and_a_command_imports_no_other_but_the_shared_flags() -> None:
    for name, imported in _graph().items():
        commands = {m for m in imported if m.startswith("forestboard.commands.")}
        if name.startswith("forestboard.commands."):
            assert commands <= {"forestboard.commands.flags"}, f"{name} imports {sorted(commands)}"
        elif name != "forestboard.cli":
            assert not commands, f"{name} imports {sorted(commands)}; nothing below the command line may"
