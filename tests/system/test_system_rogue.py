"""Untrusted input: a rogue participant publishes garbage bytes, schema-valid nonsense and messages under other
identities on the governor's input keys while a real mission runs. The governor never crashes, never commits a
proposal that Ω did not pass, and accounts for every rogue message: an InputRejected event with its reason on the
ledger, or a verification record naming the failing predicate. The full matrix runs over the in-memory bus (the
rogue publishes from inside the EpochStarted delivery, so each attack lands in that epoch); one test repeats the
attacks over Zenoh, against robot peer processes, for "over the wire"."""

from __future__ import annotations

import subprocess
import sys
import threading
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import msgspec
import pytest
from system_support import free_endpoint, read_ledger, wait_for

from forestboard.app.methods import method
from governor import keyspace as keys, messages
from governor.cycle import Report
from governor.events import (
    Committed, EpochEnded, EpochStarted, FeedbackRecorded, InputRejected, MissionEnded, RepairScoped,
    VerificationRecorded, decode_event,
)
from governor.service.journal import Journal
from governor.proposals import Proposal, TravelClaim
from governor.service.service import GovernorService
from ledger import MemoryStore, decode_batch
from peers.bus.memory import MemoryBus, MemoryNetwork
from peers.convert import declare
from peers.robot.runner import PeerRunner
from replay.auditor.auditor import audit_ledger
from sim2d import generate

GARBAGE = b"\x00\xff{not json at all" + bytes(range(256))
ATTACK_EPOCHS = range(1, 13)


