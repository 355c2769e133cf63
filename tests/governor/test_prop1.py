"""Proposition 1 (verified commitment invariance): from any state satisfying I, committing a proposal that passes
Ω leaves I satisfied. I is checked here by an independent checker that shares no code with governor.verify: it
reads the committed state only (owners, locks, traces, node states, energies)."""

from __future__ import annotations

import numpy as np
from hypothesis import assume, given, settings
from hypothesis import strategies as st

import synthetic
from governor.events import committed, Committed, FeedbackRecorded, MissionDeclared, NodeTransitioned, Params, RepairScoped
from governor.fold.evolve import evolve, fold, initial_state
from governor.model import (
    Attributes, NodeSpec, NodeState, ResourceSpec, RobotSpec, Trigger, WorldSpec, grid_from_array,
)
from governor.proposals import (
    BlackboardDelta,
    ForestDelta,
    LockRelease,
    NodeChange,
    Proposal,
    ProposalKind,
    TraceRemove,
    TravelClaim,
    assignment,
)
from governor.state.state import State
from governor.verify import verify

ACTIVE = (NodeState.COMMITTED, NodeState.RUNNING)


def violations(s: State, before: State | None = None) -> list[str]:
    """Every way `s` breaks the modeled invariant I (and, given `before`, touches completed work)."""
    out: list[str] = []
    for node in s.forest.nodes.values():
        if node.state not in ACTIVE:
            continue
        task = s.board.tasks.get(node.id)
        owners = task.owner if task else ()
        if not owners or node.attrs is None:
            out.append(f"cap: active {node.id} has no owners or attributes")
            continue
        have: set[str] = set()
        for rid in owners:
            if rid not in s.board.robots:
                out.append(f"cap: {node.id} owned by unknown {rid}")
            else:
                have |= set(s.board.robots[rid].caps)
        if not set(node.attrs.caps) <= have or len(set(owners)) < node.attrs.team:
            out.append(f"cap: owners of {node.id} do not cover it")
        cur = node
        while True:
            for p in cur.preds:
                if s.forest.nodes[p].state is not NodeState.COMPLETED:
                    out.append(f"dep: active {node.id} has unfinished predecessor {p}")
            if cur.parent is None:
                break
            cur = s.forest.nodes[cur.parent]
    for res, held in s.board.locks.items():
        spec = s.board.resources.get(res)
        if spec is not None and spec.shareable:
            continue
        for i, a in enumerate(held):
            for b in held[i + 1 :]:
                if max(a.start, b.start) < min(a.end, b.end):
                    out.append(f"res: {res} locked by {a.node} and {b.node} at once")
    for robot in s.board.robots.values():
        tr = robot.trace
        for i, a in enumerate(tr):
            for b in tr[i + 1 :]:
                if max(a.start, b.start) < min(a.end, b.end):
                    out.append(f"temp: {robot.id} does {a.node} and {b.node} at once")
        pending = sum(e.energy for e in tr)
        if tr and not pending + robot.reserve <= robot.energy + 1e-9:
            out.append(f"eng: {robot.id} owes {pending} + {robot.reserve} of {robot.energy}")
    if before is not None:
        for nid, node in before.forest.nodes.items():
            if node.state is NodeState.COMPLETED:
                if s.forest.nodes.get(nid) != node or s.board.tasks.get(nid) != before.board.tasks.get(nid):
                    out.append(f"bd: completed {nid} changed")
    return out


def commit_event(s: State, p: Proposal) -> Committed:
    return committed(p, epoch=s.clock.epoch, tick=s.clock.tick)


def synthetic_state(seed: int, cut: int) -> State:
    s = evolve(initial_state(), synthetic.declaration(nodes=40, robots=5, seed=seed % 97))
    return fold(s, list(synthetic.drive(s, seed=seed, max_events=cut)))


def random_proposal(s: State, rng: np.random.Generator, k: int) -> Proposal:
    """An assignment of a random node to a random coalition over a random interval with random claims, or
    now and then a random forest trigger."""
    nodes = sorted(s.forest.nodes)
    robots = sorted(s.board.robots)
    ready = [n for n in nodes if s.forest.nodes[n].state is NodeState.READY]
    pick = ready if ready and rng.random() < 0.7 else nodes
    node = pick[int(rng.integers(len(pick)))]
    if rng.random() < 0.25:
        return random_repair(s, rng, k, node)
    attrs = s.forest.nodes[node].attrs
    size = 1 + int(rng.integers(min(3, len(robots))))
    coalition = tuple(str(r) for r in rng.choice(robots, size=size, replace=False))
    capable = [r for r in robots if attrs is not None and set(attrs.caps) <= set(s.board.robots[r].caps)]
    if capable and rng.random() < 0.6:
        coalition = (capable[int(rng.integers(len(capable)))],)
    e_v = attrs.energy if attrs else 1.0
    claims = tuple(
        TravelClaim(robot=r, path=(), energy=float(rng.choice([0.0, 5.0, 900.0])), ticks=0,
                    exec_energy=float(rng.choice([e_v, 0.0])))
        for r in coalition if rng.random() < 0.95
    )
    start = s.clock.tick + int(rng.integers(-3, 25))
    end = start + int(rng.integers(0, 40))
    pool = sorted(s.board.resources)
    resources = attrs.resources if attrs and rng.random() < 0.8 else tuple(
        str(r) for r in rng.choice(pool, size=int(rng.integers(0, 2)), replace=False)
    )
    return assignment(
        pid=f"q{k}", source=coalition[0], version=s.version, node=node, coalition=coalition, claims=claims,
        start=start, end=end, resources=resources,
    )


