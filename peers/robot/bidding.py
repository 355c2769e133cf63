"""A robot's bids (appendix): for the frontier nodes it can serve — alone, or with the cheapest idle partner that
covers the missing capabilities — it plans on its BELIEF map (μ + βσ of the prior updated by every recorded terrain
measurement, known obstacles, hard keepouts) and proposes the assignment with its travel claims, priced and timed
by governor.derive.cost (B(C, v) = Σ E_trav + γ τ_v^C over the predicted interval), the same rule every other
proposal source uses. A path through ground nobody knows is not bid: the robot proposes a scout node at the last
known cell on the way instead, so the next plan reaches further.

The belief-map cost grid comes from a sim2d GridCache: the robot's own by default, or one shared with the other
robots of an in-process mission (the same belief gives the same grid, so each search is made once for all)."""

from __future__ import annotations

import math

import numpy as np

from governor.derive.cost import exec_energy, quote, to_ticks
from governor.events import MissionDeclared
from governor.model import Attributes, Contract, NodeSpec
from governor.proposals import ForestDelta, Proposal, ProposalKind, TravelClaim, assignment
from peers.convert import cell_index
from peers.robot.knowledge import Knowledge
from peers.robot.terrain_belief import TerrainBelief
from sim2d import NoPath
from sim2d.planner import CostGrid, GridCache


class Bidder:
    """The bids of robot `robot_id` on what `know` knows, its terrain belief planned through `grids`."""

    def __init__(self, robot_id: str, decl: MissionDeclared, know: Knowledge, terrain: TerrainBelief,
                 grids: GridCache, bids_per_epoch: int) -> None:
        self.id = robot_id
        self.params = decl.params
        self.spec = next(r for r in decl.robots if r.id == robot_id)
        self.specs = {r.id: r for r in decl.robots}
        self.know = know
        self.terrain = terrain
        self.bids_per_epoch = bids_per_epoch
        self._grids = grids
        self._grid: CostGrid | None = None
        self._grid_key: tuple[int, int, tuple[int, int]] | None = None

    def bids(self, epoch: int, version: int, tick: int, frontier: tuple[str, ...], pose: tuple[float, float],
             energy: float) -> tuple[Proposal, ...]:
        """The best `bids_per_epoch` assignments over `frontier` (and at most one scout), from `pose` with `energy`."""
        my_caps = set(self.spec.caps)
        scored: list[tuple[float, Proposal]] = []
        for nid in frontier:
            attrs = self.know.attrs.get(nid)
            if attrs is None:
                continue
            cands = self.know.candidates.get(nid, ())
            if cands and self.id not in cands:
                continue
            need = set(attrs.caps)
            if not need & my_caps and need:
                continue
            coalition = [self.id]
            if not need <= my_caps:
                partner = self._partner(need - my_caps, attrs, cands)
                if partner is None:
                    continue
                coalition.append(partner)
            prop = self._proposal(epoch, tick, version, nid, attrs, tuple(sorted(coalition)), pose, energy)
            if prop is not None:
                scored.append((prop.cost, prop))
        scored.sort(key=lambda cp: (cp[0], cp[1].id))
        bids = [p for _, p in scored if p.kind is not ProposalKind.DIAGNOSE][: self.bids_per_epoch]
        scouts = [p for _, p in scored if p.kind is ProposalKind.DIAGNOSE]
        return tuple(bids + scouts[:1])

    def _cost_grid(self) -> CostGrid:
        know = self.know
        hard = set().union(*know.keepouts.values()) if know.keepouts else set()
        terrain_key, fields = self.terrain.planning()
        key = (len(know.blocked), hash(tuple(sorted(hard))), terrain_key)
        if self._grid is None or self._grid_key != key:
            mask = np.zeros(know.scn.grid_shape, dtype=bool)
            mask.flat[np.fromiter(know.blocked | hard, dtype=np.int64)] = True
            self._grid = self._grids.grid(*fields, mask, know.scn.cell_m, self.params.beta)
            self._grid_key = key
        return self._grid

    def _scout(self, version: int, target: str, cell: int) -> Proposal | None:
        """A DIAGNOSE proposal inserting a scout node at the last known cell on the way to `target`: the robot that
        goes there senses the unknown ground ahead, so the next plan reaches further."""
        know = self.know
        parent = know.parents.get(target)
        if parent is None or target in know.scouting.values() or target.startswith("scout."):
            return None
        sid = f"scout.{target}.{cell}"
        if sid in know.attrs:
            return None
        cm = know.scn.cell_m
        x, y = (cell % know.width + 0.5) * cm, (cell // know.width + 0.5) * cm
        spec = NodeSpec(id=sid, parent=parent, tree=target.split(".")[0], executable=True,
                        contract=Contract(summary=f"diagnostic scout towards {target}"),
                        attrs=Attributes(x=x, y=y, caps=(), work=1.0, energy=0.0))
        return Proposal(id=f"scout-{sid}", kind=ProposalKind.DIAGNOSE, source=self.id, version=version,
                        scope=(parent, sid), delta_f=ForestDelta(insert=(spec,)), cost=0.0,
                        rationale=f"sense the unknown ground between {self.id} and {target}")

    def _partner(self, missing: set[str], attrs: Attributes, cands: tuple[str, ...]) -> str | None:
        best: tuple[float, str] | None = None
        for rid, o in sorted(self.know.others.items()):
            if rid == self.id or o.lost or o.broken or o.busy or (cands and rid not in cands):
                continue
            if not missing <= set(self.specs[rid].caps):
                continue
            d = math.hypot(o.x - attrs.x, o.y - attrs.y)
            if best is None or d < best[0]:
                best = (d, rid)
        return None if best is None else best[1]

    def _proposal(self, epoch: int, tick: int, version: int, nid: str, attrs: Attributes,
                  coalition: tuple[str, ...], pose: tuple[float, float], energy: float) -> Proposal | None:
        know = self.know
        width = know.width
        grid = self._cost_grid()
        goal = know.cell(attrs.x, attrs.y)
        gcell = (goal % width, goal // width)
        claims = []
        for rid in coalition:
            spec = self.specs[rid]
            x, y = pose if rid == self.id else (know.others[rid].x, know.others[rid].y)
            start = know.cell(x, y)
            try:
                plan = grid.plan((start % width, start // width), gcell, spec.eta_e, spec.eta_t)
            except NoPath:
                return None
            ticks = to_ticks(plan.time_s, self.params.tick_s)
            path = tuple(cell_index(width, c) for c in plan.cells)
            unknown = next((i for i, c in enumerate(path) if not know.known(c)), None)
            if unknown is not None:
                # nobody knows whether that ground is passable: propose scouting up to it instead (own path only)
                return self._scout(version, nid, path[unknown - 1]) if rid == self.id and unknown > 1 else None
            claims.append(TravelClaim(robot=rid, path=path, energy=plan.energy, ticks=ticks,
                                      exec_energy=exec_energy(spec.eta_e, attrs.energy)))
        mine = next(c for c in claims if c.robot == self.id)
        if mine.energy + mine.exec_energy + self.spec.reserve > energy:
            return None  # a rational bidder does not offer work it cannot afford
        q = quote(tick, know.anchors.get(nid), attrs.work, [self.specs[r].power for r in coalition], claims,
                  self.params)
        return assignment(pid=f"{self.id}-e{epoch}-{nid}" + ("" if len(coalition) == 1 else "+" + "+".join(coalition)),
                          source=self.id, version=version, node=nid, coalition=coalition, claims=tuple(claims),
                          start=q.start, end=q.end, resources=attrs.resources, cost=q.cost)