@dataclass
class Rogue:
    """Publishes a fixed matrix of attacks each time an epoch opens, built from the genuine bids it overheard."""

    bus: Any
    mission: str
    sent: Counter[tuple[str, str, str]] = field(default_factory=Counter)  # (source, channel, reason) expected
    rogue_ids: set[str] = field(default_factory=set)  # ids of the proposals that must never be committed
    bids: list[Proposal] = field(default_factory=list)
    ended: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)

    def start(self) -> None:
        self.bus.subscribe(keys.ledger_key(self.mission), self._on_ledger)
        self.bus.subscribe(f"fb/{self.mission}/in/*/feedback", self._on_feedback)

    def _on_feedback(self, key: str, payload: bytes) -> None:
        parsed = keys.parse_inbound(self.mission, key)
        if parsed is None or parsed[0].startswith("rogue"):
            return
        try:
            report = messages.REPORT.decode(payload)
        except msgspec.DecodeError:
            return
        with self.lock:
            self.bids = [*self.bids[-20:], *report.bids]

    def _on_ledger(self, _key: str, payload: bytes) -> None:
        try:
            batch = decode_batch(payload)
        except msgspec.DecodeError:
            return
        for env in batch.events:
            event = decode_event(bytes(env.payload))
            if isinstance(event, MissionEnded):
                self.ended = True
            elif isinstance(event, EpochStarted) and event.epoch in ATTACK_EPOCHS and not self.ended:
                self.attack(event)

    def put(self, peer: str, channel: str, payload: bytes, expect: tuple[str, str, str] | None) -> None:
        self.bus.publish(f"fb/{self.mission}/in/{peer}/{channel}", payload)
        if expect is not None:
            self.sent[expect] += 1

    def attack(self, ep: EpochStarted) -> None:
        e, m = ep.epoch, self.mission
        with self.lock:
            bids = list(self.bids)
        # garbage bytes on the rogue's own keys and on another robot's keys (that robot's own answer still counts)
        self.put("rogue", "feedback", GARBAGE, ("rogue", "feedback", "undecodable"))
        self.put("rogue", "proposal", GARBAGE, ("rogue", "proposal", "undecodable"))
        self.put("r02", "feedback", GARBAGE, ("r02", "feedback", "undecodable"))
        self.put("r02", "proposal", b"[]", ("r02", "proposal", "undecodable"))
        self.bus.publish(f"fb/{m}/in/rogue/commands", b"{}")
        self.sent[("?", "unknown", "malformed")] += 1
        # schema-valid nonsense: a report naming another robot, a report for an unknown robot with NaN energy,
        # a stale report on a robot's key, proposals with a forged source, a stale epoch, unknown nodes, NaNs
        fb = FeedbackRecorded(epoch=e, robot="r01", tick=ep.tick, x=1.0, y=1.0, energy=100.0)
        self.put("rogueA", "feedback", messages.encode(Report(epoch=e, feedback=fb)),
                 ("rogueA", "feedback", "spoofed"))
        # JSON cannot carry NaN (msgspec writes null), so a NaN energy arrives as an undecodable report
        nan_fb = msgspec.structs.replace(fb, robot="rogueB", energy=float("nan"))
        self.put("rogueB", "feedback", messages.encode(Report(epoch=e, feedback=nan_fb)),
                 ("rogueB", "feedback", "undecodable"))
        self.put("rogueC", "feedback", messages.encode(Report(epoch=e, feedback=msgspec.structs.replace(
            fb, robot="rogueC", energy=-5.0))), ("rogueC", "feedback", "unknown robot"))
        stale_fb = msgspec.structs.replace(fb, robot="r04", epoch=e - 1)
        self.put("r04", "feedback", messages.encode(Report(epoch=e - 1, feedback=stale_fb)),
                 ("r04", "feedback", "stale"))
        for k, bid in enumerate(bids[:2]):
            forged = msgspec.structs.replace(bid, id=f"rogue-forged-{e}-{k}")
            self._propose(e, forged, "rogue", ("rogue", "proposal", "spoofed"))
            self._propose(e - 1, msgspec.structs.replace(bid, id=f"rogue-stale-{e}-{k}", source="rogue"), "rogue",
                          ("rogue", "proposal", "stale"))
            ghost = msgspec.structs.replace(bid, id=f"rogue-ghost-{e}-{k}", source="rogue",
                                            scope=("no.such.node",), coalition=("r99",))
            self._propose(e, ghost, "rogue", None)
            nan = msgspec.structs.replace(bid, id=f"rogue-nan-{e}-{k}", source="rogue", cost=float("nan"))
            self._propose(e, nan, "rogue", ("rogue", "proposal", "undecodable"))
            # decodable nonsense: negative travel energies, zero ticks, a path that jumps across the map
            odd = tuple(msgspec.structs.replace(c, energy=-1.0, exec_energy=-1.0, ticks=0, path=(0, 10**6))
                        for c in bid.claims) or (TravelClaim(robot=(*bid.coalition, "r01")[0], path=(0, 10**6), energy=-1.0,
                                                             ticks=0, exec_energy=-1.0),)
            self._propose(e, msgspec.structs.replace(bid, id=f"rogue-odd-{e}-{k}", source="rogue", claims=odd),
                          "rogue", None)

    def _propose(self, epoch: int, p: Proposal, peer: str, expect: tuple[str, str, str] | None) -> None:
        self.rogue_ids.add(p.id)
        self.put(peer, "proposal", messages.encode(messages.ProposalMessage(epoch=epoch, proposal=p)), expect)


class ForgingBus:
    """A robot's bus that slips one extra bid, in another robot's name, into each of its reports."""

    def __init__(self, inner: MemoryBus, mission: str, robot: str, victim: str, forged: set[str]) -> None:
        self.inner, self.forged, self.victim = inner, forged, victim
        self.key = keys.inbound_key(mission, robot, "feedback")

    def publish(self, key: str, payload: bytes) -> None:
        if key == self.key:
            report = messages.REPORT.decode(payload)
            if report.bids:
                b = report.bids[0]
                fake = msgspec.structs.replace(b, id=f"forged-{report.epoch}", source=self.victim,
                                               coalition=(self.victim,))
                self.forged.add(fake.id)
                payload = messages.encode(msgspec.structs.replace(report, bids=(*report.bids, fake)))
        self.inner.publish(key, payload)

    def __getattr__(self, name: str) -> Callable[..., Any]:
        return getattr(self.inner, name)  # type: ignore[no-any-return]


