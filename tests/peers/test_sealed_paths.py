"""Every path by which bytes reach a peer's replica or its answers is sealed — each attack handed to the runner
directly (no bus rule stands in the way), each with its control: the same bytes, with the protection off, visibly
change what the robot does. A protected pass without a failing control would prove nothing.

The paths: a re-announced EpochStarted (answered only when byte for byte the envelope the replica verified), a
publication whose seal is genuine but covers another envelope (refused whole: it cannot even trigger a catch-up),
a catch-up whose first answer is refused (the next answer, then a new query, is tried), and mission discovery
(an unsealed reply names no mission when the peer holds the governor's key)."""

from __future__ import annotations

from collections.abc import Callable

import msgspec
import pytest

from governor import keyspace as keys, messages
from governor.codec import canonical
from governor.events import EpochStarted, MissionEnded, event_kind
from governor.service.journal import Journal
from ledger import Envelope, LedgerBatch, MemoryStore
from ledger.chain import seal_batch
from ledger.envelope import PendingEvent
from ledger.trust import SealVerifier, Signer
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.errors import PeerError
from peers.replica import Replica
from peers.robot.runner import PeerRunner, discover_mission
from sim2d import generate

pytestmark = pytest.mark.timeout(60)

SIGNER = Signer.generate()
Handler = Callable[[bytes], bytes]


def _mission() -> tuple[Journal, str, str]:
    decl = declare(generate("factory", 42), "ours")
    journal = Journal(MemoryStore(), snapshot_every=0)
    journal.append([decl], 0)
    return journal, decl.mission, decl.robots[0].id


def _range_handler(journal: Journal, signer: Signer | None, asked: list[int] | None = None) -> Handler:
    def serve(request: bytes) -> bytes:
        req = messages.RANGE_REQUEST.decode(request)
        if asked is not None:
            asked.append(req.start)
        head = journal.store.head()
        stop = head.count if req.stop is None else min(req.stop, head.count)
        events = tuple(journal.store.read(req.start, stop))
        seal = signer.sign(events[-1].seq, events[-1].hash) if events and signer else None
        return messages.encode(messages.RangeReply(events=events, head_count=head.count, head_hash=head.hash,
                                                   seal=seal))

    return serve


class _Net:
    """A mission on an in-memory bus: the journal, its range queryable, and the robot's published reports."""

    def __init__(self, verifier: SealVerifier | None) -> None:
        self.journal, self.mission, self.rid = _mission()
        self.net = MemoryNetwork()
        self.asked: list[int] = []
        self.net.bus().serve(keys.range_key(self.mission), _range_handler(self.journal, SIGNER, self.asked))
        self.reports: list[messages.Report] = []
        self.net.bus().subscribe(keys.inbound_key(self.mission, self.rid, "feedback"),
                                 lambda _k, p: self.reports.append(messages.REPORT.decode(p)))
        self.runner = PeerRunner(self.net.bus(), self.mission, self.rid, verifier=verifier, catch_up_timeout=0.5)
        self.runner._catch_up(None)

    def sealed_epoch(self, epoch: int, tick: int) -> list[Envelope]:
        batch = self.journal.append([EpochStarted(epoch=epoch, tick=tick)], 1)
        self.runner._on_batch(messages.publication(batch, SIGNER.sign(batch[-1].seq, batch[-1].hash)))
        return list(batch)


def _swapped(env: Envelope, epoch: int, tick: int) -> Envelope:
    """`env` with its payload swapped for another EpochStarted: it still claims env's hash."""
    return msgspec.structs.replace(env, payload=msgspec.Raw(canonical(EpochStarted(epoch=epoch, tick=tick))))


def _hash_only(self: Replica, env: Envelope) -> bool:
    """The re-announcement check as it once was: the hash the envelope claims, nothing else."""
    return 0 <= env.seq < len(self) and self.hash(env.seq) == env.hash


# -- 1. a re-announced envelope ----------------------------------------------------------------------------------


