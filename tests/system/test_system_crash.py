"""Crash safety with real processes and SIGKILL. The governor is killed at several points of a lockstep mission
(just after its declaration, mid-mission, again right after a restart, near the end) and restarted with
`--resume` on the same ledger and endpoint, while its twelve robot peer processes live on: nothing a peer had
received is lost or rewritten, no proposal is committed twice, the chain stays valid, and the final ledger is
byte-identical to an uninterrupted run. A robot peer killed mid-mission is detected after the grace period, its
work is repaired within the bounded scope, and the mission ends with no disruption of protected work."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import pytest
from system_support import (
    Mission, events, forestboard, mission_processes, read_ledger, read_ledger_count, sigkill, wait_for,
)

from forestboard.app.session import run_mission
from governor.events import Committed, InputRejected, MissionEnded, RepairScoped, RobotLost
from governor.model import NodeState
from ledger import MCAPStore, open_ledger
from replay.auditor.auditor import audit_ledger
from replay.rebuild import rebuild


def wait_events(m: Mission, n: int, timeout: float = 240.0) -> None:
    """Until the ledger holds at least n events (bounded; fails with the governor's log)."""
    assert m.governor is not None
    ok = wait_for(lambda: m.governor.poll() is None and read_ledger_count(m.ledger) >= n, timeout, every=0.05)
    assert ok, f"ledger never reached {n} events (governor rc {m.governor.poll()}): {m.governor_log()[-800:]}"


def finish(m: Mission, timeout: float = 300.0) -> None:
    """The governor and every live peer exit 0 (bounded)."""
    assert m.governor is not None
    assert wait_for(lambda: m.governor.poll() is not None, timeout, every=0.1), "governor never finished"
    assert m.governor.returncode == 0, m.governor_log()[-1500:]
    for rid, p in m.peers.items():
        if p.returncode == -9:
            continue
        assert wait_for(lambda p=p: p.poll() is not None, 30, every=0.1), f"peer {rid} never finished"
        assert p.returncode == 0, f"peer {rid} exited {p.returncode}: {m.peer_log(rid)[-800:]}"


def assert_valid(path: Path) -> dict[str, object]:
    done = forestboard("replay", str(path), "--json")
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(done.stdout)


def commits_once(envs: list) -> None:  # type: ignore[type-arg]
    counts = Counter(e.proposal for e in events(envs) if isinstance(e, Committed))
    assert counts and max(counts.values()) == 1, [p for p, c in counts.items() if c > 1]


def busiest_robot(path: Path) -> tuple[str, str]:
    """The robot whose committed, unfinished work runs longest past the current tick (two epochs at least), or
    "" when none has that much left; with the node it works on."""
    store, _rec = open_ledger(path, "r")
    with store:
        state = rebuild(store).state
    assert state.mission is not None
    margin = 2 * state.mission.params.epoch_ticks
    left = {rid: max(((t.end, t.node) for t in r.trace if state.forest.nodes[t.node].state is not NodeState.COMPLETED),
                     default=(0, "")) for rid, r in state.board.robots.items() if r.status != "lost"}
    best = max(sorted(left), key=lambda rid: left[rid][0], default="")
    return (best, left[best][1]) if best and left[best][0] - state.clock.tick >= margin else ("", "")


@pytest.mark.network
@pytest.mark.timeout(900)
def test_governor_killed_and_resumed_loses_nothing_and_ends_identical(tmp_path: Path) -> None:
    reference = run_mission("factory", 42, "ours", peers="inproc", ledger=tmp_path / "reference.mcap")
    ref = read_ledger(Path(reference.ledger))
    total = len(ref)
    # kill points: after the declaration (peers not joined yet), mid-mission, right after a restart (during its
    # re-announce), and near the end
    plan: list[int | None] = [1, total // 4, None, total // 2, total - 40]
    with mission_processes("factory", 42, tmp_path / "crash") as m:
        m.start_governor()
        assert m.wait_listening()
        for rid in m.robots:
            m.start_peer(rid)
        kept: list = []  # type: ignore[type-arg]
        for at in plan:
            if at is not None:
                wait_events(m, at)
            assert m.governor is not None
            sigkill(m.governor)
            prefix = read_ledger(m.ledger)
            # what was acknowledged before is still there, unchanged; what is there is the uninterrupted run's
            assert len(prefix) >= len(kept)
            assert [e.hash for e in prefix] == [e.hash for e in ref[:len(prefix)]]
            kept = prefix
            m.start_governor(resume=True)
            assert m.wait_listening(), m.governor_log()[-800:]
        finish(m)
        final = read_ledger(m.ledger)
        assert len(final) == total
        assert [e.hash for e in final] == [e.hash for e in ref]
        commits_once(final)
        replayed = assert_valid(m.ledger)
        assert replayed["head_hash"] == reference.head_hash
        assert replayed["state_digest"] == reference.state_digest
        for rid in m.robots:  # every peer's verified replica extended to the end: it never saw a rewritten event
            assert "refused" not in m.peer_log(rid), m.peer_log(rid)[-800:]


def active_at_loss(path: Path, robot: str) -> tuple[int, set[str]] | None:
    """When the ledger records `robot` lost: (seq of its RobotLost, the nodes it still had committed or running
    just before); None while it has not been found lost."""
    envs = read_ledger(path)
    at = next((i for i, e in enumerate(events(envs)) if isinstance(e, RobotLost) and e.robot == robot), None)
    if at is None:
        return None
    store, _rec = open_ledger(path, "r")
    with store:
        state = rebuild(store, at).state
    active = (NodeState.COMMITTED, NodeState.RUNNING)
    return at, {n for n, t in state.board.tasks.items() if robot in t.owner and state.forest.nodes[n].state in active}


@pytest.mark.network
@pytest.mark.timeout(600)
def test_robot_killed_mid_mission_is_lost_and_its_work_repaired_in_scope(tmp_path: Path) -> None:
    """The victim is picked with work far from done, and the ledger then says whether that work was still active
    when the robot was found lost (a loaded machine may let it finish first): if not, another robot is picked,
    so the test never rests on how fast the machine is."""
    with mission_processes("factory", 42, tmp_path / "robot") as m:
        m.start_governor()
        assert m.wait_listening()
        for rid in m.robots:
            m.start_peer(rid)
        wait_events(m, 300)
        victim, node, tried = "", "", []
        for _attempt in range(3):
            found: list[tuple[str, str]] = []
            assert wait_for(lambda: bool(found.append(busiest_robot(m.ledger)) or found[-1][0]), 120, every=0.02), \
                "no robot had work left that runs two epochs past the current tick"
            victim, node = found[-1]
            sigkill(m.peers[victim])
            seen: list[tuple[int, set[str]] | None] = []
            assert wait_for(lambda: bool(seen.append(active_at_loss(m.ledger, victim)) or seen[-1]), 120, every=0.1), \
                f"{victim} was killed but never recorded lost"
            tried.append((victim, node))
            if node in seen[-1][1]:  # type: ignore[index]
                break
        else:
            pytest.fail(f"every victim finished its node before it was found lost: {tried}")
        finish(m)
        envs = read_ledger(m.ledger)
    evs = events(envs)
    lost = [i for i, e in enumerate(evs) if isinstance(e, RobotLost) and e.robot == victim]
    assert len(lost) == 1
    repairs = [e for e in evs[lost[0]:] if isinstance(e, RepairScoped)]
    assert any(node in r.disturbed for r in repairs), f"{victim}'s node {node} was never scoped for repair"
    repair_ids = {r.repair for r in repairs}
    assert any(isinstance(e, Committed) and e.repair in repair_ids for e in evs[lost[0]:])
    after = [e for e in evs[lost[0] + 1:] if isinstance(e, Committed)]
    assert after and all(victim not in e.coalition for e in after)
    assert isinstance(evs[-1], MissionEnded)
    commits_once(envs)
    assert_valid(m.ledger)
    with MCAPStore.open(m.ledger, "r") as store:
        metrics = audit_ledger(store)
    assert metrics.disruption_events == 0
    assert metrics.invalid == 0 and metrics.duplicates == 0


@pytest.mark.network
@pytest.mark.timeout(360)
def test_robot_that_dies_while_the_governor_is_down_is_lost_not_waited_for(tmp_path: Path) -> None:
    with mission_processes("small", 42, tmp_path / "down") as m:
        m.start_governor()
        assert m.wait_listening()
        for rid in m.robots:
            m.start_peer(rid)
        wait_events(m, 150)
        sigkill(m.governor)  # type: ignore[arg-type]
        victim = m.robots[-1]
        sigkill(m.peers[victim])
        before = read_ledger_count(m.ledger)
        m.start_governor(resume=True, extra=("--join-timeout", "5"))
        finish(m, timeout=240)
        evs = events(read_ledger(m.ledger))
    lost = [i for i, e in enumerate(evs) if isinstance(e, RobotLost) and e.robot == victim]
    assert len(lost) == 1 and lost[0] >= before
    # lost at the first epoch after the restart: no epoch waited out the answer timeout for it
    assert not [e for e in evs if isinstance(e, InputRejected) and e.reason.startswith("missing")]
    assert isinstance(evs[-1], MissionEnded)
    commits_once(read_ledger(m.ledger))
    assert_valid(m.ledger)
