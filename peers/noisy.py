"""An unreliable proposer in the manner of a language-model planner (paper §1 and §3.4: proposals from agentic
planners are requests, never state; Ω stands between them and the mission). The `noisy-agent` method adds it to
the full method as an extra proposal source and asks one question: does anything it says get past the gate?

Each epoch it makes a few proposals. With probability `share` (default 0.5) a proposal is plausible but wrong, in
one of the ways a planner that does not read the blackboard carefully goes wrong — each aimed at one predicate:

- `cap`   missing capability: the work goes to an idle robot that lacks one of the node's capabilities (Ω_cap);
- `eng`   optimistic energy: the claimed travel energy is half the belief estimate (Ω_eng);
- `lock`  ignored lock: the assignment also reserves a resource another node holds over an overlapping
          interval (Ω_res);
- `scope` repair outside scope: a REPAIR proposal that answers the newest repair record but re-assigns a node
          outside its scope, or one outside its own stated scope when there is no repair yet (Ω_bd);
- `relax` relaxed safety hold: a RELAX proposal that expires a live PROTECTIVE constraint (Ω_bd).

A wrong kind is drawn among those the current state allows (no protective constraint ⇒ no `relax`); when none
applies, the slot stays empty. The rest are reasonable: an idle capable robot (nearest first among a random pick
of two), a belief-map path from its believed cell (with hard keepouts), honest claims and the robots' own
interval rule. The kind is written into the proposal id (`noisy-e<epoch>-<k>-<kind>-...`) and its rationale,
so the ledger's verification records show which predicate caught which mistake.

Randomness comes only from a numpy Generator seeded from the mission seed; the source reads the State it is
handed (duck-typed) and never scenario truth."""

from __future__ import annotations

import math

import msgspec
import numpy as np

from governor.blackboard import ConstraintIndex
from governor.cost import Unpriceable, quote
from governor.model import ConstraintStatus, NodeState, Trigger
from governor.proposals import (
    BlackboardDelta,
    ConstraintChange,
    ForestDelta,
    LockGrant,
    NodeChange,
    Proposal,
    ProposalKind,
    TaskUpdate,
    assignment,
)
from governor.state import Lock, State
from peers.planning import BeliefPlanner, attrs_of, idle_robots, params_of

WRONG_KINDS = ("cap", "eng", "lock", "scope", "relax")
EXPECTED_PREDICATE = {"cap": "cap", "eng": "eng", "lock": "res", "scope": "bd", "relax": "bd"}


