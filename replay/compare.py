"""Two ledgers of the same mission side by side (`forestboard compare A B`): a fork and its original, two forks,
or two methods on the same scenario, seed and stress.

- first differing seq: the first seq at which the two chains hold different events (their hashes differ: the
  chain makes every earlier event equal), or the length of the shorter when one is a prefix of the other; None when
  the two are the same ledger.
- fork point: when one ledger was forked from the other (its `forked` event names the other's head hash at the
  fork point), the seq and epoch at which it left it.
- commitments per epoch: a commitment is one node given to robots by a commit (a task update with owners, else
  trace entries), keyed by (node, robots, start, end), in the epoch of its commit. Per epoch, those only in A, only
  in B and in both. A commitment only in one ledger whose proposal the other ledger's gate refused says so, with
  the predicates that failed there (what a gated governor refused of what an ungated one committed), and one the
  audit found invalid in its own ledger names the truth predicates it failed, knowable or unforeseeable.
- metrics: the independent audit of each (replay.auditor.auditor, where each one is defined), and two read off the
  ledger here: energy, the robots' reported energy spent (each robot's drops from its declared capacity, over its
  reports: travel, work and anomalies), and makespan, the simulated seconds to the last node completion.
  `delta` is B minus A."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from governor.events import (Committed, Event, FeedbackRecorded, Forked, MissionDeclared, NodeTransitioned,
                             VerificationRecorded, decode_event, stress_of)
from governor.model import Trigger
from ledger import LedgerStore
from replay.auditor.auditor import audit_ledger
from replay.auditor.commitment import Commitment
from replay.auditor.metrics import Metrics
from replay.errors import ReplayError

METRICS: tuple[str, ...] = ("safe_completion", "raw_completion", "invalid", "invalid_knowable",
                            "invalid_unforeseeable", "lock_violations", "duplicates", "abandoned",
                            "disruption_events", "disturbances", "commitments", "commits", "epochs", "energy",
                            "makespan_s")

Key = tuple[str, tuple[str, ...], int | None, int | None]


class NotComparable(ReplayError):
    """The two ledgers are not of the same mission (scenario, seed, stress)."""


@dataclass
class Side:
    """What one ledger brings to a comparison."""

    decl: MissionDeclared
    hashes: list[str] = field(default_factory=list)
    by_epoch: dict[int, dict[Key, str]] = field(default_factory=dict)  # epoch -> commitment -> proposal id
    refused: dict[str, tuple[str, ...]] = field(default_factory=dict)  # proposal id -> failed predicates
    forks: list[tuple[int, Forked]] = field(default_factory=list)
    invalid: dict[tuple[int, str], dict[str, bool]] = field(default_factory=dict)  # (epoch, node) -> failed
    energy: float = 0.0
    makespan_s: float = 0.0
    metrics: Metrics | None = None

    def value(self, name: str) -> float:
        if name in ("energy", "makespan_s"):
            return float(getattr(self, name))
        assert self.metrics is not None
        return float(getattr(self.metrics, name))


def read_side(store: LedgerStore) -> Side:
    """One pass over a (verified) store, then its audit."""
    side: Side | None = None
    level: dict[str, float] = {}
    last_done = 0
    for env in store.read():
        event: Event = decode_event(env.payload)
        if side is None:
            if not isinstance(event, MissionDeclared):
                raise ReplayError("the ledger does not start with a mission declaration")
            side = Side(decl=event)
            level = {r.id: r.capacity for r in event.robots}
        side.hashes.append(env.hash)
        if isinstance(event, Committed):
            _commitments(side, event)
        elif isinstance(event, VerificationRecorded) and not event.verdict.ok:
            side.refused[event.verdict.proposal] = event.verdict.failed()
        elif isinstance(event, FeedbackRecorded):
            before = level.get(event.robot, event.energy)
            side.energy += max(0.0, before - event.energy)
            level[event.robot] = event.energy
        elif isinstance(event, NodeTransitioned) and event.trigger is Trigger.COMPLETE:
            last_done = max(last_done, event.tick)
        elif isinstance(event, Forked):
            side.forks.append((env.seq, event))
    if side is None:
        raise ReplayError("the ledger is empty")
    side.makespan_s = last_done * side.decl.params.tick_s
    judged: list[Commitment] = []
    side.metrics = audit_ledger(store, commitments=judged)
    for c in judged:
        if c.failed:
            side.invalid.setdefault((c.epoch, c.node), {}).update(c.failed)
    return side


def method_of(side: Side) -> str:
    """The method that decided the end of the mission (the last fork's, else the declared one)."""
    return side.forks[-1][1].method if side.forks else side.decl.method


def first_knowable(side: Side) -> int | None:
    """The epoch of the first commitment the audit found knowably invalid (None: none)."""
    return min((epoch for (epoch, _), failed in side.invalid.items() if any(failed.values())), default=None)


def _commitments(side: Side, c: Committed) -> None:
    """The commitments of one commit, in its epoch."""
    got = side.by_epoch.setdefault(c.epoch, {})
    owned = {t.node for t in c.delta_b.tasks if t.owner}
    for t in c.delta_b.tasks:
        if t.owner:
            got[(t.node, tuple(sorted(t.owner)), t.start, t.end)] = c.proposal
    traced: dict[str, list[Any]] = {}
    for add in c.delta_b.trace_add:
        if add.entry.node not in owned:
            traced.setdefault(add.entry.node, []).append(add)
    for node, adds in traced.items():
        got[(node, tuple(sorted(a.robot for a in adds)), adds[0].entry.start, adds[0].entry.end)] = c.proposal


def first_difference(a: list[str], b: list[str]) -> int | None:
    """The first seq at which two chains differ (the shorter's length when one is the other's prefix)."""
    for seq, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return seq
    return None if len(a) == len(b) else min(len(a), len(b))


def fork_point(a: Side, b: Side) -> dict[str, Any] | None:
    """Where one of the two left the other (the latest such fork), or None."""
    found: dict[str, Any] | None = None
    for child, parent, name in ((b, a, "B"), (a, b, "A")):
        for _, f in child.forks:
            n = f.origin_events
            if 0 < n <= len(parent.hashes) and parent.hashes[n - 1] == f.origin_head \
                    and child.hashes[:n] == parent.hashes[:n]:
                if found is None or n > found["seq"]:
                    found = {"seq": n, "epoch": f.epoch, "tick": f.tick, "forked": name, "change": f.change}
    return found


def compare(a: Side, b: Side) -> dict[str, Any]:
    """The comparison of A and B (see the module docstring), JSON-ready."""
    da, db = a.decl, b.decl
    if (da.scenario, da.seed, stress_of(da)) != (db.scenario, db.seed, stress_of(db)):
        raise NotComparable(f"not the same mission: A is {da.scenario} seed {da.seed} stress {stress_of(da):g}, "
                            f"B is {db.scenario} seed {db.seed} stress {stress_of(db):g}")
    epochs: list[dict[str, Any]] = []
    for epoch in sorted(set(a.by_epoch) | set(b.by_epoch)):
        ca, cb = a.by_epoch.get(epoch, {}), b.by_epoch.get(epoch, {})
        both = sorted(set(ca) & set(cb))
        only_a = [_entry(epoch, k, ca[k], a, b) for k in sorted(set(ca) - set(cb))]
        only_b = [_entry(epoch, k, cb[k], b, a) for k in sorted(set(cb) - set(ca))]
        epochs.append({"epoch": epoch, "both": len(both), "only_a": only_a, "only_b": only_b})
    metrics = {name: {"a": a.value(name), "b": b.value(name), "delta": b.value(name) - a.value(name)}
               for name in METRICS}
    differing = [e for e in epochs if e["only_a"] or e["only_b"]]
    return {
        "mission": {"scenario": da.scenario, "seed": da.seed, "stress": stress_of(da)},
        "methods": {"a": method_of(a), "b": method_of(b)},
        "events": {"a": len(a.hashes), "b": len(b.hashes)},
        "first_differing_seq": first_difference(a.hashes, b.hashes),
        "fork_point": fork_point(a, b),
        "epochs_differing": len(differing),
        "first_knowable_invalid_epoch": {"a": first_knowable(a), "b": first_knowable(b)},
        "commitments": {"both": sum(e["both"] for e in epochs), "only_a": sum(len(e["only_a"]) for e in epochs),
                        "only_b": sum(len(e["only_b"]) for e in epochs)},
        "epochs": epochs,
        "metrics": metrics,
        "identical_metrics": all(m["delta"] == 0 for m in metrics.values()),
    }


def _entry(epoch: int, key: Key, proposal: str, own: Side, other: Side) -> dict[str, Any]:
    node, robots, start, end = key
    out: dict[str, Any] = {"node": node, "robots": list(robots), "start": start, "end": end, "proposal": proposal}
    failed = own.invalid.get((epoch, node))
    if failed:
        out["invalid"] = {p: ("knowable" if k else "unforeseeable") for p, k in sorted(failed.items())}
    if proposal in other.refused:
        out["refused_by_other"] = list(other.refused[proposal])
    return out


def compare_lines(out: dict[str, Any], *, limit: int = 12) -> list[str]:
    """The comparison as text: the head facts, the differing epochs (the first `limit` of them), the metrics."""
    m, fp = out["mission"], out["fork_point"]
    first = out["first_differing_seq"]
    lines = [f"mission {m['scenario']} seed {m['seed']} stress {m['stress']:g}:  A {out['methods']['a']} "
             f"({out['events']['a']} events)  B {out['methods']['b']} ({out['events']['b']} events)",
             "first differing seq  " + ("none: the same ledger" if first is None else str(first))]
    if fp is not None:
        lines.append(f"fork point           seq {fp['seq']}, epoch {fp['epoch']} ({fp['forked']} is the fork: "
                     f"{fp['change']})")
    c = out["commitments"]
    fk = out["first_knowable_invalid_epoch"]
    lines.append(f"first knowable invalid commitment: A epoch {fk['a'] if fk['a'] is not None else 'none'}, "
                 f"B epoch {fk['b'] if fk['b'] is not None else 'none'}")
    lines.append(f"commitments          {c['both']} in both, {c['only_a']} only in A, {c['only_b']} only in B "
                 f"({out['epochs_differing']} epochs differ)")
    shown = [e for e in out["epochs"] if e["only_a"] or e["only_b"]]
    for e in shown[:limit]:
        lines.append(f"  epoch {e['epoch']}: {e['both']} in both")
        for side in ("only_a", "only_b"):
            for x in e[side]:
                refused = (f"  (refused in {'B' if side == 'only_a' else 'A'}: failed "
                           f"{', '.join(x['refused_by_other'])})" if "refused_by_other" in x else "")
                bad = ("  invalid: " + ", ".join(f"{p} ({k})" for p, k in x["invalid"].items())
                       if "invalid" in x else "")
                lines.append(f"    only in {side[-1].upper()}: {x['node']} -> {'+'.join(x['robots'])} "
                             f"[{x['start']}, {x['end']}] {x['proposal']}{bad}{refused}")
    if len(shown) > limit:
        lines.append(f"  ... {len(shown) - limit} more epochs differ (--json lists them all)")
    lines.append(f"{'metric':<22}{'A':>12}{'B':>12}{'B - A':>12}")
    for name, v in out["metrics"].items():
        cells = [_number(name, v[k]) for k in ("a", "b", "delta")]
        lines.append(f"{name:<22}{cells[0]:>12}{cells[1]:>12}{cells[2]:>12}")
    lines.append("no difference" if first is None and out["identical_metrics"] else
                 ("identical audited metrics" if out["identical_metrics"] else "the metrics differ"))
    return lines


def _number(name: str, x: float) -> str:
    if "completion" in name:
        return f"{100 * x:.1f}%"
    return f"{x:.1f}" if name in ("energy", "makespan_s") else f"{x:g}"
