"""What changed between two versions of the mission state, record group by record group.

Each record is compared by what the diff shows of it (`_brief`), so a record whose shown fields are the same in
both versions is not "changed" (a robot whose only change is a field not shown makes no empty line). Lists of
ids (a node's children and preds, a robot's trace, a task's owner) change as `+added -removed`, never printed
whole twice. A node's last verdict is shown as "committed" once the node is committed, running or completed
through a commit: the rejections that follow a commit (competing bids for work already taken) do not make a
committed node look rejected."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgspec

from governor.state.state import State

# each record group and scalar by the name the diff reports it under, read from the part of the State holding it
GROUPS: tuple[tuple[str, Callable[[State], dict[Any, Any]]], ...] = (
    ("nodes", lambda s: s.forest.nodes),
    ("tasks", lambda s: s.board.tasks),
    ("robots", lambda s: s.board.robots),
    ("locks", lambda s: s.board.locks),
    ("constraints", lambda s: s.board.constraints),
    ("proposals", lambda s: s.board.proposals),
    ("verifications", lambda s: s.board.verifications),
    ("committed", lambda s: s.books.committed),
    ("repairs", lambda s: s.books.repairs),
    ("blocked", lambda s: s.belief.blocked),
    ("cells", lambda s: s.belief.cells),
    ("rejections", lambda s: s.board.rejections),
    ("inputs_rejected", lambda s: s.books.inputs_rejected),
)
SCALARS: tuple[tuple[str, Callable[[State], Any]], ...] = (
    ("version", lambda s: s.version),
    ("epoch", lambda s: s.clock.epoch),
    ("tick", lambda s: s.clock.tick),
    ("ended", lambda s: s.clock.ended),
    ("epochs", lambda s: s.books.epochs),
    ("commits", lambda s: s.books.commits),
)


_HELD = frozenset({"committed", "running", "completed"})


def _brief(group: str, value: Any, state: State, key: Any) -> Any:
    if group == "verifications":
        node, task = state.forest.nodes.get(key), state.board.tasks.get(key)
        if node is not None and node.state.value in _HELD and task is not None and task.proposal is not None:
            return {"proposal": task.proposal, "verdict": f"committed ({node.state.value})"}
    if group == "nodes":
        return {"state": value.state.value, "grounded": value.attrs is not None, "preds": list(value.preds),
                "children": list(value.children)}
    if group == "robots":
        return {"x": value.x, "y": value.y, "energy": value.energy, "status": value.status,
                "trace": [e.node for e in value.trace]}
    if group == "locks":
        return [f"{lk.node}[{lk.start},{lk.end})" for lk in value]
    if group == "constraints":
        return value.status.value
    if group == "tasks":
        return {"owner": list(value.owner), "start": value.start, "end": value.end, "progress": value.progress}
    if group == "verifications":
        return {"proposal": value.proposal, "verdict": "accepted" if value.ok else
                "rejected (failed " + ", ".join(value.failed()) + ")"}
    if group == "proposals":
        return {"kind": value.kind.value, "source": value.source, "coalition": list(value.coalition),
                "cost": value.cost}
    return msgspec.to_builtins(value)


def diff_states(a: State, b: State) -> dict[str, Any]:
    """{"scalars": {name: [old, new]}, group: {"added": {...}, "removed": [...], "changed": {key: [old, new]}}}."""
    out: dict[str, Any] = {"from": a.version, "to": b.version, "scalars": {}}
    for name, scalar in SCALARS:
        if scalar(a) != scalar(b):
            out["scalars"][name] = [scalar(a), scalar(b)]
    for group, records in GROUPS:
        da, db = records(a), records(b)
        if da is db:
            continue
        added = {str(k): _brief(group, db[k], b, k) for k in sorted(db.keys() - da.keys(), key=str)}
        removed = [str(k) for k in sorted(da.keys() - db.keys(), key=str)]
        changed = {}
        for k in sorted(da.keys() & db.keys(), key=str):
            if da[k] != db[k]:
                old, new = _brief(group, da[k], a, k), _brief(group, db[k], b, k)
                if old != new:  # shown the same: not a change the diff can show
                    changed[str(k)] = [old, new]
        if added or removed or changed:
            out[group] = {"added": added, "removed": removed, "changed": changed}
    return out


def _text(value: Any) -> str:
    """A value as a person reads it: `key value` pairs, lists in brackets, floats without noise."""
    if isinstance(value, dict):
        return ", ".join(f"{k} {_text(v)}" for k, v in value.items()) or "{}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_text(v) for v in value) + "]"
    if isinstance(value, float):
        return f"{value:.6g}"
    if value is None:
        return "-"
    return str(value)


def _change(old: Any, new: Any) -> str:
    """old -> new; for two records, only the fields that differ; a list of ids as what was added and removed."""
    if isinstance(old, dict) and isinstance(new, dict):
        keys = [k for k in (*old, *(k for k in new if k not in old)) if old.get(k) != new.get(k)]
        return "; ".join(f"{k} {_field(old.get(k), new.get(k))}" for k in keys)
    return f"{_text(old)} -> {_text(new)}"


def _field(old: Any, new: Any) -> str:
    if isinstance(old, list) and isinstance(new, list) and all(isinstance(x, str) for x in (*old, *new)):
        gone, came = [x for x in old if x not in new], [x for x in new if x not in old]
        if gone or came:
            return " ".join([*(f"+{x}" for x in came), *(f"-{x}" for x in gone)])
        return f"reordered {_text(new)}"
    return f"{_text(old)} -> {_text(new)}"


def diff_lines(out: dict[str, Any]) -> list[str]:
    """`diff_states`' result as text lines: + added, - removed, ~ changed (only what changed)."""
    lines = [f"versions {out['from']} -> {out['to']}"]
    lines += [f"  {name}: {_text(old)} -> {_text(new)}" for name, (old, new) in out["scalars"].items()]
    for group, _ in GROUPS:
        change = out.get(group)
        if change is None:
            continue
        n = len(change["added"]), len(change["removed"]), len(change["changed"])
        lines.append(f"{group}: {n[0]} added, {n[1]} removed, {n[2]} changed")
        lines += [f"  + {k}: {_text(v)}" for k, v in change["added"].items()]
        lines += [f"  - {k}" for k in change["removed"]]
        lines += [f"  ~ {k}: {_change(old, new)}" for k, (old, new) in change["changed"].items()]
    if len(lines) == 1 + len(out["scalars"]) and not out["scalars"]:
        lines.append("  no change")
    return lines
