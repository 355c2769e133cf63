"""The governor service: the single writer of the ledger, talking to peers only through a bus it is handed.

Lockstep (default): each decision epoch is a barrier. The service appends and publishes EpochStarted, waits
until every live robot has answered for that epoch (a robot whose liveliness token has been gone longer than the
grace period is lost, so a router restart is not a mass death; a robot that is alive but slow is waited for — up
to `answer_timeout`, a hard cap against a peer that holds its token but never answers — so machine load never
changes a lockstep ledger), then hands the answers to the decision cycle in
canonical order, appends its events as one batch and publishes them. The ledger is then a pure function of
(scenario, seed, method), whether peers run in threads or processes. Realtime: the service waits a fixed wall
time per epoch and takes whatever arrived; its ledger still replays exactly, because the ledger is the record.

Inputs are bytes from outside: identity comes from the key they arrived on. Anything undecodable or conflicting,
or spoofed or stale by the arrival checks of the one intake (governor.cycle.intake, which makes the rest of its
checks when the cycle records the epoch), becomes an InputRejected event (with its reason), never a crash and
never a silent drop. Signed missions (`signer`): every publication and range reply carries the governor's Ed25519
seal over its last envelope, and each seal is stored in the ledger file beside the events it covers, so peers
refuse what the governor did not write and `replay --keys` proves authorship offline (ledger.trust). A flood is bounded: per epoch, the first `REJECTS_RECORDED` rejections of one (source,
channel) are recorded one by one and the rest as one InputRejected that says how many more there were, so a rogue
cannot grow the ledger without limit. Bus callbacks only enqueue; all state changes happen on the service thread.

Resume: a service built on a journal whose ledger ends inside an epoch (EpochStarted without EpochEnded)
re-announces that epoch by publishing the envelopes from its EpochStarted to the head; peers answer an epoch
idempotently, so the answer is the one they gave before, and the close batch (appended atomically, or not at
all) is written once."""

from __future__ import annotations

import queue
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import msgspec

from governor import keys, messages
from governor.bus import Bus
from governor.cycle import DecisionCycle, EpochInputs, Report, intake, is_diagnostic
from governor.errors import BadConfiguration
from governor.events import EpochEnded, EpochStarted, InputRejected, decode_event
from governor.journal import Journal
from governor.proposals import Proposal
from ledger import Envelope
from ledger.trust import Seal, Signer


@dataclass
class Progress:
    """What the service reports after each epoch (for a progress line)."""

    epoch: int
    completed: int
    executable: int
    commits: int
    rejections: int
    lost: tuple[str, ...]


@dataclass
class _Inbox:
    reports: dict[str, Report] = field(default_factory=dict)
    raw: dict[str, bytes] = field(default_factory=dict)
    proposals: list[Proposal] = field(default_factory=list)
    rejected: list[InputRejected] = field(default_factory=list)
    per_source: dict[tuple[str, str], int] = field(default_factory=dict)  # rejections seen this epoch
    epoch: int = 0

    def all_rejected(self) -> tuple[InputRejected, ...]:
        """The recorded rejections, then one summary per (source, channel) whose rejections were over the cap."""
        over = [InputRejected(epoch=self.epoch, source=src, channel=ch,
                              reason=f"flood: {n - REJECTS_RECORDED} more rejected inputs this epoch, not recorded one by one")
                for (src, ch), n in sorted(self.per_source.items()) if n > REJECTS_RECORDED]
        return (*self.rejected, *over)


REJECTS_RECORDED = 16  # per (source, channel) and epoch; the rest are counted in one event


