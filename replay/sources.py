"""Per-source accounting from the ledger alone: who proposed what, what was committed, what the verifier refused
and why — and one proposal explained.

`accounts(events)` gives, per proposal source (robots, declared sources, the governor's own surveys): `proposed`
(distinct proposal ids received or judged), `committed`, `rejected` ({predicate: proposals whose last verdict
failed it}; a proposal failing several predicates counts under each), `unjudged` (received in a repair epoch,
never verified), `refused_inputs` (InputRejected records in its name) and, for an agent, `answers` ({outcome:
epochs}). `explain(events, pid)` tells one proposal's story: its claims, each predicate's verdict and reason,
whether it was committed, what was committed instead on the nodes it was about in that epoch, and, if an agent
made it, what the model said. Both read events only: no model, no state fold."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import msgspec

from governor.events import (
    AgentAnswered,
    Committed,
    Event,
    InputRejected,
    ProposalReceived,
    VerificationRecorded,
)
from governor.proposals import Proposal, Verdict, nodes_of, written_nodes

EXCERPT = 400  # characters of a model's response `explain` shows


def accounts(events: Iterable[Event]) -> dict[str, dict[str, Any]]:
    """{source: {"proposed", "committed", "rejected": {predicate: n}, "unjudged", "refused_inputs", "answers"}}."""
    proposed: dict[str, set[str]] = {}
    last: dict[str, Verdict] = {}
    source_of: dict[str, str] = {}
    committed: dict[str, set[str]] = {}
    refused: dict[str, int] = {}
    answers: dict[str, dict[str, int]] = {}
    for e in events:
        if isinstance(e, ProposalReceived):
            source_of.setdefault(e.proposal.id, e.proposal.source)
            proposed.setdefault(e.proposal.source, set()).add(e.proposal.id)
        elif isinstance(e, VerificationRecorded):
            source_of.setdefault(e.verdict.proposal, e.source)
            proposed.setdefault(e.source, set()).add(e.verdict.proposal)
            last[e.verdict.proposal] = e.verdict
        elif isinstance(e, Committed):
            committed.setdefault(e.source, set()).add(e.proposal)
        elif isinstance(e, InputRejected):
            refused[e.source] = refused.get(e.source, 0) + 1
        elif isinstance(e, AgentAnswered):
            outcomes = answers.setdefault(e.source, {})
            outcomes[e.outcome] = outcomes.get(e.outcome, 0) + 1
    out: dict[str, dict[str, Any]] = {}
    for src in sorted(set(proposed) | set(committed) | set(answers)):
        ids, done = proposed.get(src, set()), committed.get(src, set())
        rejected: dict[str, int] = {}
        unjudged = 0
        for pid in ids - done:
            verdict = last.get(pid)
            if verdict is None:
                unjudged += 1
                continue
            for pred in verdict.failed():
                rejected[pred] = rejected.get(pred, 0) + 1
        out[src] = {"proposed": len(ids | done), "committed": len(done), "rejected": dict(sorted(rejected.items())),
                    "unjudged": unjudged, "refused_inputs": refused.get(src, 0)}
        if src in answers:
            out[src]["answers"] = dict(sorted(answers[src].items()))
    return out


def explain(events: Iterable[Event], pid: str) -> dict[str, Any] | None:
    """One proposal's story (see the module docstring), or None when the ledger holds no proposal `pid`."""
    proposal: Proposal | None = None
    epoch: int | None = None
    verdicts: list[dict[str, Any]] = []
    commit: Committed | None = None
    by_epoch: dict[int, list[Committed]] = {}
    said: AgentAnswered | None = None
    for e in events:
        if isinstance(e, ProposalReceived) and e.proposal.id == pid and proposal is None:
            proposal, epoch = e.proposal, e.epoch
        elif isinstance(e, VerificationRecorded) and e.verdict.proposal == pid:
            epoch = e.epoch if epoch is None else epoch
            verdicts.append({"epoch": e.epoch, "ok": e.verdict.ok,
                             "checks": [{"predicate": c.predicate, "ok": c.ok, "reason": c.reason}
                                        for c in e.verdict.checks]})
        elif isinstance(e, Committed):
            by_epoch.setdefault(e.epoch, []).append(e)
            if e.proposal == pid:
                commit = e
        elif isinstance(e, AgentAnswered) and pid in e.proposals:
            said = e
    if proposal is None and not verdicts and commit is None:
        return None
    about = set(nodes_of(proposal)) if proposal is not None else set()
    instead = [{"proposal": c.proposal, "source": c.source, "kind": c.proposal_kind.value,
                "nodes": sorted(written_nodes(c.delta_f, c.delta_b) & about)}
               for c in by_epoch.get(epoch if epoch is not None else -1, [])
               if c.proposal != pid and written_nodes(c.delta_f, c.delta_b) & about]
    out: dict[str, Any] = {"id": pid, "epoch": epoch, "committed": commit is not None, "verdicts": verdicts,
                           "instead": instead}
    if proposal is not None:
        out.update(source=proposal.source, kind=proposal.kind.value, version=proposal.version,
                   scope=list(proposal.scope), coalition=list(proposal.coalition), rationale=proposal.rationale,
                   claims=msgspec.to_builtins(proposal.claims))
    if said is not None:
        out["said"] = {"epoch": said.epoch, "outcome": said.outcome, "detail": said.detail,
                       "view_digest": said.view_digest, "truncated": said.truncated,
                       "response": said.response[:EXCERPT]}
    return out


def explain_lines(story: dict[str, Any]) -> list[str]:
    """`explain`'s story as text lines."""
    lines = [f"proposal {story['id']} from {story.get('source', '?')} ({story.get('kind', '?')}), epoch "
             f"{story['epoch']}: {'COMMITTED' if story['committed'] else 'not committed'}"]
    if story.get("rationale"):
        lines.append(f"  rationale: {story['rationale']}")
    for c in story.get("claims", []):
        lines.append(f"  claim: {c['robot']} drives {len(c['path'])} cells, energy {c['energy']:.2f}, "
                     f"{c['ticks']} ticks, work energy {c['exec_energy']:.2f}")
    for v in story["verdicts"]:
        lines.append(f"  verdict (epoch {v['epoch']}): {'valid' if v['ok'] else 'REJECTED'}")
        lines += [f"    {c['predicate']:<5} {'ok' if c['ok'] else 'FAIL'}  {c['reason']}".rstrip() for c in v["checks"]]
    if not story["verdicts"]:
        lines.append("  never verified (received in a repair epoch)")
    for c in story["instead"]:
        lines.append(f"  committed instead: {c['proposal']} from {c['source']} ({c['kind']}) on {', '.join(c['nodes'])}")
    said = story.get("said")
    if said is not None:
        lines.append(f"  the model said (epoch {said['epoch']}, {said['outcome']}"
                     f"{': ' + said['detail'] if said['detail'] else ''}): {said['response'][:160]}")
    return lines
