"""Repair proposals and the deterministic fallback optimisation, as a proposal source the composition root hands
to the decision cycle (DESIGN rule 11: planning belongs to proposal sources, which plan on the BELIEF map).

Inside a repair scope, every disturbed node that needs new work (released, failed, or owned by a lost/broken
robot) gets re-assignment proposals: ΔF = [RELEASE | RETRY,] COMMIT, ΔB = the new owner's task record, locks and
trace entry. `propose_repair` offers the few nearest capable robots; `fallback` searches every capable robot (and
two-robot coalitions where one robot lacks a capability) — still only for nodes in the same scope."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from governor.cost import exec_energy, quote, to_ticks
from governor.model import NodeState, Trigger
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind, TravelClaim, assignment
from sim2d import NoPath
from sim2d.planner import CostGrid


class BeliefPlanner:
    """Plans on the governor's current belief map (prior fields, known-blocked cells, hard keepouts). With
    `known_only`, ground whose passability nobody knows (neither surveyed nor sensed) is avoided too — the plans a
    verified method needs, since Ω refuses paths over unknown ground; the baselines' allocators plan without it."""

    def __init__(self, known_only: bool = False) -> None:
        self.known_only = known_only
        self._key: tuple[int, int, int, int] | None = None
        self._grid: CostGrid | None = None
        self._arrays: tuple[Any, ...] | None = None

    def grid(self, state: Any) -> CostGrid:
        world = state.world
        if self._arrays is None:
            self._arrays = tuple(
                np.frombuffer(g.data, dtype="<f8").reshape(g.height, g.width).astype(np.float64)
                for g in (world.mu_e, world.sigma_e, world.mu_t, world.sigma_t)
            )
        hard = sorted({c for con in state.constraints.values() if con.type == "keepout"
                       and con.status.value in ("verified-hard", "protective") for c in con.scope.cells})
        unknown_aware = self.known_only and world.surveyed is not None
        key = (len(state.blocked), hash(tuple(hard)), id(world), len(state.sensed) if unknown_aware else -1)
        if self._grid is None or self._key != key:
            mask = np.zeros((world.mu_e.height, world.mu_e.width), dtype=bool)
            if unknown_aware:
                mask[:] = True
                known = np.fromiter(list(world.surveyed) + list(state.sensed), dtype=np.int64)
                if known.size:
                    mask.flat[known] = False
            cells = np.fromiter(list(state.blocked) + hard, dtype=np.int64)
            if cells.size:
                mask.flat[cells] = True
            self._grid = CostGrid(*self._arrays, mask, world.mu_e.cell_m, state.mission.params.beta)
            self._key = key
        return self._grid

    def claim(self, state: Any, rid: str, x: float, y: float, gx: float, gy: float) -> TravelClaim | None:
        world = state.world
        w, h, cm = world.mu_e.width, world.mu_e.height, world.mu_e.cell_m
        robot = state.robots[rid]

        def cell(px: float, py: float) -> tuple[int, int]:
            return (min(w - 1, max(0, int(px // cm))), min(h - 1, max(0, int(py // cm))))

        try:
            plan = self.grid(state).plan(cell(x, y), cell(gx, gy), robot.eta_e, robot.eta_t)
        except NoPath:
            return None
        ticks = to_ticks(plan.time_s, state.mission.params.tick_s)
        return TravelClaim(robot=rid, path=tuple(c[1] * w + c[0] for c in plan.cells), energy=plan.energy,
                           ticks=ticks, exec_energy=0.0)


class ScopedRepairer:
    """The RepairSource of the full method: re-assign disturbed work inside the repair scope."""

    def __init__(self, nearest: int = 3) -> None:
        self.planner = BeliefPlanner(known_only=True)
        self.nearest = nearest

    def propose_repair(self, state: Any, scope: Any, repair: str) -> list[Proposal]:
        return self._proposals(state, scope, repair, limit=self.nearest, coalitions=False)

    def fallback(self, state: Any, scope: Any, repair: str) -> list[Proposal]:
        return self._proposals(state, scope, repair, limit=None, coalitions=True)

    def _proposals(self, state: Any, scope: Any, repair: str, *, limit: int | None, coalitions: bool) -> list[Proposal]:
        out: list[Proposal] = []
        in_scope = set(scope.scope)
        for nid in scope.disturbed:
            node = state.nodes.get(nid)
            if node is None or nid not in in_scope or node.attrs is None:
                continue
            if node.state not in (NodeState.COMMITTED, NodeState.RUNNING, NodeState.FAILED, NodeState.READY):
                continue
            out += self._for_node(state, node, repair, tuple(sorted(in_scope)), limit, coalitions)
        return out

    def _for_node(self, state: Any, node: Any, repair: str, scope: tuple[str, ...], limit: int | None,
                  coalitions: bool) -> list[Proposal]:
        attrs = node.attrs
        need = set(attrs.caps)
        old_owner = set(state.tasks[node.id].owner) if node.id in state.tasks else set()
        free = [r for rid, r in sorted(state.robots.items())
                if r.status not in ("lost", "broken") and not r.trace and rid not in old_owner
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
        params = state.mission.params
        for team in teams:
            claims = []
            for rid in team:
                r = state.robots[rid]
                c = self.planner.claim(state, rid, r.x, r.y, attrs.x, attrs.y)
                if c is None:
                    break
                claims.append(TravelClaim(robot=rid, path=c.path, energy=c.energy, ticks=c.ticks,
                                          exec_energy=exec_energy(r.eta_e, attrs.energy)))
            else:
                q = quote(state.tick, node.contract.anchor, attrs.work, [state.robots[r].power for r in team], claims,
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
