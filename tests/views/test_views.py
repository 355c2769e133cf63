"""The view model against the ledger's own facts: counts, poses, commitments, stopping at an epoch, damage."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import pytest

from governor.events import Committed, EpochEnded, FeedbackRecorded, MissionDeclared
from ledger import MemoryStore, open_ledger
from replay.views import MissionView, ViewError, build_view
from view_support import ledger_log_facts


def test_the_view_holds_the_ledgers_facts(factory_view: MissionView, factory_events: list) -> None:
    decl = next(ev for _, ev in factory_events if isinstance(ev, MissionDeclared))
    feedback = [ev for _, ev in factory_events if isinstance(ev, FeedbackRecorded)]
    assert factory_view.mission == decl.mission and factory_view.robots == tuple(r.id for r in decl.robots)
    assert factory_view.version == len(factory_events)
    assert factory_view.map.static_blocked == tuple(sorted(decl.world.blocked))
    # every reported pose, plus each robot's declared start
    assert sum(len(p) for p in factory_view.poses.values()) == len(feedback) + len(decl.robots)
    last = feedback[-1]
    assert factory_view.pose_at(last.robot, last.tick).energy == last.energy
    logs = Counter(line.kind for line in factory_view.logs)
    facts = ledger_log_facts(factory_events)
    assert {k: logs[k] for k in ("commit", "rejection", "repair")} == {k: facts[k] for k in ("commit", "rejection", "repair")}
    assert facts["commit"] > 0 and facts["rejection"] > 0
    rejection = next(line for line in factory_view.logs if line.kind == "rejection")
    assert "failed" in rejection.text  # names the failing predicates


def test_commitments_carry_interval_path_and_outcome(factory_view: MissionView, factory_events: list) -> None:
    commits = [ev for _, ev in factory_events if isinstance(ev, Committed)]
    tasks = sum(1 for c in commits for t in c.delta_b.tasks if t.owner and t.start is not None)
    assert len(factory_view.commitments) == tasks
    done = [cm for cm in factory_view.commitments if cm.outcome == "completed"]
    assert done and all(cm.ended is not None and cm.ended >= cm.tick for cm in done)
    assert any(len(p) > 1 for cm in factory_view.commitments for p in cm.paths.values())
    final = factory_view.node_states(factory_view.end_tick)
    assert all(final[cm.node] == "completed" for cm in done)
    assert factory_view.sites and all(0 <= x <= factory_view.map.width * factory_view.map.cell_m
                                      for x, _, _ in factory_view.sites.values())


def test_a_view_stops_at_the_end_of_an_epoch(factory_ledger: Path, factory_events: list) -> None:
    seq = next(i for i, (_, ev) in enumerate(factory_events) if isinstance(ev, EpochEnded) and ev.epoch == 10)
    store, _ = open_ledger(factory_ledger, "r")
    with store:
        view = build_view(store.read(), epoch=10)
        head = list(store.read(seq, seq + 1))[0].hash
    assert view.version == seq + 1 and view.head_hash == head
    assert view.epochs[-1][0] == 10 and view.end_tick == factory_events[seq][1].tick
    again, _ = open_ledger(factory_ledger, "r")
    with again, pytest.raises(ViewError, match="epoch 100000 does not end"):
        build_view(again.read(), epoch=100000)


def test_a_broken_chain_is_an_error_not_a_partial_view(factory_ledger: Path) -> None:
    store, _ = open_ledger(factory_ledger, "r")
    with store:
        envs = list(store.read(0, 400))
    bad = envs[200]
    envs[200] = type(bad)(seq=bad.seq, kind=bad.kind, log_time=bad.log_time, payload=bad.payload,
                          prev_hash=bad.prev_hash, hash="0" * 64)
    with pytest.raises(ViewError, match="seq 20"):
        build_view(envs)


def test_a_ledger_without_a_declaration_is_an_error() -> None:
    with pytest.raises(ViewError, match="declares no mission"):
        build_view(MemoryStore().read())


def test_a_view_cut_mid_epoch_shows_the_states_at_its_last_event(factory_ledger: Path,
                                                                 factory_events: list) -> None:
    from governor.events import NodeTransitioned
    from governor.model import Trigger

    seq = next(i for i, (_, ev) in enumerate(factory_events)
               if isinstance(ev, NodeTransitioned) and ev.trigger is Trigger.START)
    store, _ = open_ledger(factory_ledger, "r")
    with store:
        view = build_view(store.read(0, seq + 1))
    assert view.version == seq + 1
    assert view.node_states(view.end_tick)[factory_events[seq][1].node] == "running"
