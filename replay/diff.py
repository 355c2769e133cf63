"""What changed between two versions of the mission state, record group by record group."""

from __future__ import annotations

from typing import Any

import msgspec

from governor.state import State

GROUPS = (
    "nodes",
    "tasks",
    "robots",
    "locks",
    "constraints",
    "proposals",
    "verifications",
    "committed",
    "repairs",
    "blocked",
    "cells",
    "rejections",
    "inputs_rejected",
)
SCALARS = ("version", "epoch", "tick", "ended", "epochs", "commits")


def _brief(group: str, value: Any) -> Any:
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
    return msgspec.to_builtins(value)


def diff_states(a: State, b: State) -> dict[str, Any]:
    """{"scalars": {name: [old, new]}, group: {"added": {...}, "removed": [...], "changed": {key: [old, new]}}}."""
    out: dict[str, Any] = {"from": a.version, "to": b.version, "scalars": {}}
    for name in SCALARS:
        if getattr(a, name) != getattr(b, name):
            out["scalars"][name] = [getattr(a, name), getattr(b, name)]
    for group in GROUPS:
        da, db = getattr(a, group), getattr(b, group)
        if da is db:
            continue
        added = {str(k): _brief(group, db[k]) for k in sorted(db.keys() - da.keys(), key=str)}
        removed = [str(k) for k in sorted(da.keys() - db.keys(), key=str)]
        changed = {
            str(k): [_brief(group, da[k]), _brief(group, db[k])]
            for k in sorted(da.keys() & db.keys(), key=str)
            if da[k] != db[k]
        }
        if added or removed or changed:
            out[group] = {"added": added, "removed": removed, "changed": changed}
    return out
