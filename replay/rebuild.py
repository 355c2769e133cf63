"""Rebuild (F_v, B_v) at any version v of a ledger: the newest trusted snapshot at or before v, then a fold of the
events after it (eventsourcing's replay: snapshot ≤ v, then events in (snapshot, v]).

Snapshots are caches, never trusted: one is used only if its state decodes, its digest recomputes to the digest it
names, its version matches, and the chain from its head hash verifies up to v. Anything else is ignored and
reported, and the rebuild falls back to an earlier snapshot or to the full fold. An event that does not decode into
the event union, carries a kind that disagrees with its payload, or does not apply to the state (evolve refuses it)
makes the ledger invalid from that seq on, exactly like a broken hash. The fold is `governor.fold.ledger_fold`'s, the one
loop every reader of a ledger runs."""

from __future__ import annotations

import hashlib

import msgspec

from governor.fold.evolve import initial_state
from governor.fold.ledger_fold import LedgerFold
from governor.state.state import State, Undeclared, decode_state, state_digest
from ledger import GENESIS_HASH, LedgerStore, Snapshot
from replay.errors import VersionOutOfRange


class Rebuilt(msgspec.Struct, kw_only=True):
    """The outcome of a rebuild: the state at `version` (or the last good version before damage; Undeclared at 0)."""

    state: State | Undeclared
    version: int
    head_hash: str
    state_digest: str
    valid: bool
    first_bad_seq: int | None = None
    reason: str | None = None
    snapshot_used: int | None = None
    snapshots_ignored: list[str] = []


def rebuild(store: LedgerStore, to: int | None = None, *, use_snapshots: bool = True) -> Rebuilt:
    """The state at version `to` (default: the head). Raises VersionOutOfRange for a version outside the ledger."""
    count = store.head().count
    target = count if to is None else to
    if not 0 <= target <= count:
        raise VersionOutOfRange(target, count)
    ignored: list[str] = []
    if use_snapshots:
        bound = target
        while True:
            snap = store.snapshot_at_or_before(bound)
            if snap is None:
                break
            trusted, why = _trust(snap)
            if trusted is not None:
                result = _fold_range(store, trusted, snap.head_hash, snap.version, target, ignored)
                if result is not None:
                    result.snapshot_used = snap.version
                    return result
                ignored.append(f"snapshot at version {snap.version}: chain after it does not verify")
            else:
                ignored.append(f"snapshot at version {snap.version}: {why}")
            if snap.version == 0:
                break
            bound = snap.version - 1
    result = _fold_range(store, initial_state(), GENESIS_HASH, 0, target, ignored, final=True)
    assert result is not None
    return result


def _trust(snap: Snapshot) -> tuple[State | None, str]:
    """A snapshot's state if its bytes hash to the digest it records and decode to the version it claims.
    Snapshot bytes are the canonical encoding, so hashing them is the digest check (no re-encoding)."""
    raw = bytes(snap.state)
    actual = hashlib.sha256(raw).hexdigest()
    if actual != snap.state_digest:
        return None, f"digest {actual[:12]}… disagrees with recorded {snap.state_digest[:12]}…"
    try:
        state = decode_state(raw)
    except (msgspec.DecodeError, msgspec.ValidationError) as err:
        return None, f"state does not decode ({err})"
    if state.version != snap.version:
        return None, f"state is at version {state.version}, snapshot claims {snap.version}"
    return state, ""


def _fold_range(
    store: LedgerStore,
    state: State | Undeclared,
    start_hash: str,
    start: int,
    stop: int,
    ignored: list[str],
    final: bool = False,
) -> Rebuilt | None:
    """Fold [start, stop) onto `state`. When the range is damaged: None for a snapshot path (caller falls back),
    an invalid Rebuilt at the last good version for the full fold."""
    fold = LedgerFold(state, start_hash)
    fold.run(store.read(start, stop))
    bad = fold.failure
    if bad is not None and not final:
        return None
    if bad is not None:
        # the refused event may be half-applied in the draft: fold the good prefix again
        fold = LedgerFold(state, start_hash)
        fold.run(store.read(start, bad[0]))
    reached = fold.state()
    if bad is None and reached.version == stop:
        return Rebuilt(
            state=reached,
            version=stop,
            head_hash=fold.reader.head,
            state_digest=state_digest(reached),
            valid=True,
            snapshots_ignored=ignored,
        )
    if not final:
        return None
    seq, reason = bad if bad is not None else (reached.version, f"ledger ends at {reached.version} events")
    return Rebuilt(
        state=reached,
        version=reached.version,
        head_hash=fold.reader.head,
        state_digest=state_digest(reached),
        valid=False,
        first_bad_seq=seq,
        reason=reason,
        snapshots_ignored=ignored,
    )
