"""Repair proposals and the deterministic fallback optimisation, as a proposal source the composition root hands
to the decision cycle (docs/design.md rule 11: planning belongs to proposal sources, which plan on the BELIEF map).

Inside a repair scope, every disturbed node that needs new work (released, failed, or owned by a lost/broken
robot) gets re-assignment proposals: ΔF = [RELEASE | RETRY,] COMMIT, ΔB = the new owner's task record, locks and
trace entry. `propose_repair` offers the few nearest capable robots; `fallback` searches every capable robot (and
two-robot coalitions where one robot lacks a capability) — still only for nodes in the same scope."""

from __future__ import annotations

import math

from governor.derive.cost import quote
from governor.model import UNAVAILABLE, Node, NodeState, Trigger
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind, TravelClaim, assignment
from governor.derive.scope import RepairScope
from governor.state.state import State
from peers.sources.planning import BeliefPlanner, params_of


class ScopedRepairer:
    """The RepairSource of the full method: re-assign disturbed work inside the repair scope."""

    def __init__(self, nearest: int = 3) -> None:
        self.planner = BeliefPlanner(known_only=True)
        self.nearest = nearest

    def propose_repair(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]:
        """Re-assignments of the disturbed work in `scope` to the few nearest capable idle robots."""
        return self._proposals(state, scope, repair, limit=self.nearest, coalitions=False)

    def fallback(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]:
        """The fallback optimisation: every capable idle robot, and pairs where no single robot is capable."""
        return self._proposals(state, scope, repair, limit=None, coalitions=True)

    def _proposals(self, state: State, scope: RepairScope, repair: str, *, limit: int | None, coalitions: bool) -> list[Proposal]:
        out: list[Proposal] = []
        in_scope = set(scope.scope)
        for nid in scope.disturbed:
            node = state.forest.nodes.get(nid)
            if node is None or nid not in in_scope or node.attrs is None:
                continue
            if node.state not in (NodeState.COMMITTED, NodeState.RUNNING, NodeState.FAILED, NodeState.READY):
                continue
            out += self._for_node(state, node, repair, tuple(sorted(in_scope)), limit, coalitions)
        return out

    def _for_node(self, state: State, node: Node, repair: str, scope: tuple[str, ...], limit: int | None,
                  coalitions: bool) -> list[Proposal]:
        attrs = node.attrs
        if attrs is None:
            return []
        need = set(attrs.caps)
        task = state.board.tasks.get(node.id)
        # neither the robots that hold it now nor those that just failed it: a repair is another robot's chance
        old_owner = set(task.owner) | set(task.failed_by) if task is not None else set()
        free = [r for rid, r in sorted(state.board.robots.items())
                if r.status not in UNAVAILABLE and not r.trace and rid not in old_owner
                and (not node.contract.candidates or rid in node.contract.candidates)]
        free.sort(key=lambda r: (math.hypot(r.x - attrs.x, r.y - attrs.y), r.id))
        teams: list[tuple[str, ...]] = [(r.id,) for r in free if need <= set(r.caps)]
        if coalitions:
            for i, a in enumerate(free):
                for b in free[i + 1:]:
                    if not need <= set(a.caps) and not need <= set(b.caps) and need <= set(a.caps) | set(b.caps):
                        teams.append(tuple(sorted((a.id, b.id))))
        if limit is not None:
            teams = teams[:limit]
        pre: list[NodeChange] = []
        if node.state in (NodeState.COMMITTED, NodeState.RUNNING):
            pre.append(NodeChange(node=node.id, trigger=Trigger.RELEASE))
        elif node.state is NodeState.FAILED:
            pre.append(NodeChange(node=node.id, trigger=Trigger.RETRY))
        out: list[Proposal] = []
        params = params_of(state)
        for team in teams:
            claims: list[TravelClaim] = []
            for rid in team:
                c = self.planner.claim(state, rid, attrs)
                if c is None:
                    break
                claims.append(c)
            else:
                q = quote(state.clock.tick, node.contract.anchor, attrs.work, [state.board.robots[r].power for r in team], claims,
                          params)
                base = assignment(pid=f"{repair}-{node.id}-{'+'.join(team)}", source="repairer",
                                  version=state.version, node=node.id, coalition=team, claims=tuple(claims),
                                  start=q.start, end=q.end, resources=attrs.resources, cost=q.cost, scope=scope, repair=repair)
                delta_f = ForestDelta(changes=tuple(pre) + base.delta_f.changes)
                out.append(Proposal(id=base.id, kind=ProposalKind.REPAIR, source=base.source, version=base.version,
                                    scope=base.scope, coalition=base.coalition, delta_f=delta_f,
                                    delta_b=base.delta_b, cost=base.cost, claims=base.claims, repair=repair,
                                    rationale="re-assign disturbed work inside the repair scope"))
        return out
