"""A peer that holds the governor's public key takes only what the governor sealed: an unsigned, wrongly signed or
seal-mismatched publication or range reply — handed to the runner directly, so no bus rule stands in the way —
is refused whole, counted, and leaves the replica and the peer's answers untouched; a correctly sealed one is
taken. The forged envelopes here are chain-valid: the chain alone would accept them."""

from __future__ import annotations

from governor import keyspace as keys, messages
from governor.codec import canonical
from governor.events import EpochStarted, MissionEnded, event_kind
from governor.service.journal import Journal
from ledger import LedgerBatch, MemoryStore
from ledger.chain import seal_batch
from ledger.envelope import PendingEvent
from ledger.trust import Seal, Signer
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.robot.runner import PeerRunner
from sim2d import generate

SIGNER = Signer.generate()


def _mission() -> tuple[Journal, str, str]:
    decl = declare(generate("factory", 42), "ours")
    journal = Journal(MemoryStore(), snapshot_every=0)
    journal.append([decl], 0)
    return journal, decl.mission, decl.robots[0].id


def _serve(net: MemoryNetwork, journal: Journal, mission: str, signer: Signer | None) -> None:
    def serve(request: bytes) -> bytes:
        req = messages.RANGE_REQUEST.decode(request)
        head = journal.store.head()
        stop = head.count if req.stop is None else min(req.stop, head.count)
        events = tuple(journal.store.read(req.start, stop))
        seal = signer.sign(events[-1].seq, events[-1].hash) if events and signer else None
        return messages.encode(messages.RangeReply(events=events, head_count=head.count, head_hash=head.hash,
                                                   seal=seal))

    net.bus().serve(keys.range_key(mission), serve)


def _runner(signer_of_range: Signer | None = SIGNER) -> tuple[PeerRunner, Journal, str]:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    _serve(net, journal, mission, signer_of_range)
    runner = PeerRunner(net.bus(), mission, rid, verifier=SIGNER.verifier(), catch_up_timeout=0.5)
    return runner, journal, mission


def _forge(journal: Journal, *events: object) -> LedgerBatch:
    """Envelopes that extend the journal's chain correctly, sealed by anyone (no key needed for that)."""
    head = journal.store.head()
    pending = [PendingEvent(event_kind(e), canonical(e), 0) for e in events]  # type: ignore[arg-type]
    return seal_batch(pending, head.count, head.hash)


def test_a_sealed_publication_is_taken_and_answered() -> None:
    runner, journal, _m = _runner()
    runner._catch_up(None)
    assert len(runner.replica) == 1 and runner.peer is not None
    batch = journal.append([EpochStarted(epoch=1, tick=0)], 1)
    runner._on_batch(messages.publication(batch, SIGNER.sign(batch[-1].seq, batch[-1].hash)))
    assert len(runner.replica) == 2 and runner.answered == 1 and runner.refused == 0


def test_an_unsigned_chain_valid_envelope_is_refused_and_does_not_end_the_mission() -> None:
    runner, journal, _m = _runner()
    runner._catch_up(None)
    forged = _forge(journal, MissionEnded(epoch=1, tick=0, reason="forged"))
    runner._on_batch(messages.publication(forged, None))
    assert len(runner.replica) == 1 and runner.refused == 1
    assert runner.peer is not None and not runner.peer.ended


def test_a_seal_by_another_key_is_refused() -> None:
    runner, journal, _m = _runner()
    runner._catch_up(None)
    forged = _forge(journal, MissionEnded(epoch=1, tick=0, reason="forged"))
    other = Signer.generate().sign(forged[-1].seq, forged[-1].hash)
    runner._on_batch(messages.publication(forged, other))
    assert len(runner.replica) == 1 and runner.refused == 1 and not runner.peer.ended  # type: ignore[union-attr]


def test_a_real_seal_replayed_onto_forged_envelopes_is_refused_and_the_replica_rolled_back() -> None:
    runner, journal, _m = _runner()
    runner._catch_up(None)
    real = journal.append([EpochStarted(epoch=1, tick=0), EpochStarted(epoch=2, tick=5)], 1)
    seal = SIGNER.sign(real[-1].seq, real[-1].hash)
    # a chain-valid forgery of the same length: the governor's seal names another hash at that seq
    fake_head = journal.store.read(0, 1)
    forged = seal_batch([PendingEvent("epoch-started", canonical(EpochStarted(epoch=7, tick=0)), 1),
                         PendingEvent("mission-ended", canonical(MissionEnded(epoch=1, tick=0, reason="x")), 1)],
                        1, next(iter(fake_head)).hash)
    runner._on_batch(messages.publication(forged, seal))
    assert len(runner.replica) == 1 and runner.refused == 2 and runner.answered == 0
    runner._on_batch(messages.publication(real, seal))  # the real batch is then taken from the same head
    assert len(runner.replica) == 3 and runner.answered == 2  # one answer per EpochStarted


def test_a_frame_whose_seal_covers_only_a_prefix_is_refused_whole() -> None:
    runner, journal, _m = _runner()
    runner._catch_up(None)
    real = journal.append([EpochStarted(epoch=1, tick=0)], 1)
    seal = SIGNER.sign(real[-1].seq, real[-1].hash)
    extra = _forge(journal, MissionEnded(epoch=1, tick=0, reason="appended by someone else"))
    both = LedgerBatch([*real, *extra])
    runner._on_batch(messages.publication(both, seal))  # the seal does not cover the frame's last envelope
    assert len(runner.replica) == 1 and runner.refused == 2 and not runner.peer.ended  # type: ignore[union-attr]
    runner._on_batch(messages.publication(real, seal))
    assert len(runner.replica) == 2


def test_an_unsigned_range_reply_is_refused_so_the_peer_never_learns_a_mission() -> None:
    runner, _journal, _m = _runner(signer_of_range=None)
    try:
        runner._catch_up(None)
    except Exception as err:  # the catch-up gives up: no sealed reply ever came
        assert "did not answer" in str(err)
    assert runner.peer is None and len(runner.replica) == 0 and runner.refused >= 1


def test_a_seal_travels_with_the_publication_without_changing_the_frame() -> None:
    journal, _m, _r = _mission()
    batch = journal.append([EpochStarted(epoch=1, tick=0)], 1)
    seal = SIGNER.sign(batch[-1].seq, batch[-1].hash)
    raw = messages.publication(batch, seal)
    assert raw.startswith(batch.frame[:-1]) and messages.publication(batch, None) == batch.frame
    from peers.replica import DecodedFrames

    got, got_seal = DecodedFrames().batch(raw)
    assert got.events == batch.events and got_seal == seal and isinstance(got_seal, Seal)