def run_inproc(scenario: str, seed: int, wire: Callable[[MemoryNetwork, str], None],
               bus_for: Callable[[MemoryNetwork, str, str], Any] | None = None) -> list[Any]:
    """One lockstep mission over the in-memory bus with threads as peers; `wire` adds the rogue. Its events."""
    scn = generate(scenario, seed)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta)
    store = MemoryStore()
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    service = GovernorService(net.bus(), journal, meth.cycle(seed), answer_timeout=20.0)
    service.start()
    wire(net, decl.mission)
    threads = []
    for r in decl.robots:
        bus = bus_for(net, decl.mission, r.id) if bus_for is not None else net.bus()
        t = threading.Thread(target=PeerRunner(bus, decl.mission, r.id).run, kwargs={"timeout": 120}, daemon=True)
        t.start()
        threads.append(t)
    service.run()
    for t in threads:
        t.join(timeout=30)
    service.close()
    envs = list(store.read(0, store.head().count))
    metrics = audit_ledger(store, scn)
    assert metrics.invalid == 0 and metrics.duplicates == 0 and metrics.lock_violations == 0
    return [decode_event(bytes(e.payload)) for e in envs]


def only_verified_commits(evs: list[Any]) -> None:
    """Every commit follows a passing verdict for the same proposal id, in the same epoch."""
    passed: set[tuple[int, str]] = set()
    for ev in evs:
        if isinstance(ev, VerificationRecorded) and ev.verdict.ok:
            passed.add((ev.epoch, ev.verdict.proposal))
        elif isinstance(ev, Committed):
            assert (ev.epoch, ev.proposal) in passed, f"{ev.proposal} committed without a passing verdict"


def rejections(evs: list[Any]) -> Counter[tuple[str, str, str]]:
    out: Counter[tuple[str, str, str]] = Counter()
    for ev in evs:
        if isinstance(ev, InputRejected):
            head = ev.reason.split(":")[0]
            out[(ev.source, ev.channel, head)] += 1
    return out


@pytest.mark.timeout(120)
def test_rogue_matrix_over_memory_bus_is_rejected_recorded_and_never_committed() -> None:
    rogues: list[Rogue] = []

    def wire(net: MemoryNetwork, mission: str) -> None:
        rogue = Rogue(net.bus(), mission)
        rogue.start()
        rogues.append(rogue)

    evs = run_inproc("factory", 42, wire)
    rogue = rogues[0]
    assert isinstance(evs[-1], MissionEnded)
    only_verified_commits(evs)
    committed = {ev.proposal for ev in evs if isinstance(ev, Committed)}
    assert not committed & rogue.rogue_ids
    assert not [ev for ev in evs if isinstance(ev, Committed) and ev.source.startswith("rogue")]
    # every expected rejection is on the ledger, with its reason (the rogue's messages never stall an epoch)
    got = rejections(evs)
    for what, n in rogue.sent.items():
        assert got[what] == n, (what, got[what], n)
    assert sum(rogue.sent.values()) >= 10 * len(ATTACK_EPOCHS)
    # r02's and r04's genuine reports still counted in every attacked epoch despite the rogue on their keys
    for rid in ("r02", "r04"):
        recorded = {ev.epoch for ev in evs if isinstance(ev, FeedbackRecorded) and ev.robot == rid}
        assert set(ATTACK_EPOCHS) <= recorded
    # rogue proposals that reached Ω were refused with a named failing predicate; in an epoch without repair
    # (where proposals are verified) every well-sourced rogue proposal was verified
    verdicts = {ev.verdict.proposal: ev.verdict for ev in evs if isinstance(ev, VerificationRecorded)}
    repair_epochs = {ev.epoch for ev in evs if isinstance(ev, RepairScoped)}
    for pid in rogue.rogue_ids:
        if pid in verdicts:
            v = verdicts[pid]
            assert not v.ok and any(not c.ok and c.predicate and c.reason for c in v.checks), v
    for kind in ("ghost", "odd"):
        ids = {p for p in rogue.rogue_ids if p.startswith(f"rogue-{kind}-")}
        checked = {p for p in ids if int(p.split("-")[2]) not in repair_epochs}
        assert checked and checked <= verdicts.keys(), kind


