"""A readable summary of the mission state at one version: task-node and survey/scout state counts
(governor.state.counts), robots (pose, energy, trace),
locks, constraints with their status, repairs, failed verifier checks per predicate (`failed_checks`: one
rejected proposal may fail several), and the derived ECT's size; `node_list` lists every node."""

from __future__ import annotations

from typing import Any

from governor.state.counts import counts_dict, mission_counts
from governor.state.state import State, Undeclared, state_digest


def ect_summary_of(state: State) -> dict[str, Any]:
    """The ECT summary for this version."""
    from governor.derive.ect import derive_ect, ect_summary

    return ect_summary(derive_ect(state))


def audit_summary(state: State | Undeclared) -> dict[str, Any]:
    """The audit view of a state, JSON-ready (only the version and digest before the mission is declared)."""
    if isinstance(state, Undeclared):
        return {"version": state.version, "state_digest": state_digest(state), "mission": None,
                "counts": counts_dict(mission_counts(state))}
    m = state.mission
    counts = mission_counts(state)
    return {
        "version": state.version,
        "state_digest": state_digest(state),
        "mission": {"id": m.mission, "scenario": m.scenario, "seed": m.seed, "method": m.method},
        "epoch": state.clock.epoch,
        "tick": state.clock.tick,
        "ended": state.clock.ended,
        "nodes": counts.task_states,
        "surveys_and_scouts": counts.survey_states,
        "counts": counts_dict(counts),
        "robots": {
            rid: {
                "x": r.x,
                "y": r.y,
                "energy": r.energy,
                "status": r.status,
                "trace": [{"node": e.node, "start": e.start, "end": e.end, "energy": e.energy} for e in r.trace],
            }
            for rid, r in sorted(state.board.robots.items())
        },
        "locks": {
            res: [{"node": lk.node, "holders": list(lk.holders), "start": lk.start, "end": lk.end} for lk in held]
            for res, held in sorted(state.board.locks.items())
        },
        "constraints": {
            cid: {"type": c.type, "status": c.status.value, "source": c.source, "until": c.until}
            for cid, c in sorted(state.board.constraints.items())
        },
        "repairs": {rid: {"status": r.status, "scope": len(r.scope)} for rid, r in sorted(state.books.repairs.items())},
        "commits": state.books.commits,
        "failed_checks": dict(sorted(state.board.rejections.items())),
        "inputs_rejected": dict(sorted(state.books.inputs_rejected.items())),
        "ect": ect_summary_of(state),
    }


def node_list(state: State) -> dict[str, dict[str, Any]]:
    """Every node id (sorted) with its state, whether it is executable, and its owner."""
    out: dict[str, dict[str, Any]] = {}
    for nid in sorted(state.forest.nodes):
        node, task = state.forest.nodes[nid], state.board.tasks.get(nid)
        out[nid] = {"state": node.state.value, "executable": node.executable,
                    "owner": list(task.owner) if task is not None else []}
    return out
