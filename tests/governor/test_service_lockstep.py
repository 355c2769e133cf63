"""Lockstep that load cannot change, over the in-memory bus (no network): declared proposal sources take part in
the barrier, rejected inputs are recorded in a canonical order whatever order they arrived in, and the input
queue is bounded per source with the overflow on the ledger. Each mission is the factory seed-42 scenario with
robot peers in threads; a rogue publishes from inside the EpochStarted delivery, so its inputs land in that
epoch."""

from __future__ import annotations

import random
import threading
import time
from collections.abc import Callable
from typing import Any

import msgspec
import pytest

from forestboard.app.methods import method
from governor import keyspace as keys, messages
from governor.errors import BadConfiguration
from governor.events import EpochStarted, InputRejected, MissionEnded, ProposalReceived, decode_event
from governor.service.inbox import QUEUE_BOUND, REJECTS_RECORDED, InputQueue, Rejections
from governor.service.journal import Journal
from governor.proposals import Proposal, ProposalKind
from governor.service.service import GovernorService
from ledger import MemoryStore, decode_batch
from ledger.trust import Signer
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.errors import PeerError
from peers.robot.runner import PeerRunner
from peers.sources.source import SourceRunner, SourceView
from sim2d import generate

Wire = Callable[[MemoryNetwork, str], None]


def run_mission(*, sources: tuple[str, ...] = (), runners: dict[str, Callable[..., Any]] | None = None,
                wire: Wire | None = None, grace: float = 2.0, answer_timeout: float = 60.0,
                signer: Signer | None = None, join_timeout: float = 30.0,
                keep: list[MemoryStore] | None = None) -> list[Any]:
    """One lockstep factory-42 mission over the in-memory bus; `runners` make the sources' runners from
    (bus, mission). The envelopes of the ledger."""
    scn = generate("factory", 42)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta, sources=sources)
    store = MemoryStore()
    if keep is not None:
        keep.append(store)
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    service = GovernorService(net.bus(), journal, meth.cycle(42), answer_timeout=answer_timeout, grace=grace,
                              join_timeout=join_timeout, signer=signer)
    service.start()
    if wire is not None:
        wire(net, decl.mission)
    threads = []
    targets = [PeerRunner(net.bus(), decl.mission, r.id).run for r in decl.robots]
    targets += [make(net.bus(), decl.mission).run for make in (runners or {}).values()]
    def guarded(run: Callable[..., int]) -> None:
        try:
            run(timeout=120)
        except PeerError:
            pass  # a participant that could not join (a test makes one on purpose); the ledger says what happened

    for target in targets:
        t = threading.Thread(target=guarded, args=(target,), daemon=True)
        t.start()
        threads.append(t)
    service.run()
    for t in threads:
        t.join(timeout=30)
    service.close()
    return list(store.read(0, store.head().count))


def evs(envs: list[Any]) -> list[Any]:
    return [decode_event(bytes(e.payload)) for e in envs]


def hashes(envs: list[Any]) -> list[str]:
    return [e.hash for e in envs]


def defer_proposer(source: str, *,
                   delay: Callable[[int], float] = lambda _e: 0.0) -> Callable[[SourceView], list[Proposal]]:
    """A source that proposes to defer the first frontier node every third epoch, after `delay(epoch)` s."""

    def propose(view: SourceView) -> list[Proposal]:
        time.sleep(delay(view.epoch))
        if view.epoch % 3 or not view.frontier:
            return []
        return [Proposal(id=f"{source}-defer-{view.epoch}", kind=ProposalKind.DEFER, source=source,
                         version=view.version, scope=(view.frontier[0],), rationale="test source")]

    return propose


@pytest.fixture(scope="module")
def reference() -> list[Any]:
    return run_mission()


def test_no_declared_source_keeps_the_ledger_of_today(reference: list[Any]) -> None:
    decl = evs(reference[:1])[0]
    assert decl.sources is msgspec.UNSET and b'"sources"' not in bytes(reference[0].payload)
    assert isinstance(evs(reference)[-1], MissionEnded)


def test_a_declared_sources_proposals_enter_the_epoch_and_a_slow_source_is_waited_for() -> None:
    prompt = run_mission(sources=("opt",), runners={"opt": lambda bus, m: SourceRunner(
        bus, m, "opt", defer_proposer("opt"))})
    rng = random.Random(7)
    slow_epochs = {e for e in range(1, 200) if rng.random() < 0.3}
    slow = run_mission(sources=("opt",), grace=0.2, runners={"opt": lambda bus, m: SourceRunner(
        bus, m, "opt", defer_proposer("opt", delay=lambda e: 0.3 if e in slow_epochs else 0.0))})
    received = [e for e in evs(prompt) if isinstance(e, ProposalReceived) and e.proposal.source == "opt"]
    assert received and all(e.proposal.id == f"opt-defer-{e.epoch}" for e in received)
    assert not [e for e in evs(prompt) if isinstance(e, InputRejected)]
    # a source that answers later than the grace period, holding its token, changes nothing
    assert hashes(slow) == hashes(prompt)


