"""Wire messages between the governor and peers (msgspec JSON). Events travel inside ledger envelopes exactly as
stored, so a peer verifies the hash chain of what it receives: a publication on fb/<m>/ledger is the very
ledger-channel message the store framed (`ledger.LedgerBatch`), plus the governor's seal when it signs. Reports and
proposals travel as typed messages whose sender is known only from the key they arrived on: a robot's Report,
a declared source's SourceAnswer, anyone else's ProposalMessage."""

from __future__ import annotations

from collections.abc import Sequence

import msgspec

from governor.events import FeedbackRecorded
from governor.proposals import Proposal
from ledger import Envelope, encode_batch
from ledger.trust import Seal


class Report(msgspec.Struct, frozen=True, kw_only=True):
    """What one robot sends on fb/<m>/in/<robot>/feedback for one epoch: its feedback and its bids."""

    epoch: int
    feedback: FeedbackRecorded
    bids: tuple[Proposal, ...] = ()


class RangeRequest(msgspec.Struct, frozen=True, kw_only=True):
    """Ask the governor for envelopes [start, stop) (stop None: to the head)."""

    start: int
    stop: int | None = None


class RangeReply(msgspec.Struct, frozen=True, kw_only=True):
    """Envelopes [start, stop) from the governor's ledger; `seal` covers the last of them in a signed mission."""

    events: tuple[Envelope, ...]
    head_count: int
    head_hash: str
    seal: Seal | None = None


class ProposalMessage(msgspec.Struct, frozen=True, kw_only=True):
    """One extra proposal from a participant that is not a declared source (taken if it arrives in time)."""

    epoch: int
    proposal: Proposal


class AgentSaid(msgspec.Struct, frozen=True, kw_only=True):
    """What a model-backed source was told and said for an epoch: the ledger version and the digest of the view it
    was handed (the governor rebuilds that view and refuses the answer as `view-mismatch` when they differ), the raw
    response text (the governor records at most `events.RESPONSE_CAP` characters of it) and how the source's
    client read it (`outcome`: "ok", "not-json", "schema", "oversize", "http-error", "timeout", "error";
    `detail`: one line on why)."""

    version: int
    view_digest: str
    response: str = ""
    outcome: str = "ok"
    detail: str = ""


class SourceAnswer(msgspec.Struct, frozen=True, kw_only=True):
    """A declared proposal source's one answer to an epoch, on fb/<m>/in/<source>/proposal: its proposals for
    that epoch, possibly none ("nothing this epoch"). In lockstep the governor waits for it like a robot's
    report. An agent adds what its model said (`said`, recorded on the ledger as an AgentAnswered event); unset,
    it is not encoded, so a source without a model sends the bytes it always did."""

    epoch: int
    proposals: tuple[Proposal, ...] = ()
    said: AgentSaid | msgspec.UnsetType = msgspec.UNSET


_ENC = msgspec.json.Encoder()
RANGE_REQUEST = msgspec.json.Decoder(RangeRequest)
RANGE_REPLY = msgspec.json.Decoder(RangeReply)
REPORT = msgspec.json.Decoder(Report)
PROPOSAL = msgspec.json.Decoder(ProposalMessage)
SOURCE_ANSWER = msgspec.json.Decoder(SourceAnswer)


def encode(msg: msgspec.Struct) -> bytes:
    return _ENC.encode(msg)


def publication(envelopes: Sequence[Envelope], seal: Seal | None) -> bytes:
    """What the governor publishes on fb/<m>/ledger: the ledger-channel frame the store wrote, unchanged, with the
    seal over its last envelope appended as one more field (`{"events":[...],"seal":{...}}`) when it signs."""
    frame = encode_batch(envelopes)
    if seal is None:
        return frame
    return b"%b,\"seal\":%b}" % (frame[:-1], _ENC.encode(seal))