class GovernorService:
    """Runs the decision cycle over a bus until the mission ends."""

    def __init__(
        self,
        bus: Bus,
        journal: Journal,
        cycle: DecisionCycle,
        *,
        mode: str = "lockstep",
        answer_timeout: float = 600.0,
        grace: float = 2.0,
        realtime_epoch_s: float = 0.05,
        join_timeout: float = 120.0,
        on_progress: Callable[[Progress], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
        signer: Signer | None = None,
    ) -> None:
        if mode not in ("lockstep", "realtime"):
            raise BadConfiguration(f"mode must be lockstep or realtime, not {mode!r}")
        state = journal.state
        if state.mission is None:
            raise BadConfiguration("the journal holds no declared mission")
        self.bus, self.journal, self.cycle = bus, journal, cycle
        self.mission = state.mission.mission
        self.mode = mode
        self.answer_timeout, self.grace, self.realtime_epoch_s = answer_timeout, grace, realtime_epoch_s
        self.join_timeout = join_timeout
        self.on_progress = on_progress
        self.clock = clock
        self.signer = signer
        self._q: queue.Queue[tuple[str, Any]] = queue.Queue()
        self._alive: dict[str, bool] = {}
        self._gone_since: dict[str, float] = {}
        self._handles: list[Any] = []
        self.rejected_inputs = 0

    # -- wiring ----------------------------------------------------------------------------------------------

    def start(self) -> None:
        """Seal the head (a governor that crashed between an append and its seal leaves it unsealed), serve
        catch-up, listen to inputs and liveliness."""
        m = self.mission
        head = self.journal.store.head()
        if head.count:
            self._seal(head.count - 1, head.hash)
        self._handles.append(self.bus.serve(keys.range_key(m), self._serve_range))
        self._handles.append(self.bus.subscribe(keys.inbound_expr(m), lambda k, p: self._q.put(("in", (k, p)))))
        self._handles.append(self.bus.watch_alive(keys.alive_expr(m), lambda k, a: self._q.put(("alive", (k, a)))))

    def close(self) -> None:
        for h in reversed(self._handles):
            h.close()
        self._handles.clear()

    def _serve_range(self, request: bytes) -> bytes:
        try:
            req = messages.RANGE_REQUEST.decode(request)
        except (msgspec.DecodeError, msgspec.ValidationError):
            req = messages.RangeRequest(start=0)
        head = self.journal.store.head()
        start = max(0, req.start)
        stop = head.count if req.stop is None else max(start, min(req.stop, head.count))
        events = tuple(self.journal.store.read(start, stop))
        seal = self.signer.sign(events[-1].seq, events[-1].hash) if events and self.signer is not None else None
        return messages.encode(messages.RangeReply(events=events, head_count=head.count, head_hash=head.hash,
                                                   seal=seal))

    def _publish(self, envelopes: Sequence[Envelope]) -> None:
        """Publish a batch; a signing governor seals its last envelope, stores the seal beside the events, then
        sends it with them."""
        if envelopes:
            seal = self._seal(envelopes[-1].seq, envelopes[-1].hash)
            self.bus.publish(keys.ledger_key(self.mission), messages.publication(envelopes, seal))

    def _seal(self, seq: int, hash_hex: str) -> Seal | None:
        if self.signer is None:
            return None
        seal = self.signer.sign(seq, hash_hex)
        self.journal.store.put_seal(seal, self.signer.public_key)
        return seal

    # -- the loop --------------------------------------------------------------------------------------------

    def run(self) -> None:
        """Epochs until MissionEnded (the caller closes the service)."""
        self._await_robots()
        pending = self._open_epoch_on_resume()
        while not self.journal.state.ended:
            if pending is None:
                s = self.journal.state
                tick = (s.epoch + 1) * s.mission.params.epoch_ticks  # type: ignore[union-attr]
                events, st = self.cycle.open_epoch(s, tick)
                envs = self.journal.commit(events, st, self._log_time(tick))
                self._publish(envs)
            pending = None
            inbox = self._collect()
            s = self.journal.state
            lost = tuple(sorted(self._lost_now()))
            inputs = EpochInputs(
                reports=inbox.reports,
                lost=lost,
                rejected=inbox.all_rejected(),
                proposals=tuple(sorted(inbox.proposals, key=lambda p: p.id)),
                tick_end=s.tick + s.mission.params.epoch_ticks - 1,  # type: ignore[union-attr]
            )
            events, st = self.cycle.close_epoch(s, inputs)
            envs = self.journal.commit(events, st, self._log_time(s.tick))
            self._publish(envs)
            if self.on_progress is not None:
                self.on_progress(self._progress(lost))

    def _log_time(self, tick: int) -> int:
        s = self.journal.state
        return int(round(tick * s.mission.params.tick_s * 1e9))  # type: ignore[union-attr]

    def _open_epoch_on_resume(self) -> int | None:
        """If the ledger ends inside an epoch, re-announce it and return its number."""
        s = self.journal.state
        if s.ended or s.epochs == 0:
            return None
        last_start = None
        for env in self.journal.store.read(s.epoch_version - 1, s.version):
            event = decode_event(bytes(env.payload))
            if isinstance(event, EpochStarted):
                last_start = env.seq
            elif isinstance(event, EpochEnded):
                last_start = None
        if last_start is None:
            return None
        self._publish(list(self.journal.store.read(last_start, s.version)))
        return s.epoch

    def _await_robots(self) -> None:
        """Wait (bounded) until every robot of the mission has announced itself. A robot not seen yet counts as
        gone since now, so one that never comes (died while a resumed governor was down) is lost after the grace
        period instead of being waited for, epoch after epoch."""
        robots = {rid for rid, r in self.journal.state.robots.items() if r.status != "lost"}
        now = self.clock()
        for rid in robots:
            if not self._alive.get(rid, False):
                self._gone_since.setdefault(rid, now)
        deadline = now + self.join_timeout
        while not robots <= {r for r, a in self._alive.items() if a} and self.clock() < deadline:
            self._drain(timeout=0.05)

    def _lost_now(self) -> set[str]:
        now = self.clock()
        s = self.journal.state
        return {r for r, since in self._gone_since.items()
                if now - since >= self.grace and r in s.robots and s.robots[r].status != "lost"}

    def _collect(self) -> _Inbox:
        s = self.journal.state
        epoch = s.epoch
        inbox = _Inbox(epoch=epoch)
        start = self.clock()
        while True:
            expected = {rid for rid, r in s.robots.items() if r.status != "lost"} - self._lost_now()
            if self.mode == "lockstep":
                if expected <= inbox.reports.keys():
                    break
                if self.clock() - start > self.answer_timeout:
                    for rid in sorted(expected - inbox.reports.keys()):
                        self._reject(inbox, rid, "feedback", "missing: no answer within the answer timeout")
                    break
            elif self.clock() - start >= self.realtime_epoch_s:
                break
            self._drain(timeout=0.01, inbox=inbox, epoch=epoch)
        self._drain(timeout=0.0, inbox=inbox, epoch=epoch)
        return inbox

    def _drain(self, *, timeout: float, inbox: _Inbox | None = None, epoch: int = -1) -> None:
        try:
            kind, item = self._q.get(timeout=timeout) if timeout > 0 else self._q.get_nowait()
        except queue.Empty:
            return
        while True:
            if kind == "alive":
                self._on_alive(*item)
            elif inbox is not None:
                self._on_input(inbox, epoch, *item)
            else:
                self._q.put((kind, item))  # inputs before the first epoch wait for it
                return
            try:
                kind, item = self._q.get_nowait()
            except queue.Empty:
                return

    def _on_alive(self, key: str, alive: bool) -> None:
        peer = keys.parse_alive(self.mission, key)
        if peer is None:
            return
        self._alive[peer] = alive
        if alive:
            self._gone_since.pop(peer, None)
        else:
            self._gone_since.setdefault(peer, self.clock())

    def _reject(self, inbox: _Inbox, source: str, channel: str, reason: str) -> None:
        self.rejected_inputs += 1
        inbox.epoch = self.journal.state.epoch
        n = inbox.per_source[(source, channel)] = inbox.per_source.get((source, channel), 0) + 1
        if n <= REJECTS_RECORDED:
            inbox.rejected.append(InputRejected(epoch=inbox.epoch, source=source, channel=channel, reason=reason))

    def _on_input(self, inbox: _Inbox, epoch: int, key: str, payload: bytes) -> None:
        parsed = keys.parse_inbound(self.mission, key)
        if parsed is None:
            self._reject(inbox, "?", "unknown", f"malformed: not an input key: {key[:80]!r}")
            return
        peer, channel = parsed
        if channel == "feedback":
            try:
                report = messages.REPORT.decode(payload)
            except (msgspec.DecodeError, msgspec.ValidationError) as err:
                self._reject(inbox, peer, channel, f"undecodable: {str(err)[:120]}")
                return
            stale = intake.stale_report(report, epoch)
            if stale is not None:
                if report.epoch > epoch or peer not in inbox.raw:
                    self._reject(inbox, peer, channel, stale)
                return
            if peer in inbox.raw:
                if inbox.raw[peer] != payload:
                    self._reject(inbox, peer, channel, "conflicting: a second, different report for this epoch")
                return
            inbox.raw[peer] = payload
            report, spoofed = intake.forged_bids(peer, report)
            if spoofed is not None:
                self._reject(inbox, peer, channel, spoofed)
            inbox.reports[peer] = report
        else:
            try:
                msg = messages.PROPOSAL.decode(payload)
            except (msgspec.DecodeError, msgspec.ValidationError) as err:
                self._reject(inbox, peer, channel, f"undecodable: {str(err)[:120]}")
                return
            why = intake.proposal_refusal(peer, msg, epoch)
            if why is not None:
                self._reject(inbox, peer, channel, why)
            else:
                inbox.proposals.append(msg.proposal)

    def _progress(self, lost: tuple[str, ...]) -> Progress:
        s = self.journal.state
        execs = [n for n in s.nodes.values() if n.executable and not is_diagnostic(n.id)]
        return Progress(epoch=s.epoch, completed=sum(1 for n in execs if n.state.value == "completed"),
                        executable=len(execs), commits=s.commits, rejections=sum(s.rejections.values()), lost=lost)
