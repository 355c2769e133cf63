"""A commit's ΔB applied to a Draft, lock release, and the flat blackboard's one rule in the fold.

The governed blackboard keeps ownership: a COMMIT fires only on ready work, so a second assignment of a committed
or running node does not apply (IllegalTransition) and a proposal that tries it is refused. A mission declared with
`blackboard="flat"` (the flat-BB ablation, paper §4) keeps no ownership records that anything checks: a COMMIT of
a node that is already committed or running is *written*, not refused (`rewritten`). The node keeps its state
(committed or running), the commit's task update adds its owners to those already on the task record (every robot
written onto the node is working on it until the node ends, so a breakdown or loss of any of them disturbs it and
its end releases every one's trace entry), its interval and reservation are the later write's, its lock grants and
trace entries are added beside the earlier ones. Every robot written onto the node drives there and executes; the
node completes on the first completion (which ends the work of every owner: their trace entries and locks go, and
a robot peer drops its job when it sees the completion), so the other robots' work is wasted; another owner's START
of running work is a repeat, and its COMPLETE of work already completed is refused as illegal (an InputRejected
record, governor.cycle.intake). The independent auditor counts each such write as a duplicate from the
commitments themselves (replay.auditor.auditor)."""

from __future__ import annotations

import msgspec

from governor.errors import NotApplicable
from governor.fold.draft import Draft
from governor.model import ACTIVE, BlackboardMode, ConstraintStatus, Trigger
from governor.proposals import BlackboardDelta, ForestDelta
from governor.state.state import Lock, State

replace = msgspec.structs.replace


def rewritten(state: State, delta: ForestDelta) -> frozenset[str]:
    """The nodes ΔF commits again on a flat blackboard: executable nodes already committed or running whose first
    change in ΔF is a COMMIT (a RELEASE then COMMIT, as a repair writes it, is an ordinary reassignment). Empty on a
    governed blackboard, where such a COMMIT stays illegal."""
    m = state.mission
    if m is None or m.blackboard is not BlackboardMode.FLAT:
        return frozenset()
    nodes = state.forest.nodes
    seen: set[str] = set()
    out: set[str] = set()
    for ch in delta.changes:
        if ch.node in seen:
            continue
        seen.add(ch.node)
        node = nodes.get(ch.node)
        if ch.trigger is Trigger.COMMIT and node is not None and node.executable and node.state in ACTIVE:
            out.add(ch.node)
    return frozenset(out)


def apply_blackboard_delta(d: Draft, delta: BlackboardDelta, proposal: str, kind: str,
                           again: frozenset[str] = frozenset()) -> None:
    """Apply ΔB in its documented order; a task update of a node in `again` (flat: rewritten active work) adds its
    owners to those already written instead of replacing them."""
    for rel in delta.locks_release:
        release_locks(d, rel.node) if rel.resource == "*" else _release_one(d, rel.resource, rel.node)
    for rem in delta.trace_remove:
        robot = d.state.board.robots.get(rem.robot)
        if robot is None:
            raise NotApplicable(kind, f"unknown robot {rem.robot!r}")
        d.board.robots()[rem.robot] = replace(robot, trace=tuple(x for x in robot.trace if x.node != rem.node))
    for upd in delta.tasks:
        task = d.state.board.tasks.get(upd.node)
        if task is None:
            raise NotApplicable(kind, f"no task record for node {upd.node!r}")
        owner = upd.owner
        if upd.node in again:
            owner = task.owner + tuple(r for r in upd.owner if r not in task.owner)
        d.board.tasks()[upd.node] = replace(
            task,
            owner=owner,
            reservation=upd.reservation,
            start=upd.start,
            end=upd.end,
            diagnostics=task.diagnostics + upd.diagnostics,
            proposal=proposal,
        )
    for g in delta.locks_add:
        if g.resource not in d.state.board.resources:
            raise NotApplicable(kind, f"unknown resource {g.resource!r}")
        d.node(g.node, kind)
        wl = d.board.locks()
        lock = Lock(resource=g.resource, node=g.node, holders=g.holders, start=g.start, end=g.end)
        wl[g.resource] = tuple(sorted(wl.get(g.resource, ()) + (lock,), key=lambda lk: (lk.start, lk.node)))
    for add in delta.trace_add:
        robot = d.state.board.robots.get(add.robot)
        if robot is None:
            raise NotApplicable(kind, f"unknown robot {add.robot!r}")
        trace = tuple(sorted(robot.trace + (add.entry,), key=lambda x: (x.start, x.node)))
        d.board.robots()[add.robot] = replace(robot, trace=trace)
    for c in delta.constraints_add:
        if c.id in d.state.board.constraints:
            raise NotApplicable(kind, f"constraint {c.id!r} already exists")
        d.board.constraints()[c.id] = c
    for ch in delta.constraints_change:
        change_constraint(d, ch.id, ch.status, kind)


def release_locks(d: Draft, node_id: str) -> None:
    """Drop every lock `node_id` holds."""
    locks = d.state.board.locks
    touched = [r for r, held in locks.items() if any(lk.node == node_id for lk in held)]
    if touched:
        wl = d.board.locks()
        for r in touched:
            rest = tuple(lk for lk in wl[r] if lk.node != node_id)
            if rest:
                wl[r] = rest
            else:
                del wl[r]


def _release_one(d: Draft, resource: str, node: str) -> None:
    """Drop `node`'s lock on `resource`, if it holds one."""
    held = d.state.board.locks.get(resource, ())
    rest = tuple(lk for lk in held if lk.node != node)
    if len(rest) != len(held):
        wl = d.board.locks()
        if rest:
            wl[resource] = rest
        else:
            del wl[resource]


def change_constraint(d: Draft, cid: str, status: ConstraintStatus, kind: str) -> None:
    """Set a known constraint's status (NotApplicable for an unknown one)."""
    c = d.state.board.constraints.get(cid)
    if c is None:
        raise NotApplicable(kind, f"unknown constraint {cid!r}")
    d.board.constraints()[cid] = replace(c, status=status)
