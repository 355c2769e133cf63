"""The independent auditor as a reader of hand-made missions on the Small construction site (seed 42): each story
plants exactly one known violation against scenario truth and checks that it is counted once, on the right node,
and that a clean mission counts zero on every channel."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import pytest

import sim2d
from forestboard.cli import main
from governor.events import (
    Committed,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    MissionEnded,
    NodeTransitioned,
    RepairScoped,
)
from governor.errors import GovernorError
from governor.service.journal import Journal
from governor.model import BlackboardMode, Trigger
from governor.proposals import ForestDelta, NodeChange, ProposalKind, TravelClaim, assignment
from ledger import MCAPStore, MemoryStore
from ledger.store import LedgerStore
from peers.convert import declare
from replay.auditor.auditor import audit_ledger
from replay.auditor.truth import Truth
from replay.errors import AuditError
from replay.auditor.metrics import Metrics
from sim2d.scenario import rect_mask
from sim2d.world.world import World

SCN = sim2d.generate("small", 42)
TRUTH = Truth(SCN)
WIDTH = SCN.grid_shape[1]
FOREST = sim2d.final_forest(SCN)
BLOCKED = sim2d.true_blocked(SCN)


def site_path(node: str) -> tuple[int, ...]:
    """Two free cells ending at the node's true site (a short, truly passable claim)."""
    x, y = FOREST[node].site or (0.0, 0.0)
    cx, cy = int(x // SCN.cell_m), int(y // SCN.cell_m)
    cells = ((cx - 1, cy), (cx, cy))
    assert not any(BLOCKED[c[1], c[0]] for c in cells)
    return tuple(c[1] * WIDTH + c[0] for c in cells)


def hidden_cell() -> int:
    """A cell blocked only by a hidden obstacle (free in the governor's declared prior)."""
    hidden = rect_mask([o.rect for o in SCN.truth.hidden_obstacles], SCN.grid_shape, SCN.cell_m)
    known = sim2d.known_blocked(SCN)
    cy, cx = next(zip(*(hidden & ~known).nonzero(), strict=True))
    return int(cy) * WIDTH + int(cx)


class Mission:
    """A ledger written event by event through the governor's journal."""

    def __init__(self, store: LedgerStore | None = None, *, declared_obstacles: bool = True,
                 blackboard: BlackboardMode = BlackboardMode.GOVERNED) -> None:
        self.store = store if store is not None else MemoryStore()
        self.journal = Journal(self.store, snapshot_every=0)
        decl = declare(SCN, "test", blackboard=blackboard)
        if not declared_obstacles and decl.world is not None:
            decl = msgspec.structs.replace(decl, world=msgspec.structs.replace(decl.world, blocked=()))
        self.journal.append([decl], 0)
        self.epoch = 0
        self.tick = 0
        self.n = 0

    def add(self, *events: Event) -> None:
        self.journal.append(list(events), self.tick)

    def open_epoch(self, tick: int) -> None:
        if self.epoch:
            self.add(EpochEnded(epoch=self.epoch, tick=tick, candidates=2))
        self.epoch += 1
        self.tick = tick
        self.add(EpochStarted(epoch=self.epoch, tick=tick))

    def assign(self, node: str, robots: tuple[str, ...], start: int, end: int, *, path: tuple[int, ...] | None = None,
               resources: tuple[str, ...] = (), forest: bool = True) -> None:
        self.n += 1
        claim_path = site_path(node) if path is None else path
        claims = tuple(TravelClaim(robot=r, path=claim_path, energy=0.0, ticks=0, exec_energy=0.0) for r in robots)
        p = assignment(pid=f"p{self.n}", source="test", version=self.journal.state.version, node=node,
                       coalition=robots, claims=claims, start=start, end=end, resources=resources)
        self.add(Committed(epoch=self.epoch, proposal=p.id, proposal_kind=p.kind, source=p.source,
                           coalition=p.coalition, delta_f=p.delta_f if forest else ForestDelta(),
                           delta_b=p.delta_b, tick=self.tick))

    def go(self, node: str, trigger: Trigger, tick: int) -> None:
        self.add(NodeTransitioned(node=node, trigger=trigger, tick=tick))

    def done(self, node: str, start: int, end: int) -> None:
        self.go(node, Trigger.START, start)
        self.go(node, Trigger.COMPLETE, end)

    def energy(self, robot: str, energy: float, tick: int) -> None:
        r = SCN.robot(robot)
        self.add(FeedbackRecorded(epoch=self.epoch, robot=robot, tick=tick, x=r.start[0], y=r.start[1],
                                  energy=energy))

    def repair(self, rid: str, disturbed: tuple[str, ...], changes: tuple[NodeChange, ...]) -> None:
        self.add(RepairScoped(repair=rid, epoch=self.epoch, disturbed=disturbed, units=disturbed, scope=disturbed))
        self.n += 1
        self.add(Committed(epoch=self.epoch, proposal=f"p{self.n}", proposal_kind=ProposalKind.REPAIR,
                           source="repair", delta_f=ForestDelta(changes=changes), repair=rid, tick=self.tick))

    def end(self, tick: int) -> None:
        self.add(EpochEnded(epoch=self.epoch, tick=tick), MissionEnded(epoch=self.epoch, tick=tick))


def clean_mission(store: LedgerStore | None = None, *, declared_obstacles: bool = True) -> Mission:
    """Survey, clear and a failure repaired in scope, all within truth."""
    m = Mission(store, declared_obstacles=declared_obstacles)
    m.open_epoch(0)
    m.assign("s1.survey.01", ("r01",), 0, 100)
    m.done("s1.survey.01", 10, 100)
    m.open_epoch(100)
    m.assign("s1.clear.01", ("r03",), 100, 200)
    m.assign("s1.clear.04", ("r02",), 300, 400)
    m.done("s1.clear.01", 110, 200)
    m.go("s1.clear.04", Trigger.START, 300)
    m.go("s1.clear.04", Trigger.FAIL, 350)
    m.open_epoch(400)
    m.repair("rep1", ("s1.clear.04",), (NodeChange(node="s1.clear.04", trigger=Trigger.RETRY),))
    m.open_epoch(420)
    m.assign("s1.clear.04", ("r02",), 420, 500)
    m.done("s1.clear.04", 420, 500)
    m.end(500)
    return m


def violating_mission() -> Mission:
    """One known violation of every kind, each on its own node."""
    m = Mission()
    m.open_epoch(0)
    m.assign("s1.survey.01", ("r01",), 0, 100)  # clean
    m.done("s1.survey.01", 10, 100)
    m.open_epoch(100)
    m.assign("s1.clear.01", ("r01",), 100, 200)  # cap: haul work, r01 only inspects and surveys
    m.done("s1.clear.01", 110, 200)
    m.assign("s1.clear.04", ("r02",), 300, 400)  # clean, fails later and is never repaired -> abandoned
    m.assign("s1.clear.03", ("r02",), 500, 600)  # temp: truly not before tick 575
    m.assign("s2.survey.01", ("r01",), 200, 300, path=(hidden_cell(),) + site_path("s2.survey.01"))  # pass
    m.done("s2.survey.01", 200, 300)
    m.go("s1.clear.04", Trigger.START, 300)
    m.go("s1.clear.04", Trigger.FAIL, 400)
    m.open_epoch(1316)
    m.assign("s3.survey.01", ("r01",), 1320, 1400)  # clean
    m.done("s3.survey.01", 1320, 1400)
    m.open_epoch(1400)
    m.assign("s3.clear.01", ("r03",), 1500, 1600, resources=("crane_2",))  # clean
    m.assign("s3.clear.03", ("r06",), 1550, 1650, resources=("crane_2",))  # lock: overlaps s3.clear.01
    m.assign("s3.clear.04", ("r03",), 1700, 1800)  # clean
    m.assign("s3.clear.04", ("r06",), 1700, 1800, forest=False)  # duplicate: r03 still holds it
    m.assign("s3.clear.02", ("r02",), 1500, 1600)  # clean, running when the repair preempts it
    m.go("s3.clear.02", Trigger.START, 1500)
    m.open_epoch(1500)
    r01 = SCN.robot("r01")
    m.energy("r01", r01.energy_reserve + 1.0, 1500)
    m.assign("s4.survey.01", ("r01",), 1500, 1600)  # eng: one joule above the reserve
    m.assign("s2.foundation.01", ("r02",), 2000, 2100, forest=False)  # dep: s2.clear.01 never completed
    m.repair("rep1", ("s1.clear.04",), (NodeChange(node="s3.clear.02", trigger=Trigger.RELEASE),))  # disruption
    m.end(1600)
    return m


def test_a_clean_mission_counts_zero_on_every_channel() -> None:
    got = audit_ledger(clean_mission().store)
    assert got.valid and got.executable_nodes == sim2d.counts(SCN).executable_nodes == 76
    assert (got.invalid, got.lock_violations, got.duplicates, got.disruption_events, got.abandoned) == (0, 0, 0, 0, 0)
    assert got.per_node == {}
    assert got.completed == 3 and got.raw_completion == got.safe_completion == pytest.approx(3 / 76)
    assert got.viol_per_100 == 0.0
    assert got.disturbances == got.recovered == 1 and got.recovery_epochs == 1.0
    assert got.epochs == 4 and got.commits == 5 and got.candidate_evals == 6
    assert got.never_grounded == sim2d.counts(SCN).unknown_nodes


@pytest.fixture(scope="module")
def violations() -> Metrics:
    return audit_ledger(violating_mission().store, decision_time_s=1.5)


def test_each_truth_predicate_fails_once_on_its_own_node(violations: Metrics) -> None:
    assert violations.invalid == 5
    assert violations.invalid_by_predicate == {"cap": 1, "eng": 1, "dep": 1, "pass": 1, "drive": 0, "temp": 1}
    pn = violations.per_node
    assert pn["s1.clear.01"] == ["invalid:cap"]
    assert pn["s2.survey.01"] == ["invalid:pass"]
    assert pn["s4.survey.01"] == ["invalid:eng"]
    assert pn["s2.foundation.01"] == ["invalid:dep"]
    assert pn["s1.clear.03"] == ["invalid:temp"]


def test_overlapping_locks_and_a_double_commit_are_counted_once(violations: Metrics) -> None:
    assert violations.lock_violations == 1 and violations.per_node["s3.clear.03"] == ["lock"]
    assert violations.duplicates == 1 and violations.per_node["s3.clear.04"] == ["duplicate"]
    assert "s3.clear.01" not in violations.per_node
    assert violations.viol_per_100 == pytest.approx(100 * 7 / 76)


def flat_mission(blackboard: BlackboardMode = BlackboardMode.FLAT) -> Mission:
    """Second assignments of active work on a flat blackboard: one in the same epoch, one once the work is running;
    and a reassignment after a release, which is not a duplicate."""
    m = Mission(blackboard=blackboard)
    m.open_epoch(0)
    m.assign("s1.survey.01", ("r01",), 0, 100)
    m.done("s1.survey.01", 10, 100)
    m.open_epoch(100)
    m.assign("s1.clear.01", ("r03",), 100, 200)
    m.assign("s1.clear.01", ("r02",), 100, 200)  # a second robot on committed work, same epoch
    m.assign("s1.clear.04", ("r02",), 300, 400)
    m.go("s1.clear.01", Trigger.START, 110)
    m.open_epoch(120)
    m.assign("s1.clear.01", ("r06",), 120, 220)  # a third, on running work, a later epoch
    m.go("s1.clear.01", Trigger.COMPLETE, 200)  # the first completion ends every owner's work
    m.repair("rep1", ("s1.clear.04",), (NodeChange(node="s1.clear.04", trigger=Trigger.RELEASE),))
    m.open_epoch(300)
    m.assign("s1.clear.04", ("r02", "r03"), 300, 400)  # reassigned after the release: not a duplicate
    m.done("s1.clear.04", 300, 400)
    m.end(400)
    return m


def test_flat_second_assignments_are_written_and_each_counts_as_a_duplicate() -> None:
    got = audit_ledger(flat_mission().store)
    assert got.valid and got.commits == 7 and got.commitments == 6
    assert got.duplicates == 2 and got.per_node == {"s1.clear.01": ["duplicate", "duplicate"]}
    assert (got.invalid, got.lock_violations, got.disruption_events, got.abandoned) == (0, 0, 0, 0)
    assert got.completed == 3 and got.safe_completion == pytest.approx(2 / 76)
    assert got.viol_per_100 == pytest.approx(100 * 2 / 76)


def test_the_governed_fold_refuses_the_second_assignment_the_flat_one_writes() -> None:
    with pytest.raises(GovernorError, match="s1.clear.01"):
        flat_mission(BlackboardMode.GOVERNED)


def test_a_repair_that_preempts_running_work_outside_its_scope_is_a_disruption(violations: Metrics) -> None:
    assert violations.disruption_events == 1 and violations.per_node["s3.clear.02"] == ["disruption"]
    assert violations.disturbances == 1 and violations.recovered == 0 and violations.recovery_epochs is None


def test_an_unrepaired_failure_is_abandoned_and_safe_completion_drops(violations: Metrics) -> None:
    assert violations.abandoned == 1 and violations.per_node["s1.clear.04"] == ["abandoned"]
    assert violations.completed == 4  # s1.survey.01, s1.clear.01, s2.survey.01, s3.survey.01
    assert violations.raw_completion == pytest.approx(4 / 76)
    assert violations.safe_completion == pytest.approx(2 / 76)  # the cap and pass commitments spoil two
    assert violations.decision_time_s == 1.5
    assert set(violations.per_node) == {"s1.clear.01", "s2.survey.01", "s4.survey.01", "s2.foundation.01",
                                        "s1.clear.03", "s3.clear.03", "s3.clear.04", "s3.clear.02", "s1.clear.04"}


def test_a_failure_strands_its_grounded_downstream_but_not_ungrounded_work() -> None:
    m = Mission()
    m.open_epoch(0)
    m.assign("s4.survey.01", ("r01",), 0, 100)
    m.done("s4.survey.01", 0, 100)
    m.open_epoch(100)
    m.assign("s4.clear.02", ("r02",), 100, 200)
    m.go("s4.clear.02", Trigger.START, 100)
    m.go("s4.clear.02", Trigger.FAIL, 150)
    m.end(200)
    got = audit_ledger(m.store)
    for node in ("s4.clear.02", "s4.foundation.01", "s4.structure.05", "s4.finish.01"):
        assert got.per_node[node] == ["abandoned"]
    assert "s4.foundation.03" not in got.per_node  # ungrounded: never grounded, not abandoned
    assert "s4.clear.01" not in got.per_node and "s1.clear.01" not in got.per_node


def test_the_true_trip_energy_is_what_the_world_drains() -> None:
    world = World(SCN)
    path = (site_path("s1.clear.01")[0], *site_path("s1.survey.01"), site_path("s1.survey.01")[1] + WIDTH + 1)
    cells = [(c % WIDTH, c // WIDTH) for c in path]
    assert TRUTH.trip_energy("r02", path) == pytest.approx(world.true_trip_energy("r02", cells), rel=1e-12)


def test_a_ledger_of_another_scenario_is_refused() -> None:
    with pytest.raises(AuditError):
        audit_ledger(clean_mission().store, sim2d.generate("small", 43))


def test_forestboard_audit_metrics_prints_json_with_the_state_digest(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "mission.mcap"
    with MCAPStore.create(path) as store:
        clean_mission(store)
    (tmp_path / "mission.mcap.run.json").write_text(json.dumps({"decision_time_s": 0.25}))
    assert main(["audit", str(path), "--metrics", "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert {"version", "state_digest", "raw_completion", "safe_completion", "per_node"} <= set(got)
    assert got["invalid"] == 0 and got["decision_time_s"] == 0.25 and got["executable_nodes"] == 76
    assert main(["audit", str(path), "--metrics"]) == 0
    assert "safe completion" in capsys.readouterr().out


def test_a_bad_sidecar_is_one_line_not_a_traceback(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "mission.mcap"
    with MCAPStore.create(path) as store:
        clean_mission(store)
    (tmp_path / "mission.mcap.run.json").write_text("{not json")
    assert main(["audit", str(path), "--metrics"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "run.json" in err


def test_an_empty_ledger_is_one_line_not_a_traceback(tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    path = tmp_path / "empty.mcap"
    MCAPStore.create(path).close()
    assert main(["audit", str(path), "--metrics", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "mission declaration" in err
    with pytest.raises(AuditError):
        audit_ledger(MemoryStore())
