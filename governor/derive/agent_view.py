"""The view an agent reasons over each epoch: a compact, JSON-ready summary of the mission State, the same for
every backend (a model is shown it as JSON; its digest is recorded with what the model said).

It lives in the governor because the governor rebuilds it: an agent's answer states the ledger version its view
was built from and the view's digest, and the governor recomputes that digest from its own State at the epoch's
opening (governor.cycle.intake.view_refusal). What the ledger records as "what the agent was shown" is then the
governor's finding, not the agent's claim.

The view (every list sorted by id; numbers rounded to 0.01; at most `MAX_FRONTIER` frontier nodes — the first
by id — and the count of those left out):

- `mission`: {id, scenario, source (the agent's own id), epoch, tick, version (propose against it),
  epoch_ticks, beta};
- `frontier`: the nodes that may be assigned now, each {id, tree, parent, summary, x, y, caps (capabilities a
  coalition needs together), work, energy, team (members needed), resources (locked while it runs), preds,
  earliest, deadline, candidates (robots allowed; empty: any), safety_critical};
- `robots`: {id, x, y, energy, reserve, capacity, power, caps, status (idle|moving|working|broken|lost),
  committed (nodes of its trace)};
- `locks`: {resource, node, holders, start, end} that have not ended;
- `constraints`: the live ones (protective, verified-soft, verified-hard), {id, type, status, guard, nodes,
  resources, robots, zones, cells (how many map cells), until, safety_critical};
- `repairs`: the open repair scopes, {id, epoch, disturbed, scope, boundary};
- `counts`: nodes per state.

It says nothing the ledger does not: it is a pure function of the folded State, the source id and the epoch's
frontier."""

from __future__ import annotations

import hashlib
from typing import Any

import msgspec

from governor.model import LIVE_CONSTRAINT, RepairStatus
from governor.state.state import State, node_counts

MAX_FRONTIER = 40


def _r(v: float) -> float:
    return round(float(v), 2)


def view_digest(view: dict[str, Any]) -> str:
    """sha256 of the view's canonical JSON (keys sorted), the digest recorded with what the model said."""
    return hashlib.sha256(msgspec.json.encode(view, order="deterministic")).hexdigest()


def agent_view(state: State, source: str, frontier: tuple[str, ...]) -> dict[str, Any]:
    """The view of `state` for `source` (see the module docstring)."""
    m = state.mission
    params = m.params if m is not None else None
    ids = sorted(n for n in frontier if n in state.forest.nodes)
    return {
        "mission": {"id": m.mission if m else "", "scenario": m.scenario if m else "", "source": source,
                    "epoch": state.clock.epoch, "tick": state.clock.tick, "version": state.version,
                    "epoch_ticks": params.epoch_ticks if params else 0, "beta": params.beta if params else 0.0},
        "frontier": [_node(state, nid) for nid in ids[:MAX_FRONTIER]],
        "frontier_left_out": max(0, len(ids) - MAX_FRONTIER),
        "robots": [_robot(state, rid) for rid in sorted(state.board.robots)],
        "locks": [{"resource": lk.resource, "node": lk.node, "holders": list(lk.holders), "start": lk.start,
                   "end": lk.end}
                  for res in sorted(state.board.locks) for lk in state.board.locks[res] if lk.end > state.clock.tick],
        "constraints": [_constraint(state, cid) for cid in sorted(state.board.constraints) if _live(state, cid)],
        "repairs": [{"id": r.id, "epoch": r.epoch, "disturbed": list(r.disturbed), "scope": list(r.scope),
                     "boundary": list(r.boundary)}
                    for _, r in sorted(state.books.repairs.items()) if r.status is RepairStatus.OPEN],
        "counts": node_counts(state),
    }


def _node(state: State, nid: str) -> dict[str, Any]:
    n = state.forest.nodes[nid]
    a, c = n.attrs, n.contract
    out: dict[str, Any] = {"id": nid, "tree": n.tree, "parent": n.parent, "summary": c.summary,
                           "preds": list(n.preds), "candidates": list(c.candidates),
                           "safety_critical": c.safety_critical,
                           "earliest": c.anchor.earliest if c.anchor else 0,
                           "deadline": c.anchor.deadline if c.anchor else None}
    if a is not None:
        out.update(x=_r(a.x), y=_r(a.y), caps=list(a.caps), work=_r(a.work), energy=_r(a.energy), team=a.team,
                   resources=list(a.resources))
    return out


def _robot(state: State, rid: str) -> dict[str, Any]:
    r = state.board.robots[rid]
    return {"id": rid, "x": _r(r.x), "y": _r(r.y), "energy": _r(r.energy), "reserve": _r(r.reserve),
            "capacity": _r(r.capacity), "power": _r(r.power), "caps": list(r.caps), "status": r.status,
            "committed": [e.node for e in r.trace]}


def _live(state: State, cid: str) -> bool:
    """Whether constraint `cid` is live and has not run out by the state's tick."""
    c = state.board.constraints[cid]
    return c.status in LIVE_CONSTRAINT and (c.until is None or c.until > state.clock.tick)


def _constraint(state: State, cid: str) -> dict[str, Any]:
    c = state.board.constraints[cid]
    return {"id": cid, "type": c.type, "status": c.status.value, "guard": c.guard, "nodes": list(c.scope.nodes),
            "resources": list(c.scope.resources), "robots": list(c.scope.robots), "zones": list(c.scope.zones),
            "cells": len(c.scope.cells), "until": c.until, "safety_critical": c.safety_critical}
