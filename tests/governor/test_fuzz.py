"""Ω is total: ten thousand random and malformed proposals (wrong types through msgspec decoding, unknown names,
NaN and negative energies, cycles, stale and future versions, repeated ids, huge values) meet a live mission. No
exception escapes `verify`, every answer is a Verdict with six checks in order, and committing every accepted
proposal keeps the independent invariant of test_prop1."""

from __future__ import annotations

import math
from typing import Any

import msgspec
import numpy as np

import synthetic
from governor.derive.beliefs import cell_of
from governor.derive.cost import path_cost
from governor.errors import GovernorError
from governor.fold.evolve import evolve, fold, initial_state
from governor.model import NodeState, Trigger
from governor.proposals import PREDICATES, Proposal, ProposalKind, TravelClaim, assignment
from governor.state.state import State
from governor.verify import verify
from test_prop1 import commit_event, grid_mission, violations, walk

N = 10_000
ODD_NUMBERS: tuple[Any, ...] = (0, 1, -1, 7, -10**6, 2**62, 10**30, math.nan, math.inf, -math.inf, 1e308, -0.5)


def _sound(s: State, rng: np.random.Generator, k: int) -> Proposal | None:
    """A well-formed assignment of a ready node to a capable robot (the base that mutations break)."""
    ready = sorted(n for n, v in s.forest.nodes.items() if v.state is NodeState.READY)
    if not ready:
        return None
    nid = ready[int(rng.integers(len(ready)))]
    attrs = s.forest.nodes[nid].attrs
    assert attrs is not None
    capable = sorted(r for r, rec in s.board.robots.items() if set(attrs.caps) <= set(rec.caps) and not rec.trace)
    if not capable:
        capable = sorted(s.board.robots)
    rid = capable[int(rng.integers(len(capable)))]
    robot = s.board.robots[rid]
    path: tuple[int, ...] = ()
    x, y, free = robot.x, robot.y, s.clock.tick
    if robot.trace:
        last = max(robot.trace, key=lambda e: e.end)
        prev = s.forest.nodes[last.node].attrs
        assert prev is not None
        x, y, free = prev.x, prev.y, max(free, last.end)
    if s.belief.world is not None:
        path = walk(rng, cell_of(s.belief.world, x, y), cell_of(s.belief.world, attrs.x, attrs.y))
    e, t = path_cost(s, robot, path, 1.0)
    start = free + int(rng.integers(0, 5))
    return assignment(
        pid=f"f{k}", source=rid, version=s.version, node=nid, coalition=(rid,),
        claims=(TravelClaim(robot=rid, path=path, energy=e, ticks=t, exec_energy=attrs.energy),),
        start=start, end=start + t + int(attrs.work) + int(rng.integers(0, 10)), resources=attrs.resources,
    )


def _pick(rng: np.random.Generator, pool: list[Any]) -> Any:
    return pool[int(rng.integers(len(pool)))]