def random_repair(s: State, rng: np.random.Generator, k: int, node: str) -> Proposal:
    """A random forest trigger, lock release or trace removal, as a repair of an open scope or on its own."""
    trig = list(Trigger)[int(rng.integers(len(Trigger)))]
    open_repairs = sorted(r for r, rec in s.books.repairs.items() if rec.status == "open")
    repair = open_repairs[0] if open_repairs and rng.random() < 0.7 else None
    if repair is not None:
        scope = s.books.repairs[repair].scope
        node = scope[int(rng.integers(len(scope)))]
    robots = sorted(s.board.robots)
    rid = robots[int(rng.integers(len(robots)))]
    task = s.board.tasks.get(node)
    if task is not None and task.owner and rng.random() < 0.7:
        rid = task.owner[0]
    delta_b = BlackboardDelta(
        locks_release=(LockRelease(resource="*", node=node),) if rng.random() < 0.3 else (),
        trace_remove=(TraceRemove(robot=rid, node=node),) if rng.random() < 0.3 else (),
    )
    return Proposal(
        id=f"q{k}", kind=ProposalKind.REPAIR if repair else ProposalKind.DEFER, source="fuzz", version=s.version,
        scope=(node,), delta_f=ForestDelta(changes=(NodeChange(node=node, trigger=trig),)), delta_b=delta_b,
        repair=repair,
    )


# Floors on committed proposals over the fixed seeds below (measured: 34 synthetic, 55 priced, every story > 0):
# a change that makes Ω reject everything fails here instead of passing the property vacuously.
FLOOR_SYNTHETIC = 24
FLOOR_PRICED = 36


def synthetic_story(seed: int, cut: int) -> int:
    """Forty random proposals (and a few repairs) against a synthetic mission; every verified one is committed and
    I is checked after it. Returns how many were committed."""
    s = synthetic_state(seed, cut)
    rng = np.random.default_rng(seed)
    accepted = 0
    for k in range(40):
        if rng.random() < 0.1:  # a disturbance opens a bounded repair over a few nodes
            active = sorted(n for n, v in s.forest.nodes.items() if v.state in ACTIVE)
            picks = [str(n) for n in rng.choice(sorted(s.forest.nodes), size=3)] + active[:2]
            scope = tuple(sorted(set(picks)))
            s = evolve(s, RepairScoped(repair=f"rep{k}", epoch=s.clock.epoch, disturbed=scope[:1], units=scope, scope=scope))
        p = random_proposal(s, rng, k)
        if not verify(p, s).ok:
            continue
        before = s
        s = evolve(s, commit_event(s, p))
        accepted += 1
        assert violations(s, before) == [], (p, violations(s, before))
    return accepted


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), cut=st.integers(0, 250))
def test_verified_commits_preserve_the_invariant_on_synthetic_missions(seed: int, cut: int) -> None:
    assume(not violations(synthetic_state(seed, cut)))
    # an example that committed nothing tested nothing: it does not count (and if examples stopped committing
    # altogether, hypothesis would fail the test as unsatisfiable instead of passing it vacuously)
    assume(synthetic_story(seed, cut) >= 1)


def test_the_synthetic_stories_commit_work() -> None:
    """The property above is only as strong as the commits it checks: over fixed seeds most stories commit."""
    counts = [synthetic_story(seed, cut) for seed, cut in zip(range(12), range(0, 240, 20), strict=True)]
    assert sum(1 for n in counts if n > 0) >= 10 and sum(counts) >= FLOOR_SYNTHETIC, counts


# -- the same story on a belief map, where travel claims are priced --------------------------------------------

W = 12


def grid_mission(rng: np.random.Generator) -> State:
    mu = 1.0 + rng.random((W, W))
    sig = 0.5 * rng.random((W, W))
    world = WorldSpec(
        mu_e=grid_from_array(mu, 1.0), sigma_e=grid_from_array(sig, 1.0),
        mu_t=grid_from_array(mu, 1.0), sigma_t=grid_from_array(sig, 1.0),
        blocked=tuple(int(c) for c in rng.choice(W * W, size=8, replace=False)),
    )
    caps = ("lift", "weld")
    nodes = [NodeSpec(id="T", tree="T", executable=False)]
    for i in range(10):
        cell = int(rng.integers(W * W))
        nodes.append(NodeSpec(
            id=f"v{i}", parent="T", tree="T",
            preds=(f"v{i - 1}",) if i and rng.random() < 0.3 else (),
            attrs=Attributes(x=cell % W + 0.5, y=cell // W + 0.5, caps=(caps[i % 2],), work=float(rng.integers(1, 9)),
                             energy=float(rng.integers(1, 6)), resources=("ws",) if rng.random() < 0.4 else ()),
        ))
    robots = tuple(
        RobotSpec(id=f"r{k}", caps=(caps[k % 2],) if k < 3 else caps, power=1.0 + k % 2, capacity=60.0, reserve=10.0,
                  x=float(rng.integers(W)) + 0.5, y=float(rng.integers(W)) + 0.5)
        for k in range(4)
    )
    decl = MissionDeclared(mission="g", scenario="grid", seed=0, method="ours", params=Params(),
                           nodes=tuple(nodes), robots=robots, resources=(ResourceSpec(id="ws"),), world=world)
    return evolve(initial_state(), decl)


