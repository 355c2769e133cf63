"""The governor service: the single writer of the ledger, talking to peers only through a bus it is handed.

Lockstep (default): each decision epoch is a barrier. The service appends and publishes EpochStarted, waits until
every live robot has answered for that epoch, and every proposal source the mission declares
(MissionDeclared.sources) too (a robot or source whose liveliness token has been gone longer than the grace
period while the governor is connected to the bus is lost, so a router paused or restarted is not a mass death
(governor.service.presence); one that is alive but slow is waited for — up to `answer_timeout`, a hard cap
against a peer that holds its token but never answers — so machine load never changes a lockstep ledger), then
hands the answers to the decision cycle in canonical order (reports by robot id, proposals by id), appends its
events as one batch and publishes them. The ledger is then a pure function of (scenario, seed, method), whether
peers run in threads or processes. A declared source answers each epoch with one SourceAnswer on its proposal
key, possibly empty; a source gone past the grace is not waited for, recorded once as an InputRejected ("missing:
...") until its token returns. An agent's answer also carries what its model said; that is recorded as an
AgentAnswered event (response cut to its cap), after the epoch's rejections, sorted by source, once the view it
says it was shown is the one the service rebuilds at the epoch's opening (a different one refuses the answer
whole: view-mismatch). Other participants' ProposalMessages are taken when they arrive in time. Realtime: the
service waits a fixed wall time per epoch and takes whatever arrived; its ledger still replays exactly, because
the ledger is the record.

Inputs are bytes from outside: identity comes from the key they arrived on. Anything undecodable or conflicting,
or spoofed or stale by the arrival checks of the one intake (governor.cycle.intake, which makes the rest of its
checks when the cycle records the epoch), becomes an InputRejected event (with its reason), never a crash and
never a silent drop. Signed missions (`signer`): every publication and range reply carries the governor's Ed25519
seal over its last envelope, and each seal is stored in the ledger file beside the events it covers, so peers
refuse what the governor did not write and `replay --keys` proves authorship offline (ledger.trust). Rejections
are recorded sorted by (source, channel, reason), and a flood is bounded canonically: per epoch and (source,
channel), the first `REJECTS_RECORDED` in that order one by one, the rest as one InputRejected that says how many
more there were (governor.service.inbox). Bus callbacks only enqueue, at most `QUEUE_BOUND` inputs per source; what is
dropped over the bound is counted on the ledger ("overflow: ..."). All state changes happen on the service thread.

Resume: a service built on a journal whose ledger ends inside an epoch (EpochStarted without EpochEnded)
re-announces that epoch by publishing the envelopes from its EpochStarted to the head; peers and sources answer
an epoch idempotently, so the answer is the one they gave before, and the close batch (appended atomically, or
not at all) is written once. The open epoch is re-announced the same way whenever a token, or the governor's own
link, comes back: what was published while a participant was cut off never reached it."""

from __future__ import annotations

import contextlib
import queue
import time
from collections.abc import Callable, Sequence
from typing import Any

import msgspec

from governor import keyspace as keys, messages
from governor.service.bus import Bus
from governor.cycle import DecisionCycle, EpochInputs, Report, intake
from governor.errors import BadConfiguration
from governor.events import MissionDeclared, decode_event
from governor.model import RobotStatus
from governor.service.inbox import QUEUE_BOUND, REJECTS_RECORDED, Inbox, InputQueue
from governor.service.journal import Journal
from governor.state.state import Undeclared
from governor.service.presence import Presence
from governor.service.progress import Progress, progress_of
from ledger import Envelope
from ledger.trust import Seal, Signer