def test_a_source_holding_the_governors_key_answers_a_signed_mission_and_refuses_another_key() -> None:
    signer, stranger = Signer.generate(), Signer.generate()
    runners: dict[str, SourceRunner] = {}

    def make(name: str, key: Signer) -> Callable[..., Any]:
        def build(bus: Any, m: str) -> SourceRunner:
            runners[name] = SourceRunner(bus, m, name, defer_proposer(name), verifier=key.verifier(),
                                         catch_up_timeout=3.0)
            return runners[name]
        return build

    envs = run_mission(sources=("opt", "wrongkey"), signer=signer, grace=0.2, join_timeout=2.0,
                       runners={"opt": make("opt", signer), "wrongkey": make("wrongkey", stranger)})
    events = evs(envs)
    assert [e for e in events if isinstance(e, ProposalReceived) and e.proposal.source == "opt"]
    assert runners["opt"].follower.refused == 0 and runners["wrongkey"].follower.refused > 0
    assert runners["wrongkey"].answered == 0  # it never took in an envelope, so it never answered
    missing = [e for e in events if isinstance(e, InputRejected) and e.source == "wrongkey"]
    assert len(missing) == 1 and missing[0].reason.startswith("missing")


def test_a_gone_source_is_not_waited_for_and_is_recorded_once() -> None:
    stop_at = 6

    class Quitter(SourceRunner):
        def answer(self, event: EpochStarted, seq: int) -> None:
            if event.epoch >= stop_at:
                self.follower.ended = True  # leave: the run loop ends and the token goes
                return
            super().answer(event, seq)

    envs = run_mission(sources=("opt",), grace=0.2, runners={"opt": lambda bus, m: Quitter(
        bus, m, "opt", defer_proposer("opt"))})
    events = evs(envs)
    assert isinstance(events[-1], MissionEnded) and events[-1].reason == "all executable nodes completed"
    missing = [e for e in events if isinstance(e, InputRejected) and e.source == "opt"]
    assert len(missing) == 1 and missing[0].reason.startswith("missing: liveliness token gone")
    assert missing[0].epoch >= stop_at


def test_declared_sources_must_be_participant_ids_that_name_no_robot() -> None:
    scn = generate("factory", 42)
    with pytest.raises(ValueError, match="names no robot"):
        declare(scn, "ours", sources=(scn.robots[0].id,))
    with pytest.raises(ValueError, match="participant id"):
        declare(scn, "ours", sources=("a/b",))
    bad = msgspec.structs.replace(declare(scn, "ours"), sources=(scn.robots[0].id,))
    journal = Journal(MemoryStore())
    journal.append([bad], 0)
    with pytest.raises(BadConfiguration, match="name no robot"):
        GovernorService(MemoryNetwork().bus(), journal, method("ours").cycle(42))


def junk(mission: str, epoch: int) -> list[tuple[str, bytes]]:
    """Inputs that are each refused on arrival, more than the per-group cap for two groups."""
    out = [(f"fb/{mission}/in/rogue/feedback", b"\x00garbage %d" % i) for i in range(REJECTS_RECORDED + 7)]
    out += [(f"fb/{mission}/in/rogue/proposal", b"[%d]" % i) for i in range(REJECTS_RECORDED + 3)]
    out += [(f"fb/{mission}/in/ghost{i}/proposal", b"{}") for i in range(5)]
    out += [(f"fb/{mission}/nonsense/{i}", b"{}") for i in range(3)]
    stale = messages.encode(messages.ProposalMessage(epoch=epoch - 1, proposal=Proposal(
        id=f"stale-{epoch}", kind=ProposalKind.DEFER, source="rogue", version=0)))
    return [*out, (f"fb/{mission}/in/rogue/proposal", stale)]


def shuffled_rogue(seed: int, shuffle: bool = True) -> Wire:
    def wire(net: MemoryNetwork, mission: str) -> None:
        bus = net.bus()
        rng = random.Random(seed)

        def on_ledger(_key: str, payload: bytes) -> None:
            for env in decode_batch(payload).events:
                ev = decode_event(bytes(env.payload))
                if isinstance(ev, EpochStarted) and ev.epoch <= 8:
                    inputs = junk(mission, ev.epoch)
                    if shuffle:
                        rng.shuffle(inputs)
                    for key, body in inputs:
                        bus.publish(key.replace("/nonsense/", "/in/x/"), body)

        bus.subscribe(keys.ledger_key(mission), on_ledger)

    return wire