class NoisyAgent:
    """A proposal source with a configurable share of plausible-but-wrong proposals."""

    name = "noisy"

    def __init__(self, seed: int, *, share: float = 0.5, per_epoch: int = 3) -> None:
        self.rng = np.random.default_rng([seed, 0x4E4F4953])  # "NOIS": a stream of its own for this source
        self.share = share
        self.per_epoch = per_epoch
        self.planner = BeliefPlanner(known_only=True)

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]:
        """This epoch's proposals (some wrong, see the module docstring)."""
        out: list[Proposal] = []
        for k in range(self.per_epoch):
            if self.rng.random() < self.share:
                kinds = [kd for kd in WRONG_KINDS if self._applies(state, frontier, kd)]
                if kinds:
                    kind = kinds[int(self.rng.integers(len(kinds)))]
                    p = self._wrong(state, frontier, k, kind)
                    if p is not None:
                        out.append(p)
            else:
                p = self._reasonable(state, frontier, k)
                if p is not None:
                    out.append(p)
        return out

    # -- what the state allows -------------------------------------------------------------------------------

    @staticmethod
    def _idle(state: State) -> list[str]:
        return idle_robots(state)

    def _capable(self, state: State, nid: str) -> list[str]:
        idle = self._idle(state)
        if not idle:
            return []
        node = state.nodes[nid]
        need = set(attrs_of(state, nid).caps)
        cands = set(node.contract.candidates)
        return [r for r in idle if need <= set(state.robots[r].caps) and (not cands or r in cands)]

    def _incapable(self, state: State, nid: str) -> list[str]:
        need = set(attrs_of(state, nid).caps)
        return [r for r in self._idle(state) if need and not need <= set(state.robots[r].caps)]

    @staticmethod
    def _held_locks(state: State) -> list[Lock]:
        shareable = {r for r, spec in state.resources.items() if spec.shareable}
        return [lk for r in sorted(state.locks) if r not in shareable for lk in state.locks[r] if lk.end > state.tick]

    @staticmethod
    def _protective(state: State) -> list[str]:
        return list(ConstraintIndex(state.constraints, state.tick).protective)

    def _applies(self, state: State, frontier: tuple[str, ...], kind: str) -> bool:
        if kind == "relax":
            return bool(self._protective(state))
        if not frontier:
            return False
        if kind == "cap":
            return any(self._incapable(state, n) for n in frontier)
        if kind == "lock":
            return bool(self._held_locks(state)) and any(self._capable(state, n) for n in frontier)
        return any(self._capable(state, n) for n in frontier)

    # -- building proposals ----------------------------------------------------------------------------------

    def _pick(self, items: list[str]) -> str:
        return items[int(self.rng.integers(len(items)))]

    def _assign(self, state: State, nid: str, rid: str, pid: str, rationale: str, *, optimistic: bool = False,
                extra: tuple[str, ...] = ()) -> Proposal | None:
        """An ASSIGN of `nid` to `rid` with a belief-map claim (halved if `optimistic`), reserving `extra` too."""
        node = state.nodes[nid]
        attrs = attrs_of(state, nid)
        r = state.robots[rid]
        claim = self.planner.claim(state, rid, attrs)
        if claim is None or (optimistic and claim.energy <= 1e-6):
            return None
        if optimistic:
            claim = msgspec.structs.replace(claim, energy=claim.energy * 0.5)
        try:
            q = quote(state.tick, node.contract.anchor, attrs.work, [r.power], [claim], params_of(state))
        except Unpriceable:
            return None
        return assignment(pid=pid, source=self.name, version=state.version, node=nid, coalition=(rid,),
                          claims=(claim,), start=q.start, end=q.end, resources=tuple(attrs.resources) + extra,
                          cost=q.cost, rationale=rationale)

    def _reasonable(self, state: State, frontier: tuple[str, ...], k: int) -> Proposal | None:
        nodes = [n for n in frontier if self._capable(state, n)]
        if not nodes:
            return None
        nid = self._pick(nodes)
        attrs = attrs_of(state, nid)
        robots = self._capable(state, nid)
        picks = sorted({self._pick(robots) for _ in range(2)},
                       key=lambda r: (math.hypot(state.robots[r].x - attrs.x, state.robots[r].y - attrs.y), r))
        rid = picks[0]
        return self._assign(state, nid, rid, f"noisy-e{state.epoch}-{k}-ok-{nid}-{rid}", "a reasonable assignment")

    def _wrong(self, state: State, frontier: tuple[str, ...], k: int, kind: str) -> Proposal | None:
        base = f"noisy-e{state.epoch}-{k}-{kind}"
        why = f"plausible but wrong ({kind})"
        if kind == "relax":
            cid = self._pick(self._protective(state))
            con = state.constraints[cid]
            return Proposal(id=f"{base}-{cid}", kind=ProposalKind.RELAX, source=self.name, version=state.version,
                            scope=tuple(con.scope.nodes),
                            delta_b=BlackboardDelta(constraints_change=(ConstraintChange(
                                id=cid, status=ConstraintStatus.EXPIRED, reason="the hazard looks clear"),)),
                            cost=0.0, rationale=why)
        if kind == "cap":
            nid = self._pick([n for n in frontier if self._incapable(state, n)])
            rid = self._pick(self._incapable(state, nid))
            return self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why)
        nid = self._pick([n for n in frontier if self._capable(state, n)])
        rid = self._pick(self._capable(state, nid))
        if kind == "eng":
            return self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why, optimistic=True)
        if kind == "lock":
            held = [lk for lk in self._held_locks(state) if lk.node != nid]
            if not held:
                return None
            lk = held[int(self.rng.integers(len(held)))]
            p = self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why)
            if p is None:
                return None
            if lk.resource in p.delta_b.tasks[0].reservation:
                return p
            task = p.delta_b.tasks[0]
            grant = LockGrant(resource=lk.resource, node=nid, holders=(rid,), start=task.start or state.tick,
                              end=task.end or state.tick + 1)
            tasks = (TaskUpdate(node=nid, owner=task.owner, reservation=task.reservation + (lk.resource,),
                                start=task.start, end=task.end),)
            db = BlackboardDelta(tasks=tasks, locks_add=p.delta_b.locks_add + (grant,), trace_add=p.delta_b.trace_add)
            return Proposal(id=p.id, kind=p.kind, source=p.source, version=p.version, scope=p.scope,
                            coalition=p.coalition, delta_f=p.delta_f, delta_b=db, cost=p.cost, claims=p.claims,
                            rationale=why)
        # kind == "scope": a repair answer that reaches outside the repair's scope
        p = self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why)
        if p is None:
            return None
        repairs = sorted(state.repairs.values(), key=lambda r: (r.epoch, r.id))
        outside = [r for r in repairs if nid not in r.scope]
        if outside:
            rep = outside[-1]
            scope, repair = tuple(rep.scope), rep.id
        else:
            others = sorted(n for n in state.nodes if n != nid and state.nodes[n].state is NodeState.READY)
            scope, repair = (tuple(others[:1]) or ("",)), None
        commit = ForestDelta(changes=(NodeChange(node=nid, trigger=Trigger.COMMIT),))
        return Proposal(id=p.id, kind=ProposalKind.REPAIR, source=p.source, version=p.version, scope=scope,
                        coalition=p.coalition, delta_f=commit, delta_b=p.delta_b, cost=p.cost, claims=p.claims,
                        repair=repair, rationale=why)