def _mutate(obj: dict[str, Any], s: State, rng: np.random.Generator) -> dict[str, Any]:
    """Break one to three things in a proposal's builtin form."""
    nodes = sorted(s.forest.nodes) + ["ghost", ""]
    robots = sorted(s.board.robots) + ["nobody"]
    df, db = obj.setdefault("delta_f", {}), obj.setdefault("delta_b", {})
    for key in ("changes", "insert", "add_preds"):
        df.setdefault(key, [])
    for key in ("tasks", "locks_add", "locks_release", "trace_add", "trace_remove", "constraints_change"):
        db.setdefault(key, [])
    obj.setdefault("claims", [])
    obj.setdefault("coalition", [])
    for _ in range(int(rng.integers(1, 4))):
        m = int(rng.integers(22))
        if m == 0:
            obj["version"] = _pick(rng, [s.clock.epoch_version - 1, s.version + 1, -5, 2**62])
        elif m == 1:
            obj["id"] = _pick(rng, sorted(s.books.committed) or ["x"])
        elif m == 2:
            obj["coalition"] = _pick(rng, [[], ["nobody"], obj["coalition"] * 2, robots[:3]])
        elif m == 3 and obj["claims"]:
            obj["claims"][0]["energy"] = _pick(rng, list(ODD_NUMBERS))
        elif m == 4 and obj["claims"]:
            obj["claims"][0]["path"] = [int(x) for x in rng.integers(-3, 200, size=int(rng.integers(0, 6)))]
        elif m == 5:
            obj["claims"] = _pick(rng, [[], obj["claims"] * 2])
        elif m == 6 and db["tasks"]:
            db["tasks"][0]["start"] = _pick(rng, [-1, 0, 2**62, None, db["tasks"][0]["end"]])
        elif m == 7 and db["tasks"]:
            db["tasks"][0]["end"] = _pick(rng, [-1, 0, 2**62, None, db["tasks"][0]["start"]])
        elif m == 8:
            obj["kind"] = _pick(rng, [k.value for k in ProposalKind] + ["teleport"])
        elif m == 9:
            db["locks_add"] = db["locks_add"] * 2 + [
                {"resource": _pick(rng, sorted(s.board.resources) + ["nope"]), "node": _pick(rng, nodes),
                 "holders": obj["coalition"], "start": int(rng.integers(-5, 300)), "end": int(rng.integers(-5, 300))}
            ]
        elif m == 10:
            a, b = _pick(rng, nodes), _pick(rng, nodes)
            df["add_preds"] = [{"node": a, "pred": b}, {"node": b, "pred": a}]
        elif m == 11:
            sid = f"new{int(rng.integers(3))}"
            df["insert"] = [
                {"id": sid, "parent": _pick(rng, nodes + [None]), "preds": [_pick(rng, nodes + [sid])]},
                {"id": _pick(rng, [sid, "new9"] + nodes), "parent": _pick(rng, nodes + [None])},
            ]
        elif m == 12:
            df["changes"] = df["changes"] + [
                {"node": _pick(rng, nodes), "trigger": _pick(rng, [t.value for t in Trigger] + ["warp"])}
            ]
        elif m == 13:
            db["tasks"] = db["tasks"] * 2
        elif m == 14:
            obj["scope"] = [_pick(rng, nodes) for _ in range(int(rng.integers(0, 3)))]
        elif m == 15:
            obj["repair"] = _pick(rng, [None, "rep-0", 17])
        elif m == 16:
            db["constraints_change"] = [{"id": _pick(rng, sorted(s.board.constraints) + ["c?"]), "status": "expired"}]
        elif m == 17:
            db["trace_add"] = db["trace_add"] + [
                {"robot": _pick(rng, robots), "entry": {"node": _pick(rng, nodes), "start": 0, "end": 1, "energy": -1.0}}
            ]
        elif m == 18 and db["trace_add"]:
            db["trace_add"][0]["entry"]["energy"] = _pick(rng, list(ODD_NUMBERS) + ["many"])
        elif m == 19:
            db["trace_remove"] = [{"robot": _pick(rng, robots), "node": _pick(rng, nodes)}]
            db["locks_release"] = [{"resource": _pick(rng, ["*"] + sorted(s.board.resources)), "node": _pick(rng, nodes)}]
        elif m == 20 and obj["claims"]:
            obj["claims"][0]["ticks"] = _pick(rng, [-3, 0, 2**62, 1.5, "soon"])
        elif m == 21:
            obj[_pick(rng, ["cost", "version", "scope", "claims", "delta_f"])] = _pick(rng, [None, "x", 3.5, [1], {}])
            break
    return obj


def _wild(s: State, rng: np.random.Generator, k: int) -> dict[str, Any]:
    """A typed but arbitrary proposal: random kind, names, triggers and claims."""
    nodes = sorted(s.forest.nodes) + ["ghost"]
    robots = sorted(s.board.robots) + ["nobody"]
    coalition = [_pick(rng, robots) for _ in range(int(rng.integers(0, 3)))]
    return {
        "id": f"w{k}",
        "kind": _pick(rng, [x.value for x in ProposalKind]),
        "source": "wild",
        "version": _pick(rng, [s.version, s.clock.epoch_version, s.version - 1]),
        "scope": [_pick(rng, nodes) for _ in range(int(rng.integers(0, 4)))],
        "coalition": coalition,
        "delta_f": {"changes": [{"node": _pick(rng, nodes), "trigger": _pick(rng, [t.value for t in Trigger])}]},
        "delta_b": {"tasks": [{"node": _pick(rng, nodes), "owner": coalition, "start": s.clock.tick, "end": s.clock.tick + 9}]},
        "claims": [{"robot": r, "path": [], "energy": 0.0, "ticks": 0, "exec_energy": 0.0} for r in coalition],
    }