__all__ = ["QUEUE_BOUND", "REJECTS_RECORDED", "GovernorService"]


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
        deciding: Callable[[], contextlib.AbstractContextManager[object]] = contextlib.nullcontext,
    ) -> None:
        if mode not in ("lockstep", "realtime"):
            raise BadConfiguration(f"mode must be lockstep or realtime, not {mode!r}")
        state = journal.state
        if isinstance(state, Undeclared):
            raise BadConfiguration("the journal holds no declared mission")
        self.bus, self.journal, self.cycle = bus, journal, cycle
        self.mission = state.mission.mission
        self.mode = mode
        self.answer_timeout, self.grace, self.realtime_epoch_s = answer_timeout, grace, realtime_epoch_s
        self.join_timeout = join_timeout
        self.on_progress = on_progress
        self.clock = clock
        self.signer = signer
        self.deciding = deciding  # entered around each open and close of an epoch (the process's collector pause)
        self.sources = _declared_sources(journal, set(state.board.robots))
        self._q = InputQueue(self.mission, (*state.board.robots, *self.sources))
        self._held: list[tuple[tuple[str, bytes], str]] = []  # inputs that came before the first epoch opened
        self._source_lost: set[str] = set()  # declared sources recorded as not waited for (until they return)
        self._presence = Presence(grace, clock)
        self._before = Inbox(epoch=-1)  # the last epoch's inbox: a repeat of an answer taken there is no news
        self.inbox: Inbox | None = None  # the inbox of the epoch being collected (read by `awaited`)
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
        self._handles.append(self.bus.subscribe(keys.inbound_expr(m), self._q.put_input))
        self._handles.append(self.bus.watch_alive(keys.alive_expr(m), self._q.put_alive))
        self._handles.append(self.bus.watch_connected(self._q.put_connected))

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
        while not self.journal.declared.clock.ended:
            if pending is None:
                s = self.journal.declared
                tick = (s.clock.epoch + 1) * s.mission.params.epoch_ticks
                with self.deciding():
                    events, st = self.cycle.open_epoch(s, tick)
                envs = self.journal.commit(events, st, self._log_time(tick))
                self._presence.take_returned()  # whoever is back now receives this very publication
                self._publish(envs)
            pending = None
            inbox = self._collect()
            s = self.journal.declared
            lost = tuple(sorted(self._lost_now()))
            inputs = EpochInputs(
                reports=inbox.reports,
                lost=lost,
                rejected=inbox.all_rejected(),
                answered=inbox.agent_answers(),
                proposals=inbox.sorted_proposals(),
                tick_end=s.clock.tick + s.mission.params.epoch_ticks - 1,
            )
            with self.deciding():
                events, st = self.cycle.close_epoch(s, inputs)
            envs = self.journal.commit(events, st, self._log_time(s.clock.tick))
            self._publish(envs)
            if self.on_progress is not None:
                self.on_progress(progress_of(self.journal.declared, lost))

    def _log_time(self, tick: int) -> int:
        s = self.journal.declared
        return int(round(tick * s.mission.params.tick_s * 1e9))

    def _open_epoch_on_resume(self) -> int | None:
        """If the ledger ends inside an epoch, re-announce it and return its number."""
        envs = self._open_epoch_envelopes()
        if not envs:
            return None
        self._publish(envs)
        return self.journal.declared.clock.epoch

    def _open_epoch_envelopes(self) -> list[Envelope]:
        """The envelopes from the open epoch's EpochStarted to the head ([] when no epoch is open)."""
        s = self.journal.declared
        if s.clock.ended or s.books.epochs == 0:
            return []
        last_start = None
        for env in self.journal.store.read(s.clock.epoch_version - 1, s.version):
            if env.kind in ("epoch-started", "epoch-ended"):
                last_start = env.seq if env.kind == "epoch-started" else None
        return [] if last_start is None else list(self.journal.store.read(last_start, s.version))

    def _reannounce_if_returned(self) -> None:
        """Publish the open epoch again when a token or the bus came back (its seal is stored already)."""
        envs = self._open_epoch_envelopes() if self._presence.take_returned() else []
        if envs:
            seal = None if self.signer is None else self.signer.sign(envs[-1].seq, envs[-1].hash)
            self.bus.publish(keys.ledger_key(self.mission), messages.publication(envs, seal))

    def _await_robots(self) -> None:
        """Wait (bounded) until every robot and declared source of the mission has announced itself. One not seen
        yet counts as gone since now, so one that never comes (died while a resumed governor was down) is lost
        after the grace period instead of being waited for, epoch after epoch."""
        robots = {rid for rid, r in self.journal.declared.board.robots.items() if r.status is not RobotStatus.LOST}
        expected = robots | set(self.sources)
        self._presence.expect(expected)
        deadline = self.clock() + self.join_timeout
        while not expected <= self._presence.seen() and self.clock() < deadline:
            self._drain(timeout=0.05)

    def awaited(self) -> list[str]:
        """The robots and sources waited for now: not seen yet, or (in an epoch) not answered yet."""
        s, box = self.journal.declared, self.inbox
        want = {r for r, x in s.board.robots.items() if x.status is not RobotStatus.LOST} | set(self.sources)
        return sorted(want - (self._presence.seen() if box is None else {*box.reports, *box.answers}))

    def _lost_now(self) -> set[str]:
        robots = self.journal.declared.board.robots
        return {r for r in self._presence.gone_past_grace() if r in robots and robots[r].status is not RobotStatus.LOST}

    def _waited_sources(self) -> set[str]:
        """The declared sources the barrier waits for: those whose token has not been gone past the grace."""
        return set(self.sources) - self._presence.gone_past_grace()

    def _collect(self) -> Inbox:
        s = self.journal.declared
        epoch = s.clock.epoch
        inbox = self.inbox = Inbox(epoch=epoch)
        start = self.clock()
        while True:
            expected = {rid for rid, r in s.board.robots.items() if r.status is not RobotStatus.LOST} - self._lost_now()
            sources = self._waited_sources()
            if self.mode == "lockstep":
                if expected <= inbox.reports.keys() and sources <= inbox.answers.keys():
                    break
                if self.clock() - start > self.answer_timeout:
                    for rid in sorted(expected - inbox.reports.keys()):
                        self._reject(inbox, rid, "feedback", "missing: no answer within the answer timeout")
                    for src in sorted(sources - inbox.answers.keys()):
                        self._reject(inbox, src, "proposal", "missing: no answer within the answer timeout")
                    break
            elif self.clock() - start >= self.realtime_epoch_s:
                break
            self._drain(timeout=0.01, inbox=inbox, epoch=epoch)
            self._reannounce_if_returned()
        self._drain(timeout=0.0, inbox=inbox, epoch=epoch)
        self._before = inbox
        self._record_gone_sources(inbox)
        for src, n in sorted(self._q.take_dropped().items()):
            self._reject(inbox, src, "inbound", f"overflow: {n} inputs dropped, more than {self._q.bound} were "
                                                f"queued from this source")
        return inbox

    def _record_gone_sources(self, inbox: Inbox) -> None:
        """A declared source gone past the grace is not waited for: recorded once, until its token returns."""
        waited = self._waited_sources()
        for src in self.sources:
            if src in waited:
                self._source_lost.discard(src)
            elif src not in self._source_lost and src not in inbox.answers:
                self._source_lost.add(src)
                self._reject(inbox, src, "proposal", "missing: liveliness token gone longer than the grace "
                                                     "period; not waited for")

    def _drain(self, *, timeout: float, inbox: Inbox | None = None, epoch: int = -1) -> None:
        """Handle what is queued (waiting up to `timeout` for the first entry). Inputs that come before the first
        epoch is open are held for it (still counted against their source's bound)."""
        if inbox is not None and self._held:
            held, self._held = self._held, []
            for item, src in held:
                self._q.release(src)
                self._on_input(inbox, epoch, *item)
        try:
            kind, item, src = self._q.get(timeout)
        except queue.Empty:
            return
        while True:
            if kind == "alive":
                self._on_alive(*item)
            elif kind == "connected":
                self._presence.on_connected(item)
            elif inbox is not None:
                self._q.release(src)
                self._on_input(inbox, epoch, *item)
            else:
                self._held.append((item, src))
            try:
                kind, item, src = self._q.get(0.0)
            except queue.Empty:
                return

    def _on_alive(self, key: str, alive: bool) -> None:
        peer = keys.parse_alive(self.mission, key)
        if peer is not None:
            self._presence.on_alive(peer, alive)

    def _reject(self, inbox: Inbox, source: str, channel: str, reason: str) -> None:
        self.rejected_inputs += 1
        inbox.reject(source, channel, reason)

    def _on_input(self, inbox: Inbox, epoch: int, key: str, payload: bytes) -> None:
        parsed = keys.parse_inbound(self.mission, key)
        if parsed is None:
            self._reject(inbox, "?", "unknown", f"malformed: not an input key: {key[:80]!r}")
            return
        peer, channel = parsed
        if channel == "feedback":
            self._on_report(inbox, epoch, peer, payload)
        elif peer in self.sources:
            self._on_answer(inbox, epoch, peer, payload)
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

    def _on_report(self, inbox: Inbox, epoch: int, peer: str, payload: bytes) -> None:
        try:
            report = messages.REPORT.decode(payload)
        except (msgspec.DecodeError, msgspec.ValidationError) as err:
            self._reject(inbox, peer, "feedback", f"undecodable: {str(err)[:120]}")
            return
        if not self._first_for_epoch(inbox, inbox.raw, self._before.raw, peer, "feedback", payload,
                                     intake.stale_report(report, epoch), report.epoch > epoch, "report"):
            return
        report, spoofed = intake.forged_bids(peer, report)
        if spoofed is not None:
            self._reject(inbox, peer, "feedback", spoofed)
        inbox.reports[peer] = report

    def _first_for_epoch(self, inbox: Inbox, held: dict[str, bytes], before: dict[str, bytes], who: str,
                         channel: str, payload: bytes, stale: str | None, ahead: bool, what: str) -> bool:
        """Whether `payload` is `who`'s first `what` for the open epoch, kept in `held`. A stale one is rejected
        unless it is an older epoch's after this epoch's answer came (late news, no harm) or a repeat of the one
        taken last epoch (`before`: an answer to a re-announcement, delivered late); a repeat of the kept one is
        no news; a different second one is rejected as conflicting."""
        if stale is not None:
            if ahead or (who not in held and before.get(who) != payload):
                self._reject(inbox, who, channel, stale)
            return False
        if who in held:
            if held[who] != payload:
                self._reject(inbox, who, channel, f"conflicting: a second, different {what} for this epoch")
            return False
        held[who] = payload
        return True

    def _on_answer(self, inbox: Inbox, epoch: int, source: str, payload: bytes) -> None:
        """A declared source's answer: the first for the open epoch counts (a repeat is no news); an agent's whose
        view is not the one the governor rebuilds is refused whole (view-mismatch)."""
        try:
            answer = messages.SOURCE_ANSWER.decode(payload)
        except (msgspec.DecodeError, msgspec.ValidationError) as err:
            self._reject(inbox, source, "proposal", f"undecodable: {str(err)[:120]}")
            return
        if not self._first_for_epoch(inbox, inbox.answers, self._before.answers, source, "proposal", payload,
                                     intake.answer_refusal(source, answer, epoch), answer.epoch > epoch, "answer"):
            return
        said = answer.said if answer.said is not msgspec.UNSET else None
        mismatch = (None if said is None
                    else intake.view_refusal(self.journal.declared, self.journal.opening_frontier(), source, said))
        kept, refused = ([], [mismatch]) if mismatch else intake.answer_proposals(source, answer)
        for why in refused:
            self._reject(inbox, source, "proposal", why)
        inbox.proposals += kept
        if said is not None and not mismatch:
            inbox.said[source] = intake.agent_answered(source, epoch, said, kept)


def _declared_sources(journal: Journal, robots: set[str]) -> tuple[str, ...]:
    """The proposal sources the mission declares (sorted), checked: participant ids that name no robot."""
    decl = decode_event(bytes(next(iter(journal.store.read(0, 1))).payload))
    sources = tuple(sorted(set(decl.sources or ()))) if isinstance(decl, MissionDeclared) else ()
    bad = [src for src in sources if not keys.valid_id(src) or src in robots]
    if bad:
        raise BadConfiguration(f"declared proposal sources must be participant ids that name no robot: {bad}")
    return sources
