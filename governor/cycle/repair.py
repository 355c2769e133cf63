"""Repair: what a disturbance does to committed work, and how the cycle answers it.

Disturbances are the failed work and the active work of broken or lost robots the intake found, plus the work
found here: committed work whose claimed path crosses a newly blocked cell or a hard keepout, or whose robot's
reported energy no longer covers its pending trace plus reserve.

With structural repair (Eq. 12, then the appendix's repair and fallback) the cycle opens one repair `R<epoch>`:
the scope is the hard closure of the
disturbance (bounded, `scope.affected_scope`) or every unfinished node (global, `scope.global_scope`), recorded as
RepairScoped. The repair source's proposals inside that scope are selected like any candidates, then its fallback
optimisation in the same scope; disturbed work still owned after both is deferred (released or retried back to the
frontier, the smallest verified repair), and what cannot even be deferred blocks its branch. Without structural
repair a lost robot's commitments only go back to the frontier (local release); failed work stays failed."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from governor.cycle.epoch import Epoch, Stats
from governor.cycle.policy import RepairMode
from governor.cycle.selection import Selection
from governor.cycle.sources import RepairSource
from governor.events import BranchBlocked, NodeTransitioned, RepairScoped
from governor.model import ACTIVE, NodeState, RobotStatus, Trigger
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind, nodes_of
from governor.derive.scope import affected_scope, global_scope
from governor.state.state import State

_DEFERRABLE = (NodeState.COMMITTED, NodeState.RUNNING, NodeState.FAILED)  # released or retried by a DEFER
_BLOCKABLE = (NodeState.OPEN, NodeState.READY, NodeState.FAILED)  # left for BranchBlocked


def path_and_energy_disturbances(ep: Epoch) -> set[str]:
    """Committed work whose claimed path crosses a newly blocked cell or a hard keepout, or whose robot's
    reported energy no longer covers its pending trace plus reserve."""
    from governor.derive.beliefs import forbidden_cells

    s = ep.state
    bad = forbidden_cells(s, ep.derived)
    blocked = s.belief.blocked
    out: set[str] = set()
    for rid in sorted(s.board.robots):
        r = s.board.robots[rid]
        if r.status is RobotStatus.LOST or not r.trace:
            continue
        pending = [e for e in r.trace if s.forest.nodes[e.node].state is NodeState.COMMITTED]
        for e in r.trace:
            if s.forest.nodes[e.node].state in ACTIVE and (
                not bad.isdisjoint(e.path) or not blocked.keys().isdisjoint(e.path)
            ):
                out.add(e.node)
        if pending and sum(e.energy for e in pending) + r.reserve > r.energy + 1e-9:
            out |= {e.node for e in pending}
    return out


@dataclass
class Repair:
    """The repair step: a policy's repair mode, its repair source and the selection its proposals go through."""

    mode: RepairMode
    source: RepairSource | None
    selection: Selection
    clock: Callable[[], float]
    stats: Stats

    def repair(self, ep: Epoch, disturbed: list[str]) -> None:
        """Scope, repair proposals in scope, else fallback in the same scope, else defer, else block (Eq. 12)."""
        from governor.derive.ect import derive_ect

        t0, p0 = self.clock(), self.stats.t_propose
        s = ep.state
        t1 = self.clock()
        ect = derive_ect(s)
        self.stats.t_ect += self.clock() - t1
        scope = (global_scope if self.mode is RepairMode.GLOBAL else affected_scope)(s, ect, disturbed)
        rid = f"R{ep.epoch}"
        ep.emit(RepairScoped(repair=rid, epoch=ep.epoch, disturbed=tuple(disturbed), units=scope.units,
                             scope=scope.scope, boundary=scope.boundary, reason="disturbance"))
        self.stats.repairs += 1
        pending = set(disturbed)
        if self.source is not None:
            for stage in (self.source.propose_repair, self.source.fallback):
                if not pending:
                    break
                made = self.selection.generated(stage, ep.state, scope, rid)
                for p in self.selection.select_and_commit(ep, made):
                    pending -= set(nodes_of(p))
        self._defer_or_block(ep, pending, rid)
        self.stats.t_repair += self.clock() - t0 - (self.stats.t_propose - p0)  # the source's time is proposal time

    def _defer_or_block(self, ep: Epoch, pending: set[str], rid: str) -> None:
        """Release or retry disturbed work nobody took; block the branch of what is left."""
        nodes = ep.state.forest.nodes
        needs = sorted(n for n in pending if nodes[n].state in _DEFERRABLE)
        if needs:
            if self.selection.select_and_commit(ep, [defer_proposal(ep.state, needs, rid)]):
                pending -= set(needs)
        nodes = ep.state.forest.nodes
        blockable = sorted(n for n in pending if nodes[n].state in _BLOCKABLE)
        if blockable:
            blocked = BranchBlocked(repair=rid, nodes=tuple(blockable), reason="no verified repair", tick=ep.tick)
            if ep.attempt(blocked) is None:
                self.stats.blocked += 1


def local_release(ep: Epoch, disturbed: list[str]) -> None:
    """Without structural repair: a lost robot's commitments go back to the frontier; failed work stays failed."""
    s = ep.state
    for nid in disturbed:
        if s.forest.nodes[nid].state in ACTIVE:
            ep.attempt(NodeTransitioned(node=nid, trigger=Trigger.RELEASE, tick=ep.tick, reason="owner lost"))


def defer_proposal(s: State, nodes: list[str], repair: str) -> Proposal:
    """Release active or failed work back to the frontier (kind DEFER): the smallest verified repair."""
    changes = []
    for n in nodes:
        trig = Trigger.RETRY if s.forest.nodes[n].state is NodeState.FAILED else Trigger.RELEASE
        changes.append(NodeChange(node=n, trigger=trig))
    return Proposal(
        id=f"{repair}-defer",
        kind=ProposalKind.DEFER,
        source="governor",
        version=s.version,
        scope=tuple(nodes),
        delta_f=ForestDelta(changes=tuple(changes)),
        cost=0.0,
        repair=repair,
        rationale="release disturbed work to the frontier",
    )
