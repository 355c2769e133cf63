"""Selection (Eqs. 10–11: the valid set, p* = argmin J): verify every candidate, commit the valid ones by
(J, id), re-verifying after each commit.

Candidates are deduplicated by proposal id (the first copy wins) and, on a governed blackboard, each is recorded
as received and its verdict recorded, so the ledger shows every request and why it was or was not taken. The valid
ones are committed cheapest first; once one commit has changed the state, each later candidate is verified again
against the state the previous commits produced, so parallel commits never conflict. Of several REPAIR proposals
for one node only the first committed counts. A commit that does not apply is attempted on a fork and dropped.
No valid proposal ⇒ no commitment. On a flat blackboard the frontier is the one `governor.derive.flatboard` shows (no
locks, committed work not started still open), and nothing here checks ownership: two valid assignments of one
node are both committed, and the fold writes the second (governor.fold.board_delta)."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from governor.derive.cache import Derived
from governor.cycle.epoch import Epoch, Stats
from governor.cycle.sources import Gate, ProposalSource
from governor.events import ProposalReceived, VerificationRecorded, committed
from governor.derive.flatboard import open_to_bids
from governor.proposals import Proposal, ProposalKind, Verdict, nodes_of
from governor.state.state import State


@dataclass
class Selection:
    """The selection step with its gate; `governed` says whether proposals and verdicts are recorded."""

    gate: Gate
    governed: bool
    clock: Callable[[], float]
    stats: Stats
    derived: Derived | None = None

    def assign(self, ep: Epoch, bids: Sequence[Proposal], sources: Sequence[ProposalSource],
               surveys: ProposalSource | None) -> None:
        """Select among the bids, the sources' proposals for the frontier and the surveys."""
        front = self.frontier(ep.state)
        proposals = list(bids)
        for src in sources:  # asked even when the frontier is empty: a baseline computes its own candidates
            proposals += self.generated(src.propose, ep.state, front)
        if surveys is not None:
            proposals += surveys.propose(ep.state, front)
        if proposals:
            self.select_and_commit(ep, proposals)

    def frontier(self, state: State) -> tuple[str, ...]:
        """The executable frontier (Eq. 4) as this blackboard shows it: on a flat one, over `open_to_bids` (no locks,
        committed work that has not started still open to bids)."""
        from governor.derive.frontier import frontier

        if self.governed:
            return frontier(state, self.derived)
        return frontier(open_to_bids(state, self.derived), self.derived)

    def select_and_commit(self, ep: Epoch, proposals: Sequence[Proposal]) -> list[Proposal]:
        """Verify every candidate, then commit valid ones by (J, id), re-verifying after each commit (Eq. 11)."""
        unique: dict[str, Proposal] = {}
        for p in proposals:
            unique.setdefault(p.id, p)
        if self.governed:
            for p in unique.values():
                ep.emit(ProposalReceived(epoch=ep.epoch, proposal=p))
        about = {pid: nodes_of(p) for pid, p in unique.items()} if self.governed else {}
        valid: list[Proposal] = []
        for p in unique.values():
            verdict = self._verify(ep, p)
            self._record_verdict(ep, p, verdict, about)
            if verdict.ok:
                valid.append(p)
        valid.sort(key=lambda p: (_finite(p.cost), p.id))
        done: list[Proposal] = []
        settled: set[str] = set()
        dirty = False
        for p in valid:
            if p.kind is ProposalKind.REPAIR and settled & set(nodes_of(p)):
                continue  # another repair of the same node won this round (Eq. 11: one p* per node)
            if dirty:
                verdict = self._verify(ep, p)
                if not verdict.ok:
                    self._record_verdict(ep, p, verdict, about)
                    continue
            if self._commit(ep, p):
                done.append(p)
                if p.kind is ProposalKind.REPAIR:
                    settled.update(c.node for c in p.delta_f.changes)
                dirty = True
        return done

    def generated(self, make: Callable[..., list[Proposal]], *args: Any) -> list[Proposal]:
        """A proposal source's proposals, its time counted as proposal generation (`Stats.t_propose`)."""
        t0 = self.clock()
        out = make(*args)
        self.stats.t_propose += self.clock() - t0
        return out

    def record_received(self, ep: Epoch, proposals: Sequence[Proposal]) -> None:
        """Record proposals as received without deciding on them (the first copy of each id not yet recorded)."""
        if self.governed:
            for p in {q.id: q for q in proposals}.values():
                if p.id not in ep.state.board.proposals:
                    ep.emit(ProposalReceived(epoch=ep.epoch, proposal=p))

    def _verify(self, ep: Epoch, p: Proposal) -> Verdict:
        t0 = self.clock()
        verdict = self.gate(p, ep.state, cache=self.derived)
        self.stats.t_verify += self.clock() - t0
        self.stats.candidates += 1
        ep.candidates += 1
        if not verdict.ok:
            ep.rejections += 1
            self.stats.rejections += 1
            for pred in verdict.failed():
                self.stats.rejected_by[pred] = self.stats.rejected_by.get(pred, 0) + 1
        return verdict

    def _record_verdict(self, ep: Epoch, p: Proposal, verdict: Verdict, about: dict[str, tuple[str, ...]]) -> None:
        """VerificationRecorded for `p` on the nodes it is about (`about`, read once per proposal id)."""
        if self.governed:
            ep.emit(VerificationRecorded(epoch=ep.epoch, verdict=verdict, nodes=about[p.id], source=p.source))

    def _commit(self, ep: Epoch, p: Proposal) -> bool:
        if ep.attempt(committed(p, epoch=ep.epoch, tick=ep.state.clock.tick)) is not None:
            return False
        ep.commits += 1
        self.stats.commits += 1
        return True


def _finite(x: float) -> float:
    return x if math.isfinite(x) else math.inf