@pytest.mark.parametrize("verifier", [SIGNER.verifier(), None], ids=["sealed", "insecure"])
def test_a_reannounced_epoch_with_a_swapped_payload_is_not_answered(verifier: SealVerifier | None) -> None:
    m = _Net(verifier)
    env = m.sealed_epoch(1, 0)[0]
    assert [r.epoch for r in m.reports] == [1]
    m.runner._on_batch(messages.publication([_swapped(env, 99, 990)], None))
    assert [r.epoch for r in m.reports] == [1] and m.runner.peer is not None
    m.runner._on_batch(messages.publication([env], SIGNER.sign(env.seq, env.hash)))  # the genuine re-announcement
    assert [r.epoch for r in m.reports] == [1, 1]


def test_control_with_the_hash_only_check_the_swapped_epoch_is_answered(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Replica, "identical", _hash_only)
    m = _Net(None)
    env = m.sealed_epoch(1, 0)[0]
    m.runner._on_batch(messages.publication([_swapped(env, 99, 990)], None))
    assert [r.epoch for r in m.reports] == [1, 99]  # the robot stepped its world to the forger's tick and answered


def test_with_the_hash_only_check_the_seal_alone_still_refuses_the_unsigned_frame(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(Replica, "identical", _hash_only)
    m = _Net(SIGNER.verifier())
    env = m.sealed_epoch(1, 0)[0]
    m.runner._on_batch(messages.publication([_swapped(env, 99, 990)], None))
    assert [r.epoch for r in m.reports] == [1] and m.runner.refused == 1


# -- 2. a genuine old seal on a forged frame ---------------------------------------------------------------------


def _gap_frame(m: _Net) -> LedgerBatch:
    """A chain-valid run that starts past the replica's head (it would trigger a catch-up)."""
    head = m.journal.store.head()
    pending = [PendingEvent(event_kind(e), canonical(e), 0)  # type: ignore[arg-type]
               for e in (MissionEnded(epoch=1, tick=0, reason="forged"),)]
    return seal_batch(pending, head.count + 5, "f" * 64)


def test_a_genuine_old_seal_on_a_forged_frame_triggers_no_catch_up() -> None:
    m = _Net(SIGNER.verifier())
    old = m.sealed_epoch(1, 0)[0]
    asked = len(m.asked)
    m.runner._on_batch(messages.publication(_gap_frame(m), SIGNER.sign(old.seq, old.hash)))
    assert len(m.asked) == asked and m.runner.refused == 1


def test_control_without_the_verifier_the_same_frame_makes_the_peer_query() -> None:
    m = _Net(None)
    old = m.sealed_epoch(1, 0)[0]
    asked = len(m.asked)
    m.runner._on_batch(messages.publication(_gap_frame(m), SIGNER.sign(old.seq, old.hash)))
    assert len(m.asked) > asked


def test_a_seal_that_covers_only_part_of_a_frame_refuses_the_whole_frame() -> None:
    m = _Net(SIGNER.verifier())
    real = m.journal.append([EpochStarted(epoch=1, tick=0)], 1)
    seal = SIGNER.sign(real[-1].seq, real[-1].hash)
    head = m.journal.store.head()
    extra = seal_batch([PendingEvent("mission-ended", canonical(MissionEnded(epoch=1, tick=0, reason="x")), 1)],
                       head.count, head.hash)
    m.runner._on_batch(messages.publication(LedgerBatch([*real, *extra]), seal))
    assert len(m.runner.replica) == 1 and m.reports == [] and m.runner.refused == 2
    m.runner._on_batch(messages.publication(real, seal))  # the governor's own frame is taken
    assert len(m.runner.replica) == 2 and [r.epoch for r in m.reports] == [1]


# -- 3. catch-up asks again after a refused answer ---------------------------------------------------------------


def _forged_reply(journal: Journal, start: int) -> bytes:
    """A well-formed, chain-valid RangeReply for the mission from `start`, unsealed: anyone can make one."""
    head = journal.store.head()
    prev = next(iter(journal.store.read(start - 1, start))).hash
    forged = seal_batch([PendingEvent("mission-ended", canonical(MissionEnded(epoch=1, tick=0, reason="forged")), 1)],
                        start, prev)
    return messages.encode(messages.RangeReply(events=tuple(forged), head_count=head.count + 1,
                                               head_hash=forged[-1].hash, seal=None))


@pytest.mark.parametrize("rogue_first", [True, False], ids=["rogue-first", "rogue-second"])
def test_a_forged_range_answer_beside_the_governors_is_skipped_and_the_genuine_one_taken(rogue_first: bool) -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    rogue = net.bus()
    if rogue_first:
        rogue.serve(keys.range_key(mission), lambda _req: _forged_reply(journal, 1))
    net.bus().serve(keys.range_key(mission), _range_handler(journal, SIGNER))
    if not rogue_first:
        rogue.serve(keys.range_key(mission), lambda _req: _forged_reply(journal, 1))
    journal.append([EpochStarted(epoch=1, tick=0)], 1)
    runner = PeerRunner(net.bus(), mission, rid, verifier=SIGNER.verifier(), catch_up_timeout=0.5)
    runner._catch_up(None)
    assert len(runner.replica) == 2 and runner.peer is not None and not runner.peer.ended
    # the bus delivers every queryable's answer in turn: heard first, the rogue's is refused and the next one taken
    assert runner.refused == (1 if rogue_first else 0)


def test_control_without_the_verifier_the_rogue_answer_ends_the_mission_for_the_robot() -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    net.bus().serve(keys.range_key(mission), _range_handler(journal, None))
    runner = PeerRunner(net.bus(), mission, rid, verifier=None, catch_up_timeout=0.5)
    runner._catch_up(None)
    net.queryables.clear()
    net.bus().serve(keys.range_key(mission), lambda _req: _forged_reply(journal, 1))
    runner._catch_up(None)
    assert runner.peer is not None and runner.peer.ended


def test_a_refused_answer_mid_mission_is_asked_again_until_a_sealed_one_comes() -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    genuine = _range_handler(journal, SIGNER)
    calls: list[int] = []

    def flaky(request: bytes) -> bytes:  # the declaration, then one forged answer, then the governor again
        calls.append(1)
        return _forged_reply(journal, 1) if len(calls) == 2 else genuine(request)

    net.bus().serve(keys.range_key(mission), flaky)
    runner = PeerRunner(net.bus(), mission, rid, verifier=SIGNER.verifier(), catch_up_timeout=5.0)
    runner._catch_up(None)
    journal.append([EpochStarted(epoch=1, tick=0)], 1)
    runner._catch_up(None)
    assert len(calls) == 3 and len(runner.replica) == 2 and runner.refused == 1
    assert runner.peer is not None and not runner.peer.ended


def test_a_catch_up_that_only_ever_hears_refused_answers_gives_up_with_a_clear_error() -> None:
    journal, mission, rid = _mission()
    net = MemoryNetwork()
    net.bus().serve(keys.range_key(mission), _range_handler(journal, SIGNER))
    runner = PeerRunner(net.bus(), mission, rid, verifier=SIGNER.verifier(), catch_up_timeout=0.3)
    runner._catch_up(None)
    net.queryables.clear()
    net.bus().serve(keys.range_key(mission), lambda _req: _forged_reply(journal, 1))
    with pytest.raises(PeerError, match="did not answer"):
        runner._catch_up(None)
    assert len(runner.replica) == 1 and runner.refused >= 2  # asked more than once


# -- 4. discovery ------------------------------------------------------------------------------------------------


def _unsealed_declaration() -> tuple[MemoryNetwork, str]:
    """A rogue answering discovery with a chain-valid, unsealed declaration of a mission of its own."""
    journal, mission, _rid = _mission()
    net = MemoryNetwork()
    net.bus().serve(keys.range_key(mission), _range_handler(journal, None))
    return net, mission


def test_discovery_with_the_governor_key_ignores_an_unsealed_declaration() -> None:
    net, _mission_id = _unsealed_declaration()
    with pytest.raises(PeerError, match="no governor answered"):
        discover_mission(net.bus(), timeout=0.5, verifier=SIGNER.verifier())


def test_control_discovery_without_the_key_takes_the_unsealed_declaration() -> None:
    net, mission = _unsealed_declaration()
    assert discover_mission(net.bus(), timeout=0.5) == mission


def test_discovery_with_the_governor_key_finds_a_sealed_declaration() -> None:
    journal, mission, _rid = _mission()
    net = MemoryNetwork()
    net.bus().serve(keys.range_key(mission), _range_handler(journal, SIGNER))
    assert discover_mission(net.bus(), timeout=2.0, verifier=SIGNER.verifier()) == mission