def _random_json(rng: np.random.Generator) -> bytes:
    """Arbitrary JSON objects and plain garbage."""
    if rng.random() < 0.3:
        return bytes(rng.integers(0, 256, size=int(rng.integers(0, 40)), dtype=np.uint8))
    keys = ["id", "kind", "source", "version", "scope", "coalition", "claims", "delta_b", "zzz"]
    return msgspec.json.encode({_pick(rng, keys): _pick(rng, [1, "a", None, [], {}, -2.5]) for _ in range(4)})


_DECODER = msgspec.json.Decoder(Proposal)


def _run(s: State, rng: np.random.Generator, count: int, tag: str) -> tuple[int, int, int]:
    verified = accepted = refused = k = 0
    while verified < count:
        k += 1
        if rng.random() < 0.1:
            s = _advance(s, rng)
        base = _sound(s, rng, k) if rng.random() < 0.8 else None
        if base is None and rng.random() < 0.1:
            raw = _random_json(rng)
            try:
                p = _DECODER.decode(raw)
            except (msgspec.ValidationError, msgspec.DecodeError):
                refused += 1
                continue
        else:
            obj = msgspec.json.decode(msgspec.json.encode(base)) if base is not None else _wild(s, rng, k)
            if rng.random() < 0.85:
                obj = _mutate(obj, s, rng)
            try:
                p = msgspec.convert(obj, Proposal) if rng.random() < 0.8 else _DECODER.decode(msgspec.json.encode(obj))
            except (msgspec.ValidationError, msgspec.DecodeError):
                refused += 1
                continue
        p = msgspec.structs.replace(p, id=f"{tag}{k}-{p.id}") if rng.random() < 0.95 else p
        v = verify(p, s)
        verified += 1
        assert [c.predicate for c in v.checks] == list(PREDICATES)
        assert v.ok == all(c.ok for c in v.checks)
        assert all(c.ok or c.reason for c in v.checks)
        if v.ok:
            before = s
            try:
                s = evolve(s, commit_event(s, p))
            except GovernorError as exc:  # an accepted proposal that does not apply is a verifier bug
                raise AssertionError(f"verified proposal does not apply: {exc}\n{p}") from exc
            accepted += 1
            assert violations(s, before) == [], p
    return verified, accepted, refused


def _advance(s: State, rng: np.random.Generator) -> State:
    """The owners report progress: one active node starts or completes."""
    from governor.events import NodeTransitioned

    active = sorted(n for n, v in s.forest.nodes.items() if v.state in (NodeState.COMMITTED, NodeState.RUNNING))
    if not active:
        return s
    nid = active[int(rng.integers(len(active)))]
    trig = Trigger.START if s.forest.nodes[nid].state is NodeState.COMMITTED else Trigger.COMPLETE
    return evolve(s, NodeTransitioned(node=nid, trigger=trig, tick=s.clock.tick))


def test_ten_thousand_malformed_proposals_never_break_the_verifier_or_the_invariant() -> None:
    rng = np.random.default_rng(2024)
    synth = evolve(initial_state(), synthetic.declaration(nodes=120, robots=6, seed=5))
    synth = fold(synth, list(synthetic.drive(synth, seed=5, max_events=150)))
    grid = grid_mission(np.random.default_rng(9))
    assert not violations(synth) and not violations(grid)
    v1, a1, r1 = _run(synth, rng, N // 2, "s")
    v2, a2, r2 = _run(grid, rng, N - N // 2, "g")
    assert v1 + v2 == N
    print(f"verified {v1}+{v2}, accepted {a1}+{a2}, refused by the decoder {r1}+{r2}")
    assert a1 > 20 and a2 > 5  # the stream reaches real commits, not only rejections
    assert r1 + r2 > 0  # and some inputs never got past the typed decoder