def walk(rng: np.random.Generator, a: int, b: int) -> tuple[int, ...]:
    """A wobbly 8-connected walk from a to b (sometimes off course)."""
    x, y, bx, by = a % W, a // W, b % W, b // W
    cells = [a]
    for _ in range(4 * W):
        if (x, y) == (bx, by):
            break
        dx, dy = (bx > x) - (bx < x), (by > y) - (by < y)
        if rng.random() < 0.2:
            dx, dy = int(rng.integers(-1, 2)), int(rng.integers(-1, 2))
        x, y = min(max(x + dx, 0), W - 1), min(max(y + dy, 0), W - 1)
        if y * W + x != cells[-1]:
            cells.append(y * W + x)
    return tuple(cells)


def priced_story(seed: int) -> int:
    """Forty random assignments with priced travel claims on a belief map; every verified one is committed and I is
    checked after it. Returns how many were committed."""
    from governor.derive.beliefs import cell_of
    from governor.derive.cost import path_cost

    rng = np.random.default_rng(seed)
    s = grid_mission(rng)
    accepted = 0
    for k in range(40):
        active = sorted(n for n, v in s.forest.nodes.items() if v.state in ACTIVE)
        if active and rng.random() < 0.3:
            done = active[int(rng.integers(len(active)))]
            if s.forest.nodes[done].state is NodeState.COMMITTED:
                s = evolve(s, NodeTransitioned(node=done, trigger=Trigger.START, tick=s.clock.tick))
            s = evolve(s, NodeTransitioned(node=done, trigger=Trigger.COMPLETE, tick=s.clock.tick))
        ready = sorted(n for n, v in s.forest.nodes.items() if v.state is NodeState.READY and n.startswith("v"))
        nid = ready[int(rng.integers(len(ready)))] if ready and rng.random() < 0.8 else f"v{int(rng.integers(10))}"
        attrs = s.forest.nodes[nid].attrs
        assert attrs is not None
        capable = sorted(r for r, rec in s.board.robots.items() if set(attrs.caps) <= set(rec.caps))
        members = tuple(str(r) for r in rng.choice(sorted(s.board.robots), size=int(rng.integers(1, 3)), replace=False))
        if rng.random() < 0.6:
            members = (capable[int(rng.integers(len(capable)))],)
        assert attrs is not None and s.belief.world is not None
        goal = cell_of(s.belief.world, attrs.x, attrs.y)
        claims = []
        for rid in members:
            r = s.board.robots[rid]
            here = cell_of(s.belief.world, r.x, r.y)
            if r.trace:
                last = s.forest.nodes[r.trace[-1].node].attrs
                assert last is not None
                here = cell_of(s.belief.world, last.x, last.y)
            path = walk(rng, here, goal)
            e, t = path_cost(s, r, path, s.mission.params.beta)  # type: ignore[union-attr]
            fudge = float(rng.choice([1.0, 1.0, 0.5]))
            claims.append(TravelClaim(robot=rid, path=path, energy=e * fudge, ticks=t, exec_energy=attrs.energy))
        start = s.clock.tick + int(rng.integers(0, 60))
        p = assignment(pid=f"g{k}", source=members[0], version=s.version, node=nid, coalition=members,
                       claims=tuple(claims), start=start, end=start + int(rng.integers(1, 60)),
                       resources=attrs.resources)
        if rng.random() < 0.3:  # a lower energy report that still covers what the robot already owes
            r = s.board.robots[members[0]]
            floor = sum(e.energy for e in r.trace) + r.reserve
            energy = max(float(rng.integers(15, 60)), floor)
            s = evolve(s, FeedbackRecorded(epoch=0, robot=r.id, tick=s.clock.tick, x=r.x, y=r.y, energy=energy))
        if not verify(p, s).ok:
            continue
        before = s
        s = evolve(s, commit_event(s, p))
        accepted += 1
        assert violations(s, before) == []
    return accepted


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_verified_commits_preserve_the_invariant_with_priced_travel(seed: int) -> None:
    assume(priced_story(seed) >= 1)  # as above: a floor of one verified commit per counted example


def test_the_priced_stories_commit_work() -> None:
    """Over fixed seeds most priced stories commit, so the property above checks real commits."""
    counts = [priced_story(seed) for seed in range(12)]
    assert sum(1 for n in counts if n > 0) >= 10 and sum(counts) >= FLOOR_PRICED, counts
