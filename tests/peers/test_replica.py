"""A robot's verified replica: it holds the frames it was handed and one hash per seq, gives back every envelope
byte for byte, shares the bus's frame bytes with the other in-process robots, and never holds a broken link."""

from __future__ import annotations

import msgspec
import pytest

from governor import keyspace as keys, messages
from governor.events import EpochStarted
from governor.service.journal import Journal
from ledger import Envelope, LedgerBatch, MemoryStore
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.replica import DecodedFrames, Replica
from peers.robot.runner import PeerRunner
from sim2d import generate


def _mission() -> tuple[Journal, str, str]:
    decl = declare(generate("factory", 42), "ours")
    journal = Journal(MemoryStore(), snapshot_every=0)
    journal.append([decl], 0)
    return journal, decl.mission, decl.robots[0].id


def _runner(net: MemoryNetwork, journal: Journal, mission: str, rid: str) -> PeerRunner:
    def serve(request: bytes) -> bytes:
        req = messages.RANGE_REQUEST.decode(request)
        head = journal.store.head()
        stop = head.count if req.stop is None else min(req.stop, head.count)
        events = tuple(journal.store.read(req.start, stop))
        return messages.encode(messages.RangeReply(events=events, head_count=head.count, head_hash=head.hash))

    net.bus().serve(keys.range_key(mission), serve)
    runner = PeerRunner(net.bus(), mission, rid)
    runner._catch_up(None)
    return runner


def test_replica_gives_back_each_envelope_it_verified_byte_for_byte() -> None:
    journal, mission, rid = _mission()
    runner = _runner(MemoryNetwork(), journal, mission, rid)
    batch = journal.append([EpochStarted(epoch=1, tick=0), EpochStarted(epoch=2, tick=5)], 1)
    runner._on_batch(batch.frame)
    held = list(journal.store.read(0, 3))
    assert len(runner.replica) == 3 and runner.head == (3, held[-1].hash)
    for env in held:
        assert runner.replica.envelope(env.seq) == env
        assert msgspec.json.encode(runner.replica.envelope(env.seq)) == msgspec.json.encode(env)
        assert runner.replica.hash(env.seq) == env.hash and runner.replica.identical(env)
    with pytest.raises(IndexError):
        runner.replica.envelope(3)


def test_in_process_robots_share_the_published_frame_instead_of_copying_it() -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    a, b = _runner(net, journal, mission, rid), _runner(net, journal, mission, rid)
    frame = journal.append([EpochStarted(epoch=1, tick=0)], 1).frame
    a._on_batch(frame)
    b._on_batch(frame)
    assert a.replica._frames[-1] is frame and b.replica._frames[-1] is frame
    assert len(a.replica) == len(b.replica) == 2


def test_a_forged_envelope_never_enters_the_replica_and_a_rewritten_epoch_is_not_answered() -> None:
    journal, mission, rid = _mission()
    runner = _runner(MemoryNetwork(), journal, mission, rid)
    good = journal.append([EpochStarted(epoch=1, tick=0)], 1)
    env = good[0]
    forged = msgspec.structs.replace(env, payload=msgspec.Raw(b'{"type":"epoch-started","epoch":9,"tick":0}'))
    runner._on_batch(LedgerBatch([forged]).frame)
    assert len(runner.replica) == 1 and runner.reader.failure is not None
    runner._on_batch(good.frame)
    assert len(runner.replica) == 2 and runner.answered == 1
    runner._on_batch(good.frame)  # re-announced, same hash: answered again with the stored answer
    assert runner.answered == 2
    rewritten = msgspec.structs.replace(env, hash="0" * 64)
    assert not runner.replica.identical(rewritten)
    runner._on_batch(LedgerBatch([rewritten]).frame)
    assert runner.answered == 2


def test_replica_appends_only_the_next_seq() -> None:
    replica = Replica()
    env = Envelope(seq=1, kind="x", log_time=0, payload=msgspec.Raw(b"{}"), prev_hash="0" * 64, hash="1" * 64)
    with pytest.raises(ValueError):
        replica.append(env, b"")


def test_peers_sharing_the_decoding_of_a_frame_still_each_check_the_chain() -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    frames = DecodedFrames()
    a, b = _runner(net, journal, mission, rid), _runner(net, journal, mission, rid)
    a.frames = b.frames = frames
    good = journal.append([EpochStarted(epoch=1, tick=0)], 1)
    forged = LedgerBatch([msgspec.structs.replace(good[0], hash="f" * 64)]).frame
    a._on_batch(forged)
    b._on_batch(forged)
    assert len(a.replica) == len(b.replica) == 1
    assert a.reader.failure is not None and b.reader.failure is not None
    a._on_batch(good.frame)
    b._on_batch(good.frame)
    assert frames.batch(good.frame)[0] is frames.batch(good.frame)[0]
    assert len(a.replica) == len(b.replica) == 2 and a.answered == b.answered == 1
