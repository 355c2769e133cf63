"""Baseline allocators of the evaluation (paper §4.1 and Table "Baseline capability protocol"), as proposal sources
the composition root hands to the decision cycle. Each one proposes ASSIGN commitments for the executable work the
forest exposes; the shared coarse baseline gate (governor.gates.coarse) then filters them. Robots do not bid for these
methods: the allocator is the planner.

What all four share, so that only the allocation rule differs between them:
- They plan on the governor's BELIEF map (prior μ + βσ and the known-blocked cells `state.belief.blocked`), never on
  scenario truth (docs/design.md rule 8), with sim2d's CostGrid — the same travel model the robots bid with.
- They compute their own candidates from what they are given (docs/design.md rule 14): the forest's structure, each node's
  grounding and the completion states the shared feedback stream produces. They never read the governed frontier
  (the cycle hands it to every source; they ignore it), the resource locks, the constraints or the ECT.
- "Temp. ledger: N": they keep no scene-temporary constraints. Verified keepouts are not part of their cost map,
  and protective holds do not hide work from them.
  The declared contract (capabilities, candidate robots, an anchor's earliest start) is mission specification
  that every method receives, so they respect it; they do not reason about deadlines.
- A robot is available when it is not lost or broken and its committed trace is empty; a team is one robot that
  covers the node's capabilities (and is a declared candidate, if the node names candidates), or, when no single
  robot does, a pair that does. The claim, the cost B(C, v) = Σ E_trav + γ τ_v^C and the interval
  [start, start + max Δt_trav + τ_v^C + 1) are quoted by governor.derive.cost, the rule the robots bid with.
- No energy, lock or passability reasoning of their own beyond the map: that is the shared gate's job.

The rules, each from its paper's description:
- `DartDag` (DART-LLM, Wang et al. 2024, "Dependency-Aware Multi-Robot Task Decomposition and Execution using
  Large Language Models"): the task DAG is executed in dependency order — the ready nodes are walked in
  topological order (DAG depth, ties by id) and each is dispatched to the first available capable robot(s) by id.
- `LipLp` (LiP-LLM, Obata et al. 2024, "Integrating Linear Programming and Dependency Graph with Large Language
  Models for Multi-Robot Task Planning"): the dependency graph gives the executable set; allocation is a linear
  program over ready nodes × available teams minimising the total travel cost B, each robot ≤ 1 task and each task
  ≤ 1 team, with as many tasks allocated as the team can take (a lexicographic weight puts cardinality first). The
  0/1 program is solved exactly with scipy's `milp`.
- `Greedy`: repeatedly the globally cheapest (node, team) pair by B among ready nodes × available teams.
- `RandomAllocator`: a numpy Generator seeded from the mission seed visits the ready nodes in random order and
  gives each a uniformly random available capable team.
Candidates. DART-DAG and LiP-LP ("Dep: Y") take the executable set of the dependency DAG: unfinished grounded
executable work whose predecessors, and its ancestors' predecessors, are all completed (`dag_ready`). Greedy and
Random ("Dep: N") take all unfinished grounded executable work (`open_work`), predecessors or not; their gate has no
dependency check (governor.gates.coarse.coarse_gate_no_dep), so only the forest itself (a node still waiting on its
predecessors cannot be committed) stands between them and out-of-order work. All four skip the work that is
already under way (committed or running): a dispatcher knows what it dispatched."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from governor.derive.cost import quote
from governor.model import NodeState
from governor.proposals import Proposal, TravelClaim, assignment
from governor.state.state import State
from peers.sources.planning import BlockedOnlyPlanner, attrs_of, idle_robots, params_of

_ACTIVE = (NodeState.COMMITTED, NodeState.RUNNING)
_UNPOWERED_TICKS = 10**9  # a team without power is quoted this many work ticks and B = +∞ (`priced` drops it)

Team = tuple[str, ...]
ClaimMemo = dict[tuple[str, str], TravelClaim | None]


class Priced(NamedTuple):
    """A (node, team) pair with its claims and quote, before it is made a proposal."""

    pid: str
    node: str
    team: Team
    claims: tuple[TravelClaim, ...]
    start: int
    end: int
    cost: float


_FINISHED = (NodeState.COMPLETED, NodeState.ABANDONED)


def waiting(state: State, nid: str) -> bool:
    """Some precedence predecessor of `nid` or of one of its ancestors is not completed (the dependency DAG as
    given: node predecessors, a composite's predecessors gating its subtree)."""
    nodes = state.forest.nodes
    cur: str | None = nid
    while cur is not None:
        node = nodes[cur]
        if any(nodes[p].state is not NodeState.COMPLETED for p in node.preds if p in nodes):
            return True
        cur = node.parent
    return False


def open_work(state: State) -> list[str]:
    """Every unfinished, grounded executable node the allocator has not already got under way, by id: the
    candidate set of a method without dependency awareness (Dep: N)."""
    return sorted(nid for nid, node in state.forest.nodes.items()
                  if node.executable and node.attrs is not None and node.state not in _FINISHED + _ACTIVE)


def dag_ready(state: State) -> list[str]:
    """The executable set of the dependency DAG: the unfinished work whose predecessors (and its ancestors'
    predecessors) are all completed, by id."""
    return [nid for nid in open_work(state) if not waiting(state, nid)]


def available(state: State) -> list[str]:
    """Robots that are not lost or broken and have no committed work, by id."""
    return idle_robots(state)


def teams(state: State, nid: str, robots: Sequence[str]) -> list[Team]:
    """Capable teams for `nid` among `robots`, in id order: single robots, or pairs when no single robot covers."""
    node = state.forest.nodes[nid]
    attrs = attrs_of(state, nid)
    need = set(attrs.caps)
    cands = set(node.contract.candidates)
    pool = [r for r in robots if not cands or r in cands]
    caps = {r: set(state.board.robots[r].caps) for r in pool}
    team_size = max(1, attrs.team)
    if team_size == 1:
        singles = [(r,) for r in pool if need <= caps[r]]
        if singles:
            return singles
    pairs = [(a, b) for i, a in enumerate(pool) for b in pool[i + 1:] if need <= caps[a] | caps[b]]
    return pairs if team_size <= 2 else []


def dag_depth(state: State) -> dict[str, int]:
    """Topological level of every node: one more than its deepest predecessor; a node inherits its parent's level
    (a composite's predecessors gate its subtree)."""
    depth: dict[str, int] = {}

    def of(nid: str) -> int:
        stack = [nid]
        while stack:
            cur = stack[-1]
            if cur in depth:
                stack.pop()
                continue
            node = state.forest.nodes[cur]
            deps = [p for p in node.preds if p not in depth] + (
                [node.parent] if node.parent is not None and node.parent not in depth else [])
            if deps:
                stack.extend(deps)
                continue
            lvl = max((depth[p] + 1 for p in node.preds), default=0)
            if node.parent is not None:
                lvl = max(lvl, depth[node.parent])
            depth[cur] = lvl
            stack.pop()
        return depth[nid]

    for nid in sorted(state.forest.nodes):
        of(nid)
    return depth


class _Allocator:
    """Shared machinery: belief-map claims, the cost B(C, v) and the ASSIGN proposal."""

    name = "allocator"

    def __init__(self) -> None:
        self.planner = BlockedOnlyPlanner()

    dependency_aware = True  # the DAG methods; Greedy and Random are not (Dep: N)

    def candidates(self, state: State) -> list[str]:
        """The nodes this allocator considers, from the forest's structure and the feedback-derived completion
        states alone (never the governed frontier, locks, holds or ECT)."""
        return dag_ready(state) if self.dependency_aware else open_work(state)

    def propose(self, state: State, frontier: tuple[str, ...] = ()) -> list[Proposal]:
        """This epoch's allocation; `frontier` (the governed frontier the cycle offers) is deliberately unused."""
        del frontier
        nodes = self.candidates(state)
        robots = available(state)
        if not nodes or not robots:
            return []
        return self.allocate(state, nodes, robots)

    def allocate(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        raise NotImplementedError

    def bid(self, state: State, nid: str, team: Team, memo: ClaimMemo | None = None) -> Proposal | None:
        """The ASSIGN proposal of `team` for `nid` with belief-map claims, or None if a member has no path."""
        priced = self.quoted(state, nid, team, {} if memo is None else memo)
        return None if priced is None else self.proposal(state, priced)

    def quoted(self, state: State, nid: str, team: Team, memo: ClaimMemo) -> Priced | None:
        """`team`'s claims and quote for `nid`, or None if a member has no path. `memo` keeps each robot's claim
        for a node within one epoch's allocation (a pair shares its members' single claims)."""
        node = state.forest.nodes[nid]
        attrs = attrs_of(state, nid)
        claims: list[TravelClaim] = []
        for rid in team:
            if (rid, nid) not in memo:
                memo[(rid, nid)] = self.planner.claim(state, rid, attrs)
            c = memo[(rid, nid)]
            if c is None:
                return None
            claims.append(c)
        q = quote(state.clock.tick, node.contract.anchor, attrs.work, [state.board.robots[r].power for r in team], claims,
                  params_of(state), unpowered_ticks=_UNPOWERED_TICKS)
        return Priced(pid=f"{self.name}-e{state.clock.epoch}-{nid}-{'+'.join(team)}", node=nid, team=team,
                      claims=tuple(claims), start=q.start, end=q.end, cost=q.cost)

    def proposal(self, state: State, p: Priced) -> Proposal:
        """The ASSIGN proposal of a priced pair."""
        return assignment(pid=p.pid, source=self.name, version=state.version, node=p.node, coalition=p.team,
                          claims=p.claims, start=p.start, end=p.end, resources=attrs_of(state, p.node).resources,
                          cost=p.cost, rationale=f"{self.name} allocation")

    def pairs(self, state: State, nodes: list[str], robots: list[str]) -> list[Priced]:
        """Every (node, capable team) pair among `nodes` × `robots` that has a path and a finite cost."""
        memo: ClaimMemo = {}
        out: list[Priced] = []
        for nid in nodes:
            for team in teams(state, nid, robots):
                p = self.quoted(state, nid, team, memo)
                if p is not None and math.isfinite(p.cost):
                    out.append(p)
        return out

    def priced(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        """Every (node, capable team) proposal among `nodes` × `robots` that has a path."""
        return [self.proposal(state, p) for p in self.pairs(state, nodes, robots)]


class DartDag(_Allocator):
    """DART-LLM: dependency-ordered dispatch to the first available capable robot(s)."""

    name = "dart-dag"

    def allocate(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        depth = dag_depth(state)
        free = list(robots)
        out: list[Proposal] = []
        for nid in sorted(nodes, key=lambda n: (depth[n], n)):
            for team in teams(state, nid, free):
                p = self.bid(state, nid, team)
                if p is not None:
                    out.append(p)
                    free = [r for r in free if r not in team]
                    break
            if not free:
                break
        return out


def lp_assign(pairs: Sequence[tuple[str, Team, float]]) -> list[int]:
    """Indices of a 0/1 allocation of (node, team, cost) pairs: each node and each robot used at most once, the
    number of allocated nodes maximal, and among those the total cost minimal (scipy.optimize.milp)."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    if not pairs:
        return []
    nodes = sorted({p[0] for p in pairs})
    robots = sorted({r for p in pairs for r in p[1]})
    n = len(pairs)
    costs = np.array([p[2] for p in pairs], dtype=np.float64)
    big = float(np.abs(costs).sum()) + 1.0
    rows = np.zeros((len(nodes) + len(robots), n))
    for j, (nid, team, _) in enumerate(pairs):
        rows[nodes.index(nid), j] = 1.0
        for r in team:
            rows[len(nodes) + robots.index(r), j] = 1.0
    res = milp(c=costs - big, constraints=LinearConstraint(rows, -np.inf, 1.0), integrality=np.ones(n),
               bounds=Bounds(0.0, 1.0))
    if res.x is None:
        return []
    return [j for j in range(n) if res.x[j] > 0.5]


class LipLp(_Allocator):
    """LiP-LLM: an assignment program over ready nodes × available teams minimising total travel cost B."""

    name = "lip-lp"

    def allocate(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        pairs = self.pairs(state, nodes, robots)
        chosen = lp_assign([(p.node, p.team, p.cost) for p in pairs])
        return [self.proposal(state, pairs[j]) for j in chosen]


class Greedy(_Allocator):
    """Repeatedly the globally cheapest (node, team) pair by B.

    Without dependency awareness the cheapest pair is often a node still waiting on its predecessors, which the
    forest cannot commit; a greedy dispatcher that sent the same robots there epoch after epoch would stall the
    whole mission (measured: safe completion 0 on factory 42–46). Like any dispatcher it remembers what it
    dispatched: a node it dispatched that was not taken up is left out until some node completes (news that may
    have made it possible), and the next-cheapest pairs get their turn. It still never learns the dependency."""

    name = "greedy"
    dependency_aware = False

    def __init__(self) -> None:
        super().__init__()
        self.dispatched: set[str] = set()  # nodes dispatched in the previous epoch
        self.not_taken: set[str] = set()  # dispatched, not taken up, not retried until a node completes
        self.completions = 0

    def allocate(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        done = sum(1 for t in state.forest.nodes.values() if t.state is NodeState.COMPLETED)
        if done != self.completions:
            self.completions, self.not_taken = done, set()
        self.not_taken |= self.dispatched & set(nodes)  # still open work: the forest did not take it up
        self.dispatched = set()
        nodes = [n for n in nodes if n not in self.not_taken]
        used_nodes: set[str] = set()
        used_robots: set[str] = set()
        out: list[Proposal] = []
        for p in sorted(self.pairs(state, nodes, robots), key=lambda p: (p.cost, p.pid)):
            if p.node in used_nodes or not used_robots.isdisjoint(p.team):
                continue
            out.append(self.proposal(state, p))
            used_nodes.add(p.node)
            used_robots.update(p.team)
            self.dispatched.add(p.node)
        return out


class RandomAllocator(_Allocator):
    """Ready nodes in random order, each to a uniformly random available capable team (seeded)."""

    name = "random"
    dependency_aware = False

    def __init__(self, seed: int) -> None:
        super().__init__()
        self.rng = np.random.default_rng([seed, 0x52414E44])  # "RAND": a stream of its own for this source

    def allocate(self, state: State, nodes: list[str], robots: list[str]) -> list[Proposal]:
        free = list(robots)
        out: list[Proposal] = []
        for k in self.rng.permutation(len(nodes)):
            if not free:
                break
            options = teams(state, nodes[int(k)], free)
            if not options:
                continue
            team = options[int(self.rng.integers(len(options)))]
            p = self.bid(state, nodes[int(k)], team)
            if p is not None:
                out.append(p)
                free = [r for r in free if r not in team]
        return out