def test_rejections_are_recorded_in_canonical_order_whatever_the_arrival_order() -> None:
    a = run_mission(wire=shuffled_rogue(1))
    b = run_mission(wire=shuffled_rogue(2))
    assert hashes(a) == hashes(b)
    rejected = [e for e in evs(a) if isinstance(e, InputRejected) and e.epoch == 3]
    keys_ = [(e.source, e.channel) for e in rejected]
    assert keys_ == sorted(keys_)
    rogue_fb = [e.reason for e in rejected if (e.source, e.channel) == ("rogue", "feedback")]
    assert len(rogue_fb) == REJECTS_RECORDED + 1 and rogue_fb[-1].startswith("flood: 7 more")
    assert rogue_fb[:-1] == sorted(rogue_fb[:-1])


def test_the_flood_cap_keeps_the_smallest_rejections_of_a_group() -> None:
    reasons = [f"undecodable: {i:03d}" for i in range(40)]
    got = []
    for seed in range(3):
        rng = random.Random(seed)
        order = reasons[:]
        rng.shuffle(order)
        r = Rejections(cap=5)
        for reason in order:
            r.add("s", "proposal", reason)
        r.add("a", "feedback", "stale")
        got.append(r.events(4))
    assert got[0] == got[1] == got[2]
    assert [e.source for e in got[0]] == ["a"] + ["s"] * 6
    assert [e.reason for e in got[0][1:6]] == reasons[:5]
    assert got[0][-1].reason.startswith("flood: 35 more")


def test_the_input_queue_is_bounded_per_source_and_counts_what_it_drops() -> None:
    q = InputQueue("m", ("r01", "opt"), bound=4)
    for i in range(10):
        q.put_input("fb/m/in/r01/feedback", b"%d" % i)
        q.put_input("fb/m/in/stranger/proposal", b"x")  # not a participant: counted under "?"
        q.put_input("junk", b"x")
    q.put_input("fb/m/in/opt/proposal", b"a")
    for i in range(50):
        q.put_alive("fb/m/alive/r01", i % 2 == 0)  # never dropped
    assert q.take_dropped() == {"r01": 6, "?": 16}
    assert q.take_dropped() == {}
    taken = []
    while True:
        try:
            taken.append(q.get(0.0))
        except Exception:
            break
    assert sum(1 for k, _i, _s in taken if k == "alive") == 50
    assert [s for k, _i, s in taken if k == "in"].count("r01") == 4
    for k, _i, s in taken:
        if k == "in":
            q.release(s)
    q.put_input("fb/m/in/r01/feedback", b"again")  # room again once handled
    assert q.take_dropped() == {}


def test_queue_overflow_is_recorded_on_the_ledger() -> None:
    flood = QUEUE_BOUND + 44

    def wire(net: MemoryNetwork, mission: str) -> None:
        bus = net.bus()

        def on_ledger(_key: str, payload: bytes) -> None:
            for env in decode_batch(payload).events:
                ev = decode_event(bytes(env.payload))
                if isinstance(ev, EpochStarted) and ev.epoch == 2:
                    for i in range(flood):
                        bus.publish(f"fb/{mission}/in/rogue/feedback", b"junk %d" % i)

        bus.subscribe(keys.ledger_key(mission), on_ledger)

    events = evs(run_mission(wire=wire))
    overflow = [e for e in events if isinstance(e, InputRejected) and e.reason.startswith("overflow")]
    assert len(overflow) == 1 and overflow[0].source == "?" and overflow[0].epoch == 2
    assert overflow[0].reason.startswith("overflow: 44 inputs dropped")
    assert isinstance(events[-1], MissionEnded)


def test_a_signing_governor_leaves_every_event_covered_by_its_seals_and_the_same_head() -> None:
    from replay.authorship import check_authorship

    signer, kept = Signer.generate(), []
    signed = run_mission(signer=signer, keep=kept)
    plain = run_mission()
    assert hashes(signed) == hashes(plain)  # seals live beside the chain, never in it
    result = check_authorship(kept[0], signer.verifier())
    assert result.first_uncovered is None and result.bad_seals == 0 and result.seals_checked > 0
    assert check_authorship(kept[0], Signer.generate().verifier()).first_uncovered == 0
