"""Facts read straight off a ledger's envelopes, without folding it: events per kind, the simulated time span, the
version at which an epoch ended, the proposals received and rejected, and why the mission ended. `forestboard info` and `audit --epoch`
use them; the chain itself is verified by whoever opened the store (the CLI opens with the full verifying scan)."""

from __future__ import annotations

from collections import Counter

import msgspec

from governor.events import Forked, decode_event
from ledger import LedgerStore


class _EpochMark(msgspec.Struct):
    epoch: int
    commits: int = 0
    rejections: int = 0


class _Ended(msgspec.Struct):
    reason: str = ""


class _Verdict(msgspec.Struct):
    ok: bool


class _Verification(msgspec.Struct):
    verdict: _Verdict


_EPOCH = msgspec.json.Decoder(_EpochMark)
_VERIFICATION = msgspec.json.Decoder(_Verification)
_ENDED = msgspec.json.Decoder(_Ended)


class LedgerFacts(msgspec.Struct, kw_only=True):
    """What one pass over the envelopes of a store finds."""

    events: int = 0
    kinds: dict[str, int] = {}
    first_log_time: int | None = None
    last_log_time: int | None = None
    epochs_ended: int = 0
    verdicts: int = 0
    proposals_rejected: int = 0
    ended_reason: str | None = None  # why the mission ended (its mission-ended event), None when it did not


def ledger_facts(store: LedgerStore, to: int | None = None) -> LedgerFacts:
    """Events per kind, first and last log time, epochs ended and verdicts (accepted / rejected) up to `to`."""
    kinds: Counter[str] = Counter()
    facts = LedgerFacts()
    for env in store.read(0, to):
        kinds[env.kind] += 1
        if facts.first_log_time is None:
            facts.first_log_time = env.log_time
        facts.last_log_time = env.log_time
        if env.kind == "verification":
            facts.verdicts += 1
            try:
                facts.proposals_rejected += not _VERIFICATION.decode(env.payload).verdict.ok
            except (msgspec.DecodeError, msgspec.ValidationError):
                pass
        elif env.kind == "mission-ended":
            try:
                facts.ended_reason = _ENDED.decode(env.payload).reason or "ended"
            except (msgspec.DecodeError, msgspec.ValidationError):
                facts.ended_reason = "ended"
    facts.events = sum(kinds.values())
    facts.kinds = dict(sorted(kinds.items()))
    facts.epochs_ended = kinds.get("epoch-ended", 0)
    return facts


def epoch_end_version(store: LedgerStore, epoch: int) -> int | None:
    """The version just after the event that ended epoch `epoch` (the state at the end of that epoch); None when
    the ledger holds no such event."""
    for env in store.read():
        if env.kind != "epoch-ended":
            continue
        try:
            mark = _EPOCH.decode(env.payload)
        except (msgspec.DecodeError, msgspec.ValidationError):
            continue
        if mark.epoch == epoch:
            return env.seq + 1
    return None


def forks_of(store: LedgerStore, to: int | None = None) -> list[tuple[int, Forked]]:
    """The `forked` events of the first `to` events (seq, event): where this mission left the ones it was forked
    from, oldest first (a fork of a fork holds two). Undecodable ones are left to the fold to refuse."""
    out: list[tuple[int, Forked]] = []
    for env in store.read(0, to):
        if env.kind == "forked":
            try:
                event = decode_event(env.payload)
            except (msgspec.DecodeError, msgspec.ValidationError):
                continue
            if isinstance(event, Forked):
                out.append((env.seq, event))
    return out


def fork_records(store: LedgerStore, to: int | None = None) -> list[dict[str, object]]:
    """What `info`, `replay` and `audit` say of where a forked ledger comes from: one record per `forked` event."""
    return [{"seq": seq, "epoch": f.epoch, "origin": f.origin, "origin_head": f.origin_head,
             "origin_events": f.origin_events, "origin_method": f.origin_method, "method": f.method,
             "change": f.change} for seq, f in forks_of(store, to)]


def fork_line(r: dict[str, object]) -> str:
    """One fork record in words."""
    return (f"forked from {r['origin'] or 'a recorded mission'} at epoch {r['epoch']} (its first {r['origin_events']} "
            f"events, head {str(r['origin_head'])[:16]}...): {r['change']}")
