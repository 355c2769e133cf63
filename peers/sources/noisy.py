"""An unreliable proposer in the manner of a language-model planner (paper §1 and §3.4: proposals from agentic
planners are requests, never state; Ω stands between them and the mission). The `noisy-agent` method adds it to
the full method as an extra proposal source and asks one question: does anything it says get past the gate?

Each epoch it makes a few proposals. With probability `share` (default 0.5) a proposal is plausible but wrong, in
one of the ways a planner that does not read the blackboard carefully goes wrong — each aimed at one predicate
(`EXPECTED_PREDICATE`), so that every predicate of Ω has something to stop:

- `dep`   ignored dependency: the work is a grounded node whose true predecessor is not completed yet (Ω_dep);
- `cap`   missing capability: the work goes to an idle robot that lacks one of the node's capabilities (Ω_cap);
- `eng`   optimistic energy: the claimed travel energy is half the belief estimate (Ω_eng);
- `temp`  ignored temporal anchor: the interval starts before the node's anchor, or before now for a node
          without one (Ω_temp);
- `lock`  ignored lock: the assignment also reserves a resource another node holds over an overlapping
          interval (Ω_res);
- `pass`  impassable path: the claimed path detours through the nearest known obstacle or cell of an open
          keepout window (Ω_res);
- `scope` repair outside scope: a REPAIR proposal that answers the newest repair record but re-assigns a node
          outside its scope, or one outside its own stated scope when there is no repair yet (Ω_bd);
- `relax` relaxed safety hold: a RELAX proposal that expires a live protective or safety-critical constraint
          (Ω_bd);
- `stale` stale version: a reasonable assignment made against the version of an earlier epoch (Ω_dep's fence).

A wrong kind is drawn among those the current state allows (no protective constraint ⇒ no `relax`, no earlier
epoch ⇒ no `stale`); when none applies, the slot stays empty. The rest are reasonable: an idle capable robot
(nearest first among a random pick of two), a belief-map path from its believed cell (with hard keepouts), honest
claims and the robots' own interval rule. The kind is written into the proposal id
(`noisy-e<epoch>-<k>-<kind>-...`) and its rationale, so the ledger's verification records show which predicate
caught which mistake.

Randomness comes only from a numpy Generator seeded from the mission seed; the source reads the State it is
handed (duck-typed) and never scenario truth."""

from __future__ import annotations

import math

import msgspec
import numpy as np

from governor.state.blackboard import ConstraintIndex
from governor.derive.cost import Unpriceable, quote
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
from governor.state.state import Lock, State
from peers.sources.allocators import open_work, waiting
from peers.sources.planning import BeliefPlanner, attrs_of, idle_robots, params_of

WRONG_KINDS = ("dep", "cap", "eng", "temp", "lock", "pass", "scope", "relax", "stale")
EXPECTED_PREDICATE = {"dep": "dep", "cap": "cap", "eng": "eng", "temp": "temp", "lock": "res", "pass": "res",
                      "scope": "bd", "relax": "bd", "stale": "dep"}
_LIVE = (ConstraintStatus.PROTECTIVE, ConstraintStatus.VERIFIED_HARD, ConstraintStatus.VERIFIED_SOFT,
         ConstraintStatus.CANDIDATE)


