"""The import rules of DESIGN.md, checked on the source: a change that crosses a boundary fails here."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROJECT = ("ledger", "governor", "peers", "sim2d", "replay", "forestboard")

# package -> project modules it may import (a prefix match: "governor.events" allows governor.events.*)
ALLOWED: dict[str, tuple[str, ...]] = {
    "ledger": (),
    "sim2d": (),
    "governor": ("ledger",),
    "replay": ("ledger", "governor", "sim2d"),
    "peers": (
        "ledger",
        "sim2d",
        "governor.service.bus",  # the bus protocol the governor service and the peers share
        "governor.events",
        "governor.model",
        "governor.keyspace",
        "governor.fold.ledger_fold",
        "governor.messages",
        "governor.codec",
        "governor.proposals",
        "governor.derive.scope",  # the repair scope a repair source reads
        "governor.derive.cost",  # the one pricing rule (B(C, v), interval, ticks) every proposal source shares
        "governor.state.state",  # the State the decision cycle hands a proposal source; never a robot's (see below)
        "governor.state.belief",  # the one terrain update rule: a robot folds the measurements it bids on
        "governor.fold.evolve",  # an agent folds its verified replica into the State it reasons over (peers/sources/agent.py)
        "governor.state.forest",
        "governor.state.blackboard",
    ),
    "forestboard": PROJECT,
}

# third-party module -> the only places allowed to import it
EDGE_ONLY: dict[str, tuple[str, ...]] = {
    "zenoh": ("peers/bus/zenoh.py",),
    # the MCAP edge: writer and reader, and the verifying scan (split from it to keep both readable)
    "mcap": ("ledger/mcap_store.py", "ledger/mcap_scan.py"),
    "pymunk": ("sim2d/",),
    "foxglove": ("forestboard/view/foxglove.py",),
}


def _imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    pkg = path.relative_to(ROOT).parts[0]
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                found.append(pkg)  # relative import stays inside its own package
            elif node.module:
                found.append(node.module)
                found.extend(f"{node.module}.{alias.name}" for alias in node.names)
    return found


def _sources() -> list[Path]:
    return sorted(p for pkg in PROJECT for p in (ROOT / pkg).rglob("*.py"))


def test_the_source_tree_is_not_empty() -> None:
    assert len(_sources()) >= len(PROJECT)


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_respect_the_layering(path: Path) -> None:
    rel = path.relative_to(ROOT).as_posix()
    pkg = rel.split("/")[0]
    for name in _imports(path):
        top = name.split(".")[0]
        if top in PROJECT and top != pkg:
            assert top != "forestboard", f"{rel} imports the CLI ({name}); nothing may import it"
            allowed = ALLOWED[pkg]
            # "from governor import events" lists both "governor" and "governor.events": judge the longer one
            if name == top and any(a.startswith(top + ".") for a in allowed):
                continue
            assert any(name == a or name.startswith(a + ".") for a in allowed), (
                f"{rel} imports {name}; {pkg} may import only {allowed or 'nothing of the project'}"
            )
        if top in EDGE_ONLY:
            assert any(rel == p or (p.endswith("/") and rel.startswith(p)) for p in EDGE_ONLY[top]), (
                f"{rel} imports {top}; only {EDGE_ONLY[top]} may"
            )


# The size rule (≲400 lines a module, ≲60 lines a function) holds for every module of the project. The rooms
# that still break it are listed with their size today: they may shrink, never grow, and leave the list once split.
OVERSIZED_MODULES = {
    "ledger/mcap_store.py": 504, "peers/robot/robot.py": 457,
    "sim2d/world/world.py": 602,
}
OVERSIZED_FUNCTIONS = {
    "forestboard/commands/scenario.py:draw": 72,
    "governor/derive/ect.py:_edges": 75,
    "sim2d/generators/construction.py:generate_construction": 218, "sim2d/generators/factory.py:generate_factory": 125,
}


@pytest.mark.parametrize("path", _sources(), ids=lambda p: str(p.relative_to(ROOT)))
def test_modules_and_functions_stay_small(path: Path) -> None:
    rel = path.relative_to(ROOT).as_posix()
    text = path.read_text(encoding="utf-8")
    lines = text.count("\n")
    assert lines <= OVERSIZED_MODULES.get(rel, 400), f"{rel} has {lines} lines"
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            length = (node.end_lineno or node.lineno) - node.lineno + 1
            limit = OVERSIZED_FUNCTIONS.get(f"{rel}:{node.name}", 60)
            assert length <= limit, f"{rel}: {node.name} has {length} lines"


# The robot peer and its process runner know the mission only from ledger events (DESIGN rule 10), never the
# governor's State: only proposal sources are typed against it (those the decision cycle calls in-process, and an
# agent, which folds its own verified replica with evolve).
_ROBOT_SIDE = ("peers/robot/robot.py", "peers/robot/runner.py", "peers/convert.py")


@pytest.mark.parametrize("rel", _ROBOT_SIDE)
def test_the_robot_side_of_peers_never_imports_the_governors_state(rel: str) -> None:
    names = _imports(ROOT / rel)
    core = ("governor.state.state", "governor.fold.evolve")
    assert not [n for n in names if n in core or n.startswith(tuple(c + "." for c in core))], rel


_MUTATORS = frozenset({
    "append", "extend", "insert", "pop", "popitem", "clear", "update", "setdefault", "add", "remove", "discard",
    "sort", "reverse", "__setitem__", "__delitem__",
})
_READERS = frozenset({"len", "sorted", "tuple", "frozenset", "list", "dict", "set", "iter", "any", "all", "min", "max",
                      "sum", "MappingProxyType"})
_CONTAINERS = (ast.Dict, ast.List, ast.Set, ast.DictComp, ast.ListComp, ast.SetComp)


def _module_containers(tree: ast.Module) -> set[str]:
    """Names a module binds at top level to a dict, list or set (a literal, a comprehension or a constructor)."""
    out: set[str] = set()
    for stmt in tree.body:
        targets: list[ast.expr] = []
        value: ast.expr | None = None
        if isinstance(stmt, ast.Assign):
            targets, value = list(stmt.targets), stmt.value
        elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None:
            targets, value = [stmt.target], stmt.value
        mutable = isinstance(value, _CONTAINERS) or (
            isinstance(value, ast.Call) and isinstance(value.func, ast.Name)
            and value.func.id in ("dict", "list", "set", "defaultdict", "OrderedDict", "Counter", "deque")
        )
        if mutable:
            out.update(t.id for t in targets if isinstance(t, ast.Name))
    return out


def _mutations(tree: ast.Module, names: set[str]) -> list[str]:
    """Where a module rebinds a name with `global` or mutates one of `names` in place."""
    found: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Global):
            found.append(f"line {node.lineno}: global {', '.join(node.names)}")
        elif isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Delete)):
            targets = node.targets if isinstance(node, (ast.Assign, ast.Delete)) else [node.target]
            for t in targets:
                base = t.value if isinstance(t, (ast.Subscript, ast.Attribute)) else t
                if isinstance(node, ast.AugAssign) and isinstance(t, ast.Name) and t.id in names:
                    found.append(f"line {node.lineno}: {t.id} updated in place")
                elif t is not base and isinstance(base, ast.Name) and base.id in names:
                    found.append(f"line {node.lineno}: {base.id}[...] written")
        elif isinstance(node, ast.Call):
            func = node.func
            if isinstance(func, ast.Attribute):
                owner = func.value
                if isinstance(owner, ast.Name) and owner.id in names and func.attr in _MUTATORS:
                    found.append(f"line {node.lineno}: {owner.id}.{func.attr}(...)")
            if not (isinstance(func, ast.Name) and func.id in _READERS):
                handed = [a.id for a in node.args if isinstance(a, ast.Name) and a.id in names]
                found.extend(f"line {node.lineno}: {n} handed to a call" for n in handed)
    return found


@pytest.mark.parametrize("path", sorted((ROOT / "governor").rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_core_keeps_no_module_level_mutable_state(path: Path) -> None:
    """DESIGN rule 14: a cache is an explicit object the caller passes in (governor.derive.cache.Derived), never a
    module-level dict, list or set that the module writes to, and never a `global` rebinding."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    assert _mutations(tree, _module_containers(tree)) == []


def test_the_mutable_state_scan_catches_a_module_cache() -> None:
    src = (
        "_SEEN = {}\n_N = 0\n"
        "def f(k):\n    global _N\n    _N += 1\n    _SEEN[k] = 1\n    _SEEN.pop(k)\n"
        "    remember(_SEEN, k)\n    return len(_SEEN)\n"
    )
    tree = ast.parse(src)
    assert _mutations(tree, _module_containers(tree)) == [
        "line 4: global _N", "line 6: _SEEN[...] written", "line 7: _SEEN.pop(...)", "line 8: _SEEN handed to a call",
    ]
