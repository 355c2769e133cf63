"""The global-repair variant's repair source (paper §4.1 and §4.3: "global-repair replans over all non-frozen tasks
instead of using bounded repair"). The decision cycle already widens the repair scope to every node that is not
completed or frozen when a method's repair policy is "global"; this source makes the repair use that width.

Why a source of its own. The bounded method's `ScopedRepairer` only re-assigns the *disturbed* nodes, whatever the
scope, so under a global scope it would behave exactly like bounded repair and the ablation would measure nothing.
A global replanner re-optimises every commitment the scope lets it touch: besides the disturbed work (as the
scoped repairer does), each commitment in the scope whose work has not begun (committed, or running while its owner is still
driving there) is moved to an idle capable robot when that robot's cost B(C, v) is lower than the current
owner's from where it now stands. Those moves rewrite committed work far from the disturbance — the disruption
the paper attributes to global repair. Work already being executed at its site is left alone, and every move is
still an Ω-verified REPAIR."""

from __future__ import annotations


from governor.derive.cost import bid_price, quote
from governor.model import Attributes, NodeState, RobotStatus, Trigger
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind, TravelClaim, assignment
from governor.derive.scope import RepairScope
from governor.state.state import State
from peers.sources.planning import idle_robots, params_of
from peers.sources.repairer import ScopedRepairer


class GlobalReplanner(ScopedRepairer):
    """ScopedRepairer plus re-optimisation of every commitment inside the repair scope whose work has not begun."""

    def propose_repair(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]:
        """The scoped repairer's proposals plus the moves of not-yet-begun work to cheaper idle robots."""
        return super().propose_repair(state, scope, repair) + self._replan(state, scope, repair)

    def _cost(self, state: State, rid: str, attrs: Attributes) -> tuple[float, TravelClaim] | None:
        r = state.board.robots[rid]
        claim = self.planner.claim(state, rid, attrs)
        if claim is None or r.power <= 0:
            return None
        price = bid_price([claim.energy], attrs.work, [r.power], params_of(state).gamma, weight_work_first=True)
        return price, claim

    def _replan(self, state: State, scope: RepairScope, repair: str) -> list[Proposal]:
        in_scope = set(scope.scope)
        disturbed = set(scope.disturbed)
        idle = idle_robots(state)
        out: list[Proposal] = []
        params = params_of(state)
        for nid in sorted(in_scope - disturbed):
            node = state.forest.nodes.get(nid)
            task = state.board.tasks.get(nid)
            if node is None or node.attrs is None or task is None or len(task.owner) != 1 or not idle:
                continue
            moving = node.state is NodeState.RUNNING and state.board.robots[task.owner[0]].status is RobotStatus.MOVING
            if node.state is not NodeState.COMMITTED and not moving:
                continue
            old = self._cost(state, task.owner[0], node.attrs)
            need = set(node.attrs.caps)
            cands = set(node.contract.candidates)
            best: tuple[float, str, TravelClaim] | None = None
            for rid in idle:
                if not need <= set(state.board.robots[rid].caps) or (cands and rid not in cands):
                    continue
                priced = self._cost(state, rid, node.attrs)
                if priced is not None and (best is None or (priced[0], rid) < (best[0], best[1])):
                    best = (priced[0], rid, priced[1])
            if best is None or (old is not None and best[0] >= old[0]):
                continue
            _, rid, claim = best
            q = quote(state.clock.tick, node.contract.anchor, node.attrs.work, [state.board.robots[rid].power], [claim], params,
                      weight_work_first=True)
            base = assignment(pid=f"{repair}-replan-{nid}-{rid}", source="replanner", version=state.version,
                              node=nid, coalition=(rid,), claims=(claim,), start=q.start, end=q.end,
                              resources=node.attrs.resources, cost=q.cost, scope=tuple(sorted(in_scope)),
                              repair=repair)
            changes = (NodeChange(node=nid, trigger=Trigger.RELEASE),) + base.delta_f.changes
            out.append(Proposal(id=base.id, kind=ProposalKind.REPAIR, source=base.source, version=base.version,
                                scope=base.scope, coalition=base.coalition, delta_f=ForestDelta(changes=changes),
                                delta_b=base.delta_b, cost=base.cost, claims=base.claims, repair=repair,
                                rationale="global replanning: move work not yet begun to a cheaper idle robot"))
        return out
