"""What the verifier stops: the noisy agent's proposals counted per kind of mistake, from a ledger alone.

The noisy agent (peers.sources.noisy) names each proposal `noisy-e<epoch>-<k>-<kind>-...`, where `kind` is "ok" for a
reasonable proposal or one of `WRONG_KINDS` for a plausible-but-wrong one, each aimed at one predicate of Ω
(`EXPECTED_PREDICATE`). Reading only the recorded events, per kind: `proposed` (ProposalReceived), `rejected` (a
failed VerificationRecorded whose failed predicates include the kind's target predicate), `refused` (any failed
verdict) and `committed` (Committed). With the gate removed (`noisy-agent-unverified`) every verdict passes, so
`committed` there is what the same mistakes do when nothing stops them; the auditor's invalid and lock counts of
that run are their effect on the mission.

`forestboard bench` stores the counts in each noisy row (`noisy_kinds`); the results page prints them
(forestboard.evaluation.noisy_table).
"""

from __future__ import annotations

from collections.abc import Iterable

from governor.events import Committed, Event, ProposalReceived, VerificationRecorded
from governor.fold.ledger_fold import decode_envelope
from ledger import MCAPStore
from peers.sources.noisy import EXPECTED_PREDICATE, WRONG_KINDS, NoisyAgent

KINDS: tuple[str, ...] = ("ok",) + WRONG_KINDS
COUNTS: tuple[str, ...] = ("proposed", "rejected", "refused", "committed")


def kind_of(pid: str) -> str | None:
    """The kind a noisy proposal id carries, or None for an id that is not the noisy agent's."""
    parts = pid.split("-")
    if len(parts) < 4 or parts[0] != NoisyAgent.name or parts[3] not in KINDS:
        return None
    return parts[3]


def noisy_kinds(events: Iterable[Event]) -> dict[str, dict[str, int]]:
    """{kind: {proposed, rejected, refused, committed}} over the events of one ledger (every kind present)."""
    out = {k: dict.fromkeys(COUNTS, 0) for k in KINDS}
    for e in events:
        if isinstance(e, ProposalReceived) and e.proposal.source == NoisyAgent.name:
            kind = kind_of(e.proposal.id)
            if kind is not None:
                out[kind]["proposed"] += 1
        elif isinstance(e, VerificationRecorded) and e.source == NoisyAgent.name and not e.verdict.ok:
            kind = kind_of(e.verdict.proposal)
            if kind is not None:
                out[kind]["refused"] += 1
                if EXPECTED_PREDICATE.get(kind) in e.verdict.failed():
                    out[kind]["rejected"] += 1
        elif isinstance(e, Committed) and e.source == NoisyAgent.name:
            kind = kind_of(e.proposal)
            if kind is not None:
                out[kind]["committed"] += 1
    return out


def ledger_kinds(path: str) -> dict[str, dict[str, int]]:
    """`noisy_kinds` of the ledger file at `path` (its verified prefix)."""
    with MCAPStore.open(path, "r") as store:
        return noisy_kinds(decode_envelope(env) for env in store.read())
