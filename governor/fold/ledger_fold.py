"""Reading a ledger: the one loop every reader runs, from envelopes to events to state.

Every reader of a ledger walks it the same way — the replay layer (rebuild at a version, the independent
auditor, a node's provenance) and each robot peer keeping its verified replica: an envelope must extend the hash
chain from the reader's head, then decode into the event union under the kind its envelope names. The first
envelope that fails either ends the walk; the reader keeps its seq and the reason, and its head stays at the last
good envelope. `EnvelopeReader` is that walk. `LedgerFold` adds the step replay needs: each event is applied with
`evolve` (through one Draft), and an event that does not apply ends the fold the same way. An observer sees the
state just before and just after each event (the auditor judges commitments there). A robot peer does not fold
with `evolve`; it feeds the events to its own projection (peers/robot/robot.py).

The loop lives in the governor, not in replay, because the peers read the ledger too and may import the governor
but not the replay layer (docs/design.md, Layout). The chain is checked a chunk of envelopes at a time (one
`ChainVerifier.extend` per chunk keeps a full replay fast, and a peer hands over each publication's new envelopes
as one run); a reader that decides per envelope whether to pass the next one on reads with ``chunk=1``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from itertools import islice
from typing import Protocol

import msgspec

from governor.errors import BadEnvelope, GovernorError
from governor.events import EVENT_DECODER, EVENT_KIND_OF, Event, decode_event
from governor.fold.draft import Draft
from governor.fold.evolve import apply, declare
from governor.state.state import State, Undeclared
from ledger import GENESIS_HASH, Envelope
from ledger.chain import ChainVerifier

CHUNK = 4096


def decode_envelope(env: Envelope) -> Event:
    """The event in an envelope; BadEnvelope with a one-line reason when the payload is not the event it names."""
    try:
        event = decode_event(env.payload)
    except (msgspec.DecodeError, msgspec.ValidationError) as err:
        raise BadEnvelope(env.seq, _undecodable(env, err)) from None
    kind = EVENT_KIND_OF[type(event)]
    if kind != env.kind:
        raise BadEnvelope(env.seq, _mislabelled(env, kind))
    return event


def _undecodable(env: Envelope, err: Exception) -> str:
    return f"seq {env.seq}: payload is not a known event ({err})"


def _mislabelled(env: Envelope, kind: str) -> str:
    return f"seq {env.seq}: envelope kind {env.kind!r} disagrees with payload {kind!r}"


class EnvelopeReader:
    """Chain-checked decoding of consecutive envelopes from a head; stops at the first bad one."""

    __slots__ = ("verifier", "failure")

    def __init__(self, start_hash: str = GENESIS_HASH, start_seq: int = 0) -> None:
        self.verifier = ChainVerifier(start_hash, start_seq)
        self.failure: tuple[int, str] | None = None

    @property
    def count(self) -> int:
        """Envelopes read so far, counted from genesis (the seq of the next one)."""
        return self.verifier.count

    @property
    def head(self) -> str:
        """Hash of the last good envelope."""
        return self.verifier.head

    def events(self, envelopes: Iterable[Envelope], chunk: int = CHUNK,
               decode: Callable[[Envelope], Event] | None = None) -> Iterator[tuple[Envelope, Event]]:
        """(envelope, event) for each good envelope; at the first bad one set `failure` and stop. `decode`, when
        given, must act as decode_envelope (a peer's shared decoding of the frames it is handed)."""
        verifier, fast, kinds = self.verifier, EVENT_DECODER.decode, EVENT_KIND_OF
        self.failure = None
        blocks = ([env] for env in envelopes) if chunk == 1 else _chunks(envelopes, chunk)
        for block in blocks:
            problem = verifier.extend(block)
            good = block if problem is None else block[: verifier.count - block[0].seq]
            for env in good:
                try:
                    if decode is not None:
                        event = decode(env)
                    else:
                        event = fast(env.payload)
                        kind = kinds[type(event)]
                        if kind != env.kind:
                            self.refuse(env, _mislabelled(env, kind))
                            return
                except BadEnvelope as err:
                    self.refuse(env, str(err))
                    return
                except (msgspec.DecodeError, msgspec.ValidationError) as err:
                    self.refuse(env, _undecodable(env, err))
                    return
                yield env, event
            if problem is not None:
                self.failure = (verifier.count, f"hash chain broken at seq {verifier.count}: {problem}")
                return

    def refuse(self, env: Envelope, reason: str) -> None:
        """Record `env` as the first bad envelope and move the head back to just before it."""
        self.failure = (env.seq, reason)
        self.verifier.reset(env.seq, env.prev_hash)


class FoldObserver(Protocol):
    """Sees the state just before and just after each event of a fold."""

    def before(self, seq: int, event: Event, state: State | Undeclared) -> object: ...

    def after(self, seq: int, event: Event, state: State, before: object) -> None: ...


class LedgerFold:
    """Envelopes → events → `evolve`, from a state at its head; stops at the first envelope that fails."""

    __slots__ = ("reader", "genesis", "draft")

    def __init__(self, state: State | Undeclared, start_hash: str = GENESIS_HASH) -> None:
        self.reader = EnvelopeReader(start_hash, state.version)
        self.genesis = state if isinstance(state, Undeclared) else Undeclared()  # folded from until a declaration
        self.draft = Draft(state) if isinstance(state, State) else None

    @property
    def failure(self) -> tuple[int, str] | None:
        """(seq, reason) of the first envelope that failed, if any."""
        return self.reader.failure

    @property
    def version(self) -> int:
        """Events folded so far, counted from genesis."""
        return self.reader.count

    def run(self, envelopes: Iterable[Envelope], observer: FoldObserver | None = None) -> bool:
        """Fold `envelopes` on; False once an envelope failed (see `failure`)."""
        reader = self.reader
        if reader.failure is not None:
            return False  # the fold ended at a bad envelope; nothing after it folds
        for env, event in reader.events(envelopes):
            draft = self.draft
            now = self.genesis if draft is None else draft.state
            mark = observer.before(env.seq, event, now) if observer is not None else None
            try:
                if draft is None:
                    draft = self.draft = Draft(declare(self.genesis, event))
                else:
                    apply(draft, event)
            except GovernorError as err:
                reader.refuse(env, f"seq {env.seq}: event does not apply: {err}")
                return False
            if observer is not None:
                observer.after(env.seq, event, draft.state, mark)
        return reader.failure is None

    def state(self) -> State | Undeclared:
        """The folded state (after a failed apply the refused event may be half-applied: fold the prefix again)."""
        return self.genesis if self.draft is None else self.draft.freeze()


def _chunks(items: Iterable[Envelope], size: int) -> Iterator[list[Envelope]]:
    it = iter(items)
    while block := list(islice(it, size)):
        yield block
