"""The noisy agent's wrong share covers every predicate, live: on Medium seed 42 every kind of mistake is proposed,
each is rejected by the predicate it aims at, and none is committed; without the gate the same agent commits
invalid work."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from forestboard.evaluation.noisy_kinds import ledger_kinds
from forestboard.app.session import run_mission
from governor.events import Committed, ProposalReceived, VerificationRecorded
from governor.fold.ledger_fold import decode_envelope
from ledger import MCAPStore
from peers.sources.noisy import EXPECTED_PREDICATE, WRONG_KINDS


@pytest.mark.timeout(600)
def test_every_noisy_kind_occurs_on_medium_and_is_stopped_by_its_predicate(tmp_path: Path) -> None:
    res = run_mission("medium", 42, "noisy-agent", ledger=tmp_path / "medium-42-noisy.mcap")
    proposed: Counter[str] = Counter()
    caught: Counter[str] = Counter()
    committed: Counter[str] = Counter()
    with MCAPStore.open(res.ledger, "r") as store:
        for env in store.read():
            e = decode_envelope(env)
            if isinstance(e, ProposalReceived) and e.proposal.source == "noisy":
                proposed[e.proposal.id.split("-")[3]] += 1
            elif isinstance(e, VerificationRecorded) and e.source == "noisy":
                kind = e.verdict.proposal.split("-")[3]
                if kind in EXPECTED_PREDICATE:
                    assert not e.verdict.ok, e.verdict
                    assert EXPECTED_PREDICATE[kind] in e.verdict.failed(), e.verdict
                    caught[kind] += 1
            elif isinstance(e, Committed) and e.source == "noisy":
                committed[e.proposal.split("-")[3]] += 1
    for kind in WRONG_KINDS:
        assert proposed[kind] > 0 and caught[kind] > 0, (kind, proposed, caught)
    assert set(committed) == {"ok"}, committed
    # the bench's per-kind table reads the same ledger to the same counts
    table = ledger_kinds(str(res.ledger))
    assert {k: c["proposed"] for k, c in table.items() if c["proposed"]} == dict(proposed)
    assert {k: c["rejected"] for k, c in table.items() if c["rejected"]} == dict(caught)
    assert {k: c["committed"] for k, c in table.items() if c["committed"]} == dict(committed)
    m = res.metrics
    assert (m.invalid, m.lock_violations, m.duplicates) == (0, 0, 0)
