"""The single writer's path from events to the ledger: encode canonically, append conditionally on the head this
writer last saw, fold into the live state with the same `evolve` replay uses, and store a snapshot every N events.

An event is folded *before* it is appended, so an event that does not apply never reaches the ledger; it is
appended before the live state advances, so a crash between the two loses nothing that was acknowledged. The
store is handed in (memory or MCAP file): the governor core never opens a file or reads a clock itself;
`log_time` comes from simulation ticks, which keeps ledgers byte-identical across runs. The frontier the open
epoch offered is read back from its EpochStarted (`opening_frontier`) rather than kept beside the state, so a
resumed journal knows it too.

`ledger_schema()` is the JSON schema a ledger file's event channel carries so other tools see every event kind's
real fields: generated from the event Structs by `msgspec.json.schema`, handed to the store when the file is created
(`MCAPStore.create(path, batch_schema=ledger_schema())`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import msgspec

from governor.codec import canonical
from governor.errors import UndeclaredMission, VersionMismatch
from governor.events import AnyEvent, EpochStarted, Event, decode_event, event_kind
from governor.fold.evolve import fold, initial_state
from governor.state.state import State, Undeclared, digest_of, state_bytes
from ledger import LedgerBatch, LedgerStore, PendingEvent, Snapshot, batch_schema


class Journal:
    """Appends events to a store and keeps the folded state of everything appended."""

    def __init__(self, store: LedgerStore, state: State | None = None, *, snapshot_every: int = 1000) -> None:
        self.store = store
        self.state: State | Undeclared = state if state is not None else initial_state()
        self.head = store.head().hash
        self.snapshot_every = snapshot_every
        self._opening: tuple[int, tuple[str, ...]] = (-1, ())  # (epoch version, its EpochStarted's frontier)
        if self.state.version != store.head().count:
            raise VersionMismatch("state", store.head().count, self.state.version)

    def append(self, events: Sequence[Event], log_time: int) -> LedgerBatch:
        """Fold, then durably append `events` as one batch; the live state advances only once they are stored."""
        return self.commit(events, fold(self.state, events), log_time)

    @property
    def declared(self) -> State:
        """The folded state of the declared mission (UndeclaredMission while the ledger declares none)."""
        state = self.state
        if isinstance(state, Undeclared):
            raise UndeclaredMission("journal", "no mission declared yet")
        return state

    def commit(self, events: Sequence[Event], state_after: State | Undeclared, log_time: int) -> LedgerBatch:
        """Append events the caller already folded (the decision cycle's Draft): `state_after` must be
        fold(self.state, events); its version is checked, its contents are trusted. Returns the sealed batch with
        the bytes the store framed, which is what the governor publishes."""
        if state_after.version != self.state.version + len(events):
            raise VersionMismatch("state_after", self.state.version + len(events), state_after.version)
        if not events:
            return LedgerBatch(())
        pending = [PendingEvent(event_kind(e), canonical(e), log_time) for e in events]
        sealed = self.store.append(pending, self.head)
        self.head = sealed[-1].hash
        old_version = self.state.version
        self.state = state_after
        every = self.snapshot_every
        if every > 0 and state_after.version // every > old_version // every:
            self.snapshot()
        return sealed

    def opening_frontier(self) -> tuple[str, ...]:
        """The frontier the open epoch's EpochStarted offered (read from the store once per epoch)."""
        at = self.declared.clock.epoch_version
        if self._opening[0] != at:
            envs = list(self.store.read(at - 1, at)) if at > 0 else []
            opening = decode_event(bytes(envs[0].payload)) if envs else None
            self._opening = (at, opening.frontier if isinstance(opening, EpochStarted) else ())
        return self._opening[1]

    def snapshot(self) -> Snapshot:
        """Store a snapshot of the current state (UndeclaredMission before the declaration)."""
        state = self.declared
        encoded = state_bytes(state)  # encoded once: the digest is of these very bytes
        snap = Snapshot(
            version=state.version,
            head_hash=self.head,
            state_digest=digest_of(encoded),
            state=msgspec.Raw(encoded),
        )
        self.store.put_snapshot(snap)
        return snap


def ledger_schema() -> bytes:
    """The ledger channel's JSON schema (draft 2020-12): each event's payload is one of the event kinds, as
    `msgspec.json.schema` describes the event Structs (its OpenAPI-only `discriminator`, on the event union and on
    the observation union, left out: `kind` is already an `enum` in each kind's schema)."""
    generated = msgspec.json.schema(AnyEvent)
    return batch_schema({"anyOf": generated["anyOf"]}, _without_discriminator(generated["$defs"]))


def _without_discriminator(node: Any) -> Any:
    """A JSON schema tree with every `discriminator` key removed."""
    if isinstance(node, dict):
        return {k: _without_discriminator(v) for k, v in node.items() if k != "discriminator"}
    if isinstance(node, list):
        return [_without_discriminator(v) for v in node]
    return node
