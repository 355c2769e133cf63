"""The layout of docs/design.md, checked on the source: a change that crosses a boundary fails here.

Three scales of one rule, imports flow one way: between packages (`ALLOWED`), between the subpackages of
`governor/` and `forestboard/` (`PARTS`), and between modules (no import cycle, counting the imports inside
functions and those made for type checking only). The size rule covers the packages and `bench/`."""

from __future__ import annotations

import ast
import importlib.util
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
        "governor.derive.agent_view",  # the view an agent is shown, which the governor rebuilds to check it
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
    # the MCAP edge: the ledger's own subpackage (writer, reader, verifying scan, layout)
    "mcap": ("ledger/mcap/",),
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


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES: dict[str, Path] = {_module_name(p): p for p in _sources()}


def _resolve(name: str) -> str | None:
    """The project module `name` denotes (a module, or the package whose `__init__` defines it), if any."""
    while name and name not in MODULES:
        name = name.rpartition(".")[0]
    return name or None


def _project_imports(text: str, module: str, package: str) -> set[str]:
    """Every project module the source of `module` imports: at top level, inside functions, for type checking."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.Import):
            found.update(r for a in node.names if (r := _resolve(a.name)))
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            origin = ".".join([*base, *([node.module] if node.module else [])])
            for alias in node.names:
                target = f"{origin}.{alias.name}"
                if (r := target if target in MODULES else _resolve(origin)):
                    found.add(r)
    found.discard(module)
    return found


def _module_imports(module: str) -> set[str]:
    """Every project module `module` imports."""
    path = MODULES[module]
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    return _project_imports(path.read_text(encoding="utf-8"), module, package)


GRAPH: dict[str, set[str]] = {m: _module_imports(m) for m in MODULES}


# Inside a package, each part (a subpackage; "" for the package's top-level modules) may import the package's
# top-level modules, itself and the parts listed. governor: the mission model, events, proposals and messages at
# the top, then the state, the fold and the readers derived from a state, the verifier and the baselines' gate,
# the decision cycle, the service. forestboard: commands -> app / evaluation / view -> errors, runtime.
PARTS: dict[str, dict[str, tuple[str, ...]]] = {
    "governor": {
        "": (),
        "state": (),
        "fold": ("state",),
        "derive": ("state",),
        "verify": ("derive", "state"),
        "gates": ("verify", "derive", "fold", "state"),
        "cycle": ("verify", "gates", "derive", "fold", "state"),
        "service": ("cycle", "fold", "state"),
    },
    "forestboard": {
        "": (),
        "view": (),
        "app": ("view",),
        "evaluation": ("app",),
        "commands": ("app", "evaluation", "view"),
    },
}
# Inside forestboard, a command module imports no other command module (shared code lives in app/), except the
# flags several commands declare alike (`commands.flags`: argparse only).
ONE_MODULE_PER_COMMAND = "forestboard.commands"
SHARED_FLAGS = "forestboard.commands.flags"

# Edges that cross the lines above and are still to be removed (none today). Temporary by construction: an entry
# that no longer matches an import fails `test_the_known_exceptions_are_still_there`, so the list only shrinks.
KNOWN_CROSSINGS: frozenset[tuple[str, str]] = frozenset()


def _part(module: str) -> tuple[str, str]:
    """(package, part) of a project module: the part is its subpackage, "" for a top-level module."""
    parts = module.split(".")
    sub = parts[1] if len(parts) > 1 and (ROOT / parts[0] / parts[1]).is_dir() else ""
    return parts[0], sub


def _crossings() -> set[tuple[str, str]]:
    """Imports inside a package that go against its `PARTS` order or from one command module to another."""
    out: set[tuple[str, str]] = set()
    for src, targets in GRAPH.items():
        pkg, part = _part(src)
        if part not in PARTS.get(pkg, {}):
            continue  # not ordered (another package), or a new subpackage the test above names
        for dst in targets:
            dst_pkg, dst_part = _part(dst)
            if dst_pkg != pkg:
                continue
            allowed = dst_part in ("", part, *PARTS[pkg][part])
            between_commands = src != ONE_MODULE_PER_COMMAND and dst not in (ONE_MODULE_PER_COMMAND, SHARED_FLAGS) and (
                src.startswith(ONE_MODULE_PER_COMMAND + ".") and dst.startswith(ONE_MODULE_PER_COMMAND + "."))
            if not allowed or between_commands:
                out.add((src, dst))
    return out


def test_every_subpackage_has_its_place_in_the_order() -> None:
    for pkg, parts in PARTS.items():
        subpackages = {p.parent.name for p in (ROOT / pkg).glob("*/__init__.py")}
        assert subpackages | {""} == set(parts), f"{pkg}: give each subpackage its line in PARTS"


def test_every_subpackage_imports_only_the_parts_below_it() -> None:
    assert sorted(_crossings() - KNOWN_CROSSINGS) == []


def _cycles(graph: dict[str, set[str]]) -> list[frozenset[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative), sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[frozenset[str]] = []
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            node, children = work[-1]
            child = next(children, None)
            if child is not None:
                if child not in index:
                    index[child] = low[child] = len(index)
                    stack.append(child)
                    on_stack.add(child)
                    work.append((child, iter(sorted(graph.get(child, ())))))
                elif child in on_stack:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                component: set[str] = set()
                while not component or node not in component:
                    member = stack.pop()
                    on_stack.discard(member)
                    component.add(member)
                if len(component) > 1:
                    found.append(frozenset(component))
    return sorted(found, key=sorted)


# Import cycles that exist today, each a temporary exception (none: the fold's two halves, the command line's
# composition root and the evaluation grid's were removed). A new cycle fails.
KNOWN_CYCLES: tuple[frozenset[str], ...] = ()

def test_no_import_cycle_outside_the_known_ones() -> None:
    new = [sorted(c) for c in _cycles(GRAPH) if not any(c <= known for known in KNOWN_CYCLES)]
    assert new == [], f"import cycles (counting imports inside functions): {new}"


def test_the_known_exceptions_are_still_there() -> None:
    """An exception that no longer exists leaves its list, so a removed crossing or cycle cannot come back."""
    gone = sorted(KNOWN_CROSSINGS - _crossings())
    assert gone == [], f"no longer imported: remove {gone} from KNOWN_CROSSINGS"
    cycles = _cycles(GRAPH)
    solved = [sorted(k) for k in KNOWN_CYCLES if not any(len(c & k) > 1 for c in cycles)]
    assert solved == [], f"no longer a cycle: remove {solved} from KNOWN_CYCLES"


def test_the_cycle_check_counts_imports_inside_functions() -> None:
    src = (
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from .envelope import Envelope\n"
        "def f():\n    from ledger.codec import canonical_bytes\n    import ledger.chain\n"
    )
    assert _project_imports(src, "ledger.store", "ledger") == {"ledger.envelope", "ledger.codec", "ledger.chain"}
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": {"e"}}
    assert _cycles(graph) == [frozenset({"a", "b", "c"})]


# The size rule (≲400 lines a module, ≲60 lines a function) holds for every module of the project and of bench/. The rooms
# that still break it are listed with their size today: they may shrink, never grow, and leave the list once split.
OVERSIZED_MODULES = {
}
OVERSIZED_FUNCTIONS = {
}


BENCH = sorted((ROOT / "bench").glob("*.py"))


@pytest.mark.parametrize("path", _sources() + BENCH, ids=lambda p: str(p.relative_to(ROOT)))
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


@pytest.mark.parametrize("path", BENCH, ids=lambda p: p.name)
def test_bench_scripts_import_the_installed_packages(path: Path) -> None:
    """A bench script edits no `sys.path` and reaches nothing under tests/; it imports (no run) as it stands."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    edits = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Attribute) and n.attr == "path"
             and isinstance(n.value, ast.Name) and n.value.id == "sys"]
    assert edits == [], f"{path.name} touches sys.path on line(s) {edits}"
    assert not [n for n in _imports(path) if n.split(".")[0] == "tests"], path.name
    spec = importlib.util.spec_from_file_location(f"bench_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    spec.loader.exec_module(importlib.util.module_from_spec(spec))


# The robot peer and its process runner know the mission only from ledger events (docs/design.md rule 10), never the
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
    """docs/design.md rule 14: a cache is an explicit object the caller passes in (governor.derive.cache.Derived), never a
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
