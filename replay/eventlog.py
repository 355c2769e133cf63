"""A ledger as a stream of readable lines, like `mcap cat` or `ros2 topic echo`: `forestboard log`.

`EventLog` takes envelopes in chain order and yields, for each one the filter keeps, an `Entry`: its seq, its
simulated time, the epoch it belongs to (the epoch of the last `epoch-started` before it; the declaration is epoch
0), its kind and the decoded event. `line(entry)` is one line of text: seq, time, epoch, kind and a short summary
of what the event says (who, which node, the verdict's failing predicates, ...); `record(entry)` is the same as
one JSON object whose `event` is the event's own JSON (every field, as the ledger's schema describes it).

The filter (`LogFilter`) keeps an event when its kind is one of `kinds`, it *mentions* the robot or node asked for
(any string of its payload equals the id: the robot of a feedback, a coalition member, a node in a delta or a
verdict), and its epoch lies in the range; every part is optional. The envelopes are read by the caller (the chain
verified by whoever opened the store), so a log of a damaged ledger stops at its intact prefix."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from typing import Any

import msgspec

from governor.events import (
    EVENT_KINDS,
    AgentAnswered,
    BranchBlocked,
    Committed,
    ConstraintAdmitted,
    ConstraintChanged,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    InputRejected,
    MissionDeclared,
    MissionEnded,
    NodeGrounded,
    NodeTransitioned,
    ProposalReceived,
    RepairScoped,
    RobotLost,
    VerificationRecorded,
    decode_event,
)
from ledger import Envelope


@dataclass(frozen=True)
class LogFilter:
    """Which events a log shows (None: no restriction)."""

    kinds: frozenset[str] | None = None
    robot: str | None = None
    node: str | None = None
    epochs: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        unknown = sorted((self.kinds or frozenset()) - EVENT_KINDS)
        if unknown:
            raise ValueError(f"unknown event kind(s) {', '.join(unknown)}; the kinds are "
                             f"{', '.join(sorted(EVENT_KINDS))}")


@dataclass(frozen=True)
class Entry:
    seq: int
    log_time: int
    epoch: int
    kind: str
    hash: str
    event: Event
    payload: bytes


class EventLog:
    """Turns envelopes into the entries a filter keeps, keeping track of the epoch across calls (for --follow)."""

    def __init__(self, keep: LogFilter) -> None:
        self.keep = keep
        self.epoch = 0
        self.next_seq = 0

    def entries(self, envelopes: Iterable[Envelope]) -> Iterator[Entry]:
        for env in envelopes:
            self.next_seq = env.seq + 1
            payload = bytes(env.payload)
            event = decode_event(payload)
            if isinstance(event, EpochStarted):
                self.epoch = event.epoch
            if self._keeps(env.kind, payload, self.epoch):
                yield Entry(env.seq, env.log_time, self.epoch, env.kind, env.hash, event, payload)

    def _keeps(self, kind: str, payload: bytes, epoch: int) -> bool:
        k = self.keep
        if k.kinds is not None and kind not in k.kinds:
            return False
        if k.epochs is not None and not k.epochs[0] <= epoch <= k.epochs[1]:
            return False
        if k.robot is None and k.node is None:
            return True
        words = _strings(msgspec.json.decode(payload))
        return (k.robot is None or k.robot in words) and (k.node is None or k.node in words)


def _strings(value: Any) -> set[str]:
    out: set[str] = set()
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            out.add(v)
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return out


def record(e: Entry) -> dict[str, Any]:
    """The entry as one JSON object (the event with every field)."""
    return {"seq": e.seq, "log_time_ns": e.log_time, "time_s": e.log_time / 1e9, "epoch": e.epoch, "kind": e.kind,
            "hash": e.hash, "summary": summary(e.event), "event": msgspec.json.decode(e.payload)}


def line(e: Entry) -> str:
    """The entry as one readable line."""
    return f"{e.seq:>7}  {e.log_time / 1e9:>9.1f} s  epoch {e.epoch:<5d} {e.kind:<19} {summary(e.event)}"


def _ids(ids: Iterable[str]) -> str:
    return ",".join(ids) or "-"


def summary(ev: Event) -> str:
    """What the event says, in a few words."""
    if isinstance(ev, MissionDeclared):
        return (f"{ev.mission}: {ev.scenario} seed {ev.seed}, method {ev.method}, {len(ev.robots)} robots, "
                f"{len(ev.nodes)} nodes, at most {ev.params.max_epochs} epochs")
    if isinstance(ev, EpochStarted):
        return f"tick {ev.tick}, {len(ev.frontier)} frontier nodes"
    if isinstance(ev, EpochEnded):
        return (f"tick {ev.tick}: {ev.candidates} candidate evals, {ev.commits} commits, {ev.rejections} rejected "
                f"proposals")
    if isinstance(ev, FeedbackRecorded):
        return _feedback(ev)
    if isinstance(ev, NodeTransitioned):
        return f"{ev.node} {ev.trigger.value}" + (f" by {ev.robot}" if ev.robot else "") + _why(ev.reason)
    if isinstance(ev, NodeGrounded):
        return f"{ev.node} grounded" + (f" by {ev.source}" if ev.source else "") + (
            f", {len(ev.expansion)} nodes expanded" if ev.expansion else "")
    if isinstance(ev, ProposalReceived):
        p = ev.proposal
        nodes = sorted({*p.scope, *(t.node for t in p.delta_b.tasks), *(c.node for c in p.delta_f.changes)})
        return f"{p.id} {p.kind.value} from {p.source} for {_ids(nodes)}, coalition {_ids(p.coalition)}"
    if isinstance(ev, VerificationRecorded):
        v = ev.verdict
        if v.ok:
            return f"accepted {v.proposal} from {ev.source or '?'} for {_ids(ev.nodes)}"
        failed = "; ".join(f"{c.predicate} ({c.reason})" if c.reason else c.predicate for c in v.checks if not c.ok)
        return f"rejected {v.proposal} from {ev.source or '?'} for {_ids(ev.nodes)}: failed {failed}"
    if isinstance(ev, Committed):
        nodes = sorted({t.node for t in ev.delta_b.tasks} | {c.node for c in ev.delta_f.changes})
        return (f"{ev.proposal} {ev.proposal_kind.value} from {ev.source}: {_ids(nodes)} to {_ids(ev.coalition)}"
                + (f", repair {ev.repair}" if ev.repair else "") + f", cost {ev.cost:.1f}")
    return _other(ev)


def _other(ev: Event) -> str:
    if isinstance(ev, ConstraintAdmitted):
        c = ev.constraint
        return f"{c.id} {c.type} {c.status.value} from {c.source}"
    if isinstance(ev, ConstraintChanged):
        return f"{ev.id} now {ev.status.value}" + _why(ev.reason)
    if isinstance(ev, RepairScoped):
        return (f"{ev.repair}: disturbed {_ids(ev.disturbed)}; {len(ev.scope)} nodes in scope, {len(ev.boundary)} "
                f"on its boundary" + _why(ev.reason))
    if isinstance(ev, BranchBlocked):
        return f"{ev.repair}: branch waits ({_ids(ev.nodes)})" + _why(ev.reason)
    if isinstance(ev, RobotLost):
        return f"{ev.robot} lost" + _why(ev.reason)
    if isinstance(ev, InputRejected):
        return f"from {ev.source} on {ev.channel}: {ev.reason}"
    if isinstance(ev, AgentAnswered):
        return f"{ev.source}: {ev.outcome}, {len(ev.proposals)} proposals" + _why(ev.detail)
    if isinstance(ev, MissionEnded):
        return f"tick {ev.tick}: {ev.reason or 'done'}"
    text = msgspec.json.encode(ev).decode()
    return text if len(text) <= 120 else text[:117] + "..."


def _feedback(ev: FeedbackRecorded) -> str:
    parts = [f"{ev.robot} at ({ev.x:.1f}, {ev.y:.1f}) {ev.status.value}, energy {ev.energy:.0f}"]
    if ev.node:
        parts.append(f"on {ev.node} {100 * ev.progress:.0f}%")
    for word, ids in (("started", ev.started), ("completed", ev.completed), ("failed", ev.failed)):
        if ids:
            parts.append(f"{word} {_ids(ids)}")
    if ev.observations:
        parts.append(f"{len(ev.observations)} observations")
    return ", ".join(parts)


def _why(reason: str) -> str:
    return f" ({reason})" if reason else ""


def epoch_range(text: str) -> tuple[int, int]:
    """'A-B', 'A-' or 'A' as an inclusive epoch range; ValueError for anything else."""
    lo, sep, hi = text.partition("-")
    try:
        a = int(lo)
        b = (int(hi) if hi else 2**62) if sep else a
    except ValueError:
        raise ValueError(f"--epochs must be A-B, A- or A (epoch numbers), not {text!r}") from None
    if a < 0 or b < a:
        raise ValueError(f"--epochs {text!r}: need 0 <= A <= B")
    return a, b
