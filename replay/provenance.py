"""Provenance of one node: every event on the ledger that touched it — its declaration, grounding, the proposals
that named it, the verdicts on them, commits, transitions, repairs and blocks — in ledger order. The blackboard
keeps only live records; this is where their history is read back."""

from __future__ import annotations

import msgspec

from governor.events import (
    BranchBlocked,
    Committed,
    Event,
    FeedbackRecorded,
    MissionDeclared,
    NodeGrounded,
    NodeTransitioned,
    ProposalReceived,
    RepairScoped,
    VerificationRecorded,
)
from governor.fold.ledger_fold import EnvelopeReader
from governor.proposals import delta_nodes
from ledger import LedgerStore


class HistoryItem(msgspec.Struct, kw_only=True):
    seq: int
    kind: str
    summary: str


def touched_nodes(event: Event) -> set[str]:
    """The node ids an event mentions."""
    match event:
        case MissionDeclared():
            return {n.id for n in event.nodes}
        case NodeTransitioned():
            return {event.node}
        case NodeGrounded():
            return {event.node} | {n.id for n in event.expansion}
        case ProposalReceived():
            p = event.proposal
            return set(p.scope) | delta_nodes(p.delta_f, p.delta_b)
        case VerificationRecorded():
            return set(event.nodes)
        case Committed():
            return delta_nodes(event.delta_f, event.delta_b)
        case RepairScoped():
            return set(event.scope) | set(event.disturbed)
        case BranchBlocked():
            return set(event.nodes)
        case FeedbackRecorded():
            return {event.node} if event.node else set()
    return set()


def _summary(event: Event, node: str) -> str:
    match event:
        case MissionDeclared():
            spec = next(n for n in event.nodes if n.id == node)
            return f"declared in tree {spec.tree!r}, {'grounded' if spec.attrs else 'ungrounded'}, preds {list(spec.preds)}"
        case NodeTransitioned():
            return f"{event.trigger.value} at tick {event.tick}" + (f" by {event.robot}" if event.robot else "") + (
                f" ({event.reason})" if event.reason else ""
            )
        case NodeGrounded():
            return "grounded" if event.node == node else f"revealed by grounding {event.node}"
        case ProposalReceived():
            p = event.proposal
            return f"proposal {p.id} ({p.kind.value}) from {p.source}, coalition {list(p.coalition)}, cost {p.cost:g}"
        case VerificationRecorded():
            v = event.verdict
            failed = [f"{c.predicate}: {c.reason}" for c in v.checks if not c.ok]
            return f"verdict on {v.proposal}: " + ("accepted" if v.ok else "rejected (" + "; ".join(failed) + ")")
        case Committed():
            return f"committed {event.proposal} ({event.proposal_kind.value}) coalition {list(event.coalition)}"
        case RepairScoped():
            return f"in repair {event.repair} scope" + (" (disturbed)" if node in event.disturbed else "")
        case BranchBlocked():
            return f"blocked by repair {event.repair}: {event.reason}"
        case FeedbackRecorded():
            return f"{event.robot} reports {event.status}, progress {event.progress:.2f}"
    return type(event).__name__


def node_history(store: LedgerStore, node: str, to: int | None = None) -> list[HistoryItem]:
    """Every event up to version `to` that touched `node` (stops quietly at the first envelope that is not a good
    link of the chain or does not decode)."""
    return [
        HistoryItem(seq=env.seq, kind=env.kind, summary=_summary(event, node))
        for env, event in EnvelopeReader().events(store.read(0, to))
        if node in touched_nodes(event)
    ]
