"""Synthetic missions for tests and benchmarks: a declared forest of `trees` trees over `robots` robots, and a
plausible event stream that drives it (epochs, feedback, verified assignments, completions, grounding).

Everything is a pure function of its arguments (a seeded numpy Generator), so a synthetic ledger is reproducible."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from governor.events import (
    Committed,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    MissionDeclared,
    NodeGrounded,
    NodeTransitioned,
    Params,
    ProposalReceived,
    VerificationRecorded,
)
from governor.model import Attributes, Contract, NodeSpec, NodeState, ResourceSpec, RobotSpec, Trigger
from governor.proposals import (
    PREDICATES,
    BlackboardDelta,
    Check,
    ForestDelta,
    LockGrant,
    NodeChange,
    Proposal,
    ProposalKind,
    TaskUpdate,
    TraceAdd,
    TraceEntry,
    Verdict,
)
from governor.state import State

CAPS = ("lift", "weld", "haul", "scan")


def declaration(
    *, nodes: int = 40, robots: int = 4, trees: int = 4, unknown: float = 0.3, seed: int = 0
) -> MissionDeclared:
    """A mission with `nodes` executable nodes split over `trees` composite roots, chained precedence inside each
    tree plus a few cross-tree edges, a share `unknown` of nodes ungrounded, and `robots` robots."""
    rng = np.random.default_rng(seed)
    specs: list[NodeSpec] = [NodeSpec(id=f"T{t}", tree=f"T{t}", executable=False) for t in range(trees)]
    resources = tuple(ResourceSpec(id=f"ws{i}", kind="workstation") for i in range(max(1, trees)))
    per_tree: dict[int, list[str]] = {t: [] for t in range(trees)}
    for i in range(nodes):
        t = i % trees
        nid = f"n{i:04d}"
        preds: tuple[str, ...] = (per_tree[t][-1],) if per_tree[t] and rng.random() < 0.7 else ()
        if t > 0 and per_tree[t - 1] and rng.random() < 0.1:
            preds = preds + (per_tree[t - 1][int(rng.integers(len(per_tree[t - 1])))],)
        grounded = rng.random() >= unknown
        attrs = _attrs(rng, trees) if grounded else None
        specs.append(NodeSpec(id=nid, parent=f"T{t}", tree=f"T{t}", preds=preds, attrs=attrs, contract=Contract()))
        per_tree[t].append(nid)
    team = tuple(
        RobotSpec(
            id=f"r{k:02d}",
            caps=tuple(sorted({CAPS[k % len(CAPS)], CAPS[(k + 1) % len(CAPS)]})),
            power=1.0 + (k % 3),
            capacity=1000.0,
            reserve=100.0,
            x=float(k),
            y=0.0,
            sensor_radius=5.0,
        )
        for k in range(robots)
    )
    return MissionDeclared(
        mission=f"synthetic-{seed}",
        scenario="synthetic",
        seed=seed,
        method="synthetic",
        params=Params(),
        nodes=tuple(specs),
        robots=team,
        resources=resources,
    )


def _attrs(rng: np.random.Generator, trees: int) -> Attributes:
    return Attributes(
        x=float(rng.integers(0, 50)),
        y=float(rng.integers(0, 50)),
        caps=(CAPS[int(rng.integers(len(CAPS)))],),
        work=float(rng.integers(5, 20)),
        energy=float(rng.integers(1, 10)),
        resources=(f"ws{int(rng.integers(max(1, trees)))}",) if rng.random() < 0.3 else (),
    )


def drive(state: State, *, seed: int = 0, max_events: int | None = None) -> Iterator[Event]:
    """Events that carry the declared mission forward: each epoch, ground one unknown node, assign every ready node
    to a capable idle robot (proposal, verdict, commit), and complete what was started. Yields until the mission
    has nothing left to do or `max_events` is reached. The caller folds each yielded event before the next."""
    from governor.evolve import Draft

    rng = np.random.default_rng(seed + 7)
    d = Draft(state)
    count = 0
    epoch = d.state.epoch

    def emit(e: Event) -> Event:
        nonlocal count
        d.apply(e)
        count += 1
        return e

    while max_events is None or count < max_events:
        epoch += 1
        tick = epoch * 10
        yield emit(EpochStarted(epoch=epoch, tick=tick))
        s = d.state
        for rid in sorted(s.robots):
            r = s.robots[rid]
            yield emit(FeedbackRecorded(epoch=epoch, robot=rid, tick=tick, x=r.x, y=r.y, energy=r.energy - 1.0))
        ungrounded = sorted(n.id for n in s.nodes.values() if n.executable and n.attrs is None)
        if ungrounded:
            yield emit(NodeGrounded(node=ungrounded[0], attrs=_attrs(rng, 4), source="synthetic", tick=tick))
        s = d.state
        running = sorted(n.id for n in s.nodes.values() if n.state in (NodeState.COMMITTED, NodeState.RUNNING))
        for nid in running:
            trig = Trigger.START if s.nodes[nid].state is NodeState.COMMITTED else Trigger.COMPLETE
            owner = s.tasks[nid].owner
            yield emit(NodeTransitioned(node=nid, trigger=trig, tick=tick, robot=owner[0] if owner else None))
        s = d.state
        busy = {o for t in s.tasks.values() for o in t.owner if s.nodes[t.node].state.value in ("committed", "running")}
        ready = sorted(n.id for n in s.nodes.values() if n.state is NodeState.READY)
        for nid in ready:
            attrs = s.nodes[nid].attrs
            assert attrs is not None
            locked = {r for r in attrs.resources if s.locks.get(r)}
            robot = next(
                (r for r in sorted(s.robots) if r not in busy and set(attrs.caps) <= set(s.robots[r].caps)), None
            )
            if robot is None or locked:
                continue
            busy.add(robot)
            pid = f"p{epoch}-{nid}"
            start, end = tick, tick + int(attrs.work)
            prop = Proposal(
                id=pid,
                kind=ProposalKind.ASSIGN,
                source=robot,
                version=d.state.version,
                scope=(nid,),
                coalition=(robot,),
                delta_f=ForestDelta(changes=(NodeChange(node=nid, trigger=Trigger.COMMIT),)),
                delta_b=BlackboardDelta(
                    tasks=(TaskUpdate(node=nid, owner=(robot,), reservation=attrs.resources, start=start, end=end),),
                    locks_add=tuple(
                        LockGrant(resource=r, node=nid, holders=(robot,), start=start, end=end) for r in attrs.resources
                    ),
                    trace_add=(TraceAdd(robot=robot, entry=TraceEntry(node=nid, start=start, end=end, energy=attrs.energy)),),
                ),
                cost=float(attrs.work),
            )
            yield emit(ProposalReceived(epoch=epoch, proposal=prop))
            verdict = Verdict(proposal=pid, ok=True, checks=tuple(Check(predicate=p, ok=True) for p in PREDICATES))
            yield emit(VerificationRecorded(epoch=epoch, verdict=verdict, nodes=(nid,), source=robot))
            yield emit(
                Committed(
                    epoch=epoch,
                    proposal=pid,
                    proposal_kind=ProposalKind.ASSIGN,
                    source=robot,
                    coalition=(robot,),
                    delta_f=prop.delta_f,
                    delta_b=prop.delta_b,
                    cost=prop.cost,
                    tick=tick,
                )
            )
        yield emit(EpochEnded(epoch=epoch, tick=tick + 9))
        s = d.state
        if all(n.state is NodeState.COMPLETED for n in s.nodes.values() if n.executable) or epoch > 10_000:
            return