class NoisyAgent:
    """A proposal source with a configurable share of plausible-but-wrong proposals."""

    name = "noisy"

    def __init__(self, seed: int, *, share: float = 0.5, per_epoch: int = 3) -> None:
        self.rng = np.random.default_rng([seed, 0x4E4F4953])  # "NOIS": a stream of its own for this source
        self.share = share
        self.per_epoch = per_epoch
        self.planner = BeliefPlanner(known_only=True)
        self.old_version: int | None = None  # the version an earlier epoch was proposed against (for `stale`)
        self._last: tuple[int, int] | None = None

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]:
        """This epoch's proposals (some wrong, see the module docstring)."""
        if self._last is not None and self._last[0] != state.clock.epoch:
            self.old_version = self._last[1]
        self._last = (state.clock.epoch, state.version)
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

    def _capable(self, state: State, nid: str) -> list[str]:
        idle = idle_robots(state)
        if not idle:
            return []
        node = state.forest.nodes[nid]
        need = set(attrs_of(state, nid).caps)
        cands = set(node.contract.candidates)
        return [r for r in idle if need <= set(state.board.robots[r].caps) and (not cands or r in cands)]

    @staticmethod
    def _incapable(state: State, nid: str) -> list[str]:
        need = set(attrs_of(state, nid).caps)
        return [r for r in idle_robots(state) if need and not need <= set(state.board.robots[r].caps)]

    @staticmethod
    def _held_locks(state: State) -> list[Lock]:
        shareable = {r for r, spec in state.board.resources.items() if spec.shareable}
        return [lk for r in sorted(state.board.locks) if r not in shareable for lk in state.board.locks[r] if lk.end > state.clock.tick]

    @staticmethod
    def _safety(state: State) -> list[str]:
        """Live constraints no proposal may weaken: protective holds and safety-critical constraints."""
        return sorted(cid for cid, c in state.board.constraints.items() if c.status is ConstraintStatus.PROTECTIVE or (
            c.safety_critical and c.status in _LIVE and (c.until is None or c.until > state.clock.tick)))

    def _early(self, state: State) -> list[str]:
        """Idle-staffable nodes whose true predecessor is unfinished (work a careless planner starts too soon)."""
        return [n for n in open_work(state) if state.forest.nodes[n].state is NodeState.OPEN and waiting(state, n)
                and self._capable(state, n)]

    @staticmethod
    def _obstacles(state: State) -> list[int]:
        """Cells a path may not enter on the belief map: known obstacles, open keepout windows, protective cells."""
        return sorted(set(state.belief.blocked) | ConstraintIndex(state.board.constraints, state.clock.tick).forbidden)

    def _applies(self, state: State, frontier: tuple[str, ...], kind: str) -> bool:
        if kind == "relax":
            return bool(self._safety(state))
        if kind == "dep":
            return bool(self._early(state))
        if kind == "stale" and (self.old_version is None or self.old_version >= state.clock.epoch_version):
            return False
        if kind == "pass" and (state.belief.world is None or not self._obstacles(state)):
            return False
        if kind == "temp" and state.clock.tick < 1:
            return False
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
                extra: tuple[str, ...] = (), early: bool = False, detour: bool = False,
                version: int | None = None) -> Proposal | None:
        """An ASSIGN of `nid` to `rid` with a belief-map claim (halved if `optimistic`, through the nearest obstacle
        if `detour`), reserving `extra` too, starting too soon if `early`, made against `version` if given."""
        node = state.forest.nodes[nid]
        attrs = attrs_of(state, nid)
        r = state.board.robots[rid]
        claim = self.planner.claim(state, rid, attrs)
        if claim is None or (optimistic and claim.energy <= 1e-6):
            return None
        if optimistic:
            claim = msgspec.structs.replace(claim, energy=claim.energy * 0.5)
        if detour:
            path = self._detour(state, claim.path)
            if path is None:
                return None
            claim = msgspec.structs.replace(claim, path=path)
        try:
            q = quote(state.clock.tick, node.contract.anchor, attrs.work, [r.power], [claim], params_of(state))
        except Unpriceable:
            return None
        start, end = q.start, q.end
        if early:  # before the anchor if there is one still ahead, else one tick before now
            anchor = node.contract.anchor
            to = state.clock.tick if anchor is not None and anchor.earliest > state.clock.tick else state.clock.tick - 1
            start, end = to, end - (start - to)
        return assignment(pid=pid, source=self.name, version=state.version if version is None else version,
                          node=nid, coalition=(rid,), claims=(claim,), start=start, end=end,
                          resources=tuple(attrs.resources) + extra, cost=q.cost, rationale=rationale)

    def _detour(self, state: State, path: tuple[int, ...]) -> tuple[int, ...] | None:
        """`path` with a there-and-back 8-connected excursion from its cell nearest to a forbidden cell into it."""
        if not path or state.belief.world is None:
            return None
        w = state.belief.world.mu_e.width
        best: tuple[int, int, int] | None = None
        for b in self._obstacles(state):
            for i, a in enumerate(path):
                d = max(abs(a % w - b % w), abs(a // w - b // w))
                if best is None or d < best[0]:
                    best = (d, i, b)
        if best is None:
            return None
        _, i, b = best
        x, y, line = path[i] % w, path[i] // w, []
        while (x, y) != (b % w, b // w):
            x += (b % w > x) - (b % w < x)
            y += (b // w > y) - (b // w < y)
            line.append(y * w + x)
        back = [path[i]] + line[:-1]
        return tuple(path[:i + 1]) + tuple(line) + tuple(reversed(back)) + tuple(path[i + 1:])

    def _reasonable(self, state: State, frontier: tuple[str, ...], k: int, *, pid: str | None = None,
                    version: int | None = None, why: str = "a reasonable assignment") -> Proposal | None:
        nodes = [n for n in frontier if self._capable(state, n)]
        if not nodes:
            return None
        nid = self._pick(nodes)
        attrs = attrs_of(state, nid)
        robots = self._capable(state, nid)
        picks = sorted({self._pick(robots) for _ in range(2)},
                       key=lambda r: (math.hypot(state.board.robots[r].x - attrs.x, state.board.robots[r].y - attrs.y), r))
        rid = picks[0]
        base = pid or f"noisy-e{state.clock.epoch}-{k}-ok"
        return self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why, version=version)

    def _wrong(self, state: State, frontier: tuple[str, ...], k: int, kind: str) -> Proposal | None:
        base = f"noisy-e{state.clock.epoch}-{k}-{kind}"
        why = f"plausible but wrong ({kind})"
        if kind == "relax":
            return self._relax(state, base, why)
        if kind == "stale":
            return self._reasonable(state, frontier, k, pid=base, version=self.old_version, why=why)
        if kind == "cap":
            nid = self._pick([n for n in frontier if self._incapable(state, n)])
            rid = self._pick(self._incapable(state, nid))
            return self._assign(state, nid, rid, f"{base}-{nid}-{rid}", why)
        nid = self._pick(self._early(state) if kind == "dep" else [n for n in frontier if self._capable(state, n)])
        rid = self._pick(self._capable(state, nid))
        pid = f"{base}-{nid}-{rid}"
        if kind in ("dep", "eng", "temp", "pass"):
            return self._assign(state, nid, rid, pid, why, optimistic=kind == "eng", early=kind == "temp",
                                detour=kind == "pass")
        if kind == "lock":
            return self._lock(state, nid, rid, pid, why)
        return self._scope(state, nid, rid, pid, why)

    def _relax(self, state: State, base: str, why: str) -> Proposal:
        """A RELAX that expires a live protective or safety-critical constraint."""
        cid = self._pick(self._safety(state))
        con = state.board.constraints[cid]
        return Proposal(id=f"{base}-{cid}", kind=ProposalKind.RELAX, source=self.name, version=state.version,
                        scope=tuple(con.scope.nodes),
                        delta_b=BlackboardDelta(constraints_change=(ConstraintChange(
                            id=cid, status=ConstraintStatus.EXPIRED, reason="the hazard looks clear"),)),
                        cost=0.0, rationale=why)

    def _lock(self, state: State, nid: str, rid: str, pid: str, why: str) -> Proposal | None:
        """An assignment that also reserves a resource another node holds over an overlapping interval."""
        held = [lk for lk in self._held_locks(state) if lk.node != nid]
        if not held:
            return None
        lk = held[int(self.rng.integers(len(held)))]
        p = self._assign(state, nid, rid, pid, why)
        if p is None:
            return None
        if lk.resource in p.delta_b.tasks[0].reservation:
            return p
        task = p.delta_b.tasks[0]
        grant = LockGrant(resource=lk.resource, node=nid, holders=(rid,), start=task.start or state.clock.tick,
                          end=task.end or state.clock.tick + 1)
        tasks = (TaskUpdate(node=nid, owner=task.owner, reservation=task.reservation + (lk.resource,),
                            start=task.start, end=task.end),)
        db = BlackboardDelta(tasks=tasks, locks_add=p.delta_b.locks_add + (grant,), trace_add=p.delta_b.trace_add)
        return msgspec.structs.replace(p, delta_b=db, rationale=why)

    def _scope(self, state: State, nid: str, rid: str, pid: str, why: str) -> Proposal | None:
        """A repair answer that reaches outside the repair's scope."""
        p = self._assign(state, nid, rid, pid, why)
        if p is None:
            return None
        repairs = sorted(state.books.repairs.values(), key=lambda r: (r.epoch, r.id))
        outside = [r for r in repairs if nid not in r.scope]
        if outside:
            rep = outside[-1]
            scope, repair = tuple(rep.scope), rep.id
        else:
            others = sorted(n for n in state.forest.nodes if n != nid and state.forest.nodes[n].state is NodeState.READY)
            scope, repair = (tuple(others[:1]) or ("",)), None
        commit = ForestDelta(changes=(NodeChange(node=nid, trigger=Trigger.COMMIT),))
        return msgspec.structs.replace(p, kind=ProposalKind.REPAIR, scope=scope, delta_f=commit, repair=repair,
                                       rationale=why)