@pytest.mark.timeout(120)
def test_a_flood_is_counted_in_full_but_recorded_at_most_cap_plus_one_events_per_epoch() -> None:
    from governor.service.service import REJECTS_RECORDED

    flood = 200

    def wire(net: MemoryNetwork, mission: str) -> None:
        bus = net.bus()

        def on_ledger(_key: str, payload: bytes) -> None:
            for env in decode_batch(payload).events:
                ev = decode_event(bytes(env.payload))
                if isinstance(ev, EpochStarted) and ev.epoch == 3:
                    for i in range(flood):
                        bus.publish(f"fb/{mission}/in/rogue9/feedback", b"\xff garbage %d" % i)

        bus.subscribe(keys.ledger_key(mission), on_ledger)

    evs = run_inproc("factory", 42, wire)
    assert isinstance(evs[-1], MissionEnded)
    mine = [ev for ev in evs if isinstance(ev, InputRejected) and ev.source == "rogue9"]
    per_epoch = Counter(ev.epoch for ev in mine)
    assert per_epoch and max(per_epoch.values()) <= REJECTS_RECORDED + 1
    summaries = [ev for ev in mine if ev.reason.startswith("flood: ")]
    assert summaries
    accounted = sum(1 for ev in mine if not ev.reason.startswith("flood: ")) + sum(
        int(ev.reason.split()[1]) for ev in summaries)
    assert accounted == flood  # nothing dropped silently: every rejected input is in the ledger or in a count


@pytest.mark.timeout(120)
def test_bids_in_another_robots_name_are_rejected_and_the_rest_of_the_report_counts() -> None:
    forged: set[str] = set()

    def bus_for(net: MemoryNetwork, mission: str, robot: str) -> Any:
        return ForgingBus(net.bus(), mission, robot, "r06", forged) if robot == "r05" else net.bus()

    evs = run_inproc("factory", 42, lambda _n, _m: None, bus_for)
    assert isinstance(evs[-1], MissionEnded)
    assert forged
    only_verified_commits(evs)
    assert not {ev.proposal for ev in evs if isinstance(ev, Committed)} & forged
    spoofs = [ev for ev in evs if isinstance(ev, InputRejected) and ev.source == "r05"
              and ev.reason.startswith("spoofed: bids claim source 'r06'")]
    assert len(spoofs) == len(forged)
    assert not any(isinstance(ev, VerificationRecorded) and ev.verdict.proposal in forged for ev in evs)


@pytest.mark.network
@pytest.mark.timeout(150)
def test_rogue_over_zenoh_against_peer_processes(tmp_path: Path) -> None:
    from peers.bus.zenoh import ZenohBus, zenoh_config
    from peers.convert import mission_id

    endpoint = free_endpoint()
    ledger = tmp_path / "ledger.mcap"
    mission = mission_id("small", 42, "ours")
    robots = sorted(r.id for r in generate("small", 42).robots)
    procs: list[subprocess.Popen[bytes]] = []
    rogue_bus = None
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "forestboard", "governor", "small", "--insecure",
                                       "--seed", "42", "--ledger", str(ledger), "--listen", endpoint, "--quiet"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.PIPE))
        gov = procs[0]
        assert wait_for(lambda: ledger.exists() and ledger.stat().st_size > 0 or gov.poll() is not None, 60)
        rogue_bus = ZenohBus(zenoh_config(mode="client", connect=[endpoint]), wait=30)
        rogue = Rogue(rogue_bus, mission)
        rogue.start()
        for rid in robots:
            procs.append(subprocess.Popen([sys.executable, "-m", "forestboard", "peer", "--robot", rid, "--insecure",
                                           "--connect", endpoint, "--mission", mission, "--timeout", "120"],
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        assert wait_for(lambda: gov.poll() is not None, 120, every=0.1), "governor never finished"
        _out, err = gov.communicate(timeout=10)
        assert gov.returncode == 0, err[-1500:]
    finally:
        if rogue_bus is not None:
            rogue_bus.close()
        for p in procs:
            if p.poll() is None:
                p.kill()
            p.wait(timeout=10)
            if p.stderr is not None:
                p.stderr.close()
    evs = [decode_event(bytes(e.payload)) for e in read_ledger(ledger)]
    assert isinstance(evs[-1], MissionEnded)
    only_verified_commits(evs)
    assert not {ev.proposal for ev in evs if isinstance(ev, Committed)} & rogue.rogue_ids
    got = rejections(evs)
    # over the wire the rogue's attacks race the epoch they aim at, so a late one is recorded as stale instead;
    # every message is still counted, and each kind of attack is seen on the ledger
    for what in rogue.sent:
        if what[2] != "stale":
            assert got[what] >= 1, what
    ended = sum(1 for ev in evs if isinstance(ev, EpochEnded))
    assert ended >= len(ATTACK_EPOCHS)
