"""Auditor stories for the judgements that look past the commit tick and past the ownership rule: a commitment
driven into a window that opens mid-path, a trajectory that leaves its claimed path, a scout across a hidden
obstacle, a knowable vs an unforeseeable crossing, and declarations that differ in one parameter or only in
stress. Each builds a tiny ledger through the governor's journal and checks the independent auditor's verdict."""

from __future__ import annotations

import msgspec
import pytest

import sim2d
from governor.events import Committed, EpochEnded, EpochStarted, Event, FeedbackRecorded, MissionEnded
from governor.service.journal import Journal
from governor.model import Attributes, Contract, NodeSpec, Trigger
from governor.events import NodeTransitioned
from governor.proposals import ForestDelta, ProposalKind, TravelClaim, assignment
from ledger import MemoryStore
from peers.convert import declare
from replay.auditor.auditor import audit_ledger
from replay.errors import AuditError
from replay.auditor.truth import Truth
from sim2d.scenario import Scenario, rect_mask


class Ledger:
    """A ledger of one scenario written event by event through the governor's journal."""

    def __init__(self, scn: Scenario, decl_scn: Scenario | None = None, hazards: str = "declared") -> None:
        self.scn, self.store = scn, MemoryStore()
        self.journal = Journal(self.store, snapshot_every=0)
        self.width = scn.grid_shape[1]
        self.journal.append([declare(decl_scn or scn, "test", hazards=hazards)], 0)
        self.epoch = self.tick = self.n = 0

    def add(self, *events: Event) -> None:
        self.journal.append(list(events), self.tick)

    def epoch_at(self, tick: int) -> None:
        if self.epoch:
            self.add(EpochEnded(epoch=self.epoch, tick=tick))
        self.epoch, self.tick = self.epoch + 1, tick
        self.add(EpochStarted(epoch=self.epoch, tick=tick))

    def cell(self, cx: int, cy: int) -> int:
        return cy * self.width + cx

    def assign(self, node: str, robot: str, path: tuple[int, ...], start: int, end: int, *, forest: bool = True) -> None:
        self.n += 1
        claims = (TravelClaim(robot=robot, path=path, energy=0.0, ticks=0, exec_energy=0.0),)
        p = assignment(pid=f"p{self.n}", source="test", version=self.journal.state.version, node=node,
                       coalition=(robot,), claims=claims, start=start, end=end)
        self.add(Committed(epoch=self.epoch, proposal=p.id, proposal_kind=p.kind, source=p.source,
                           coalition=p.coalition, delta_f=p.delta_f if forest else ForestDelta(),
                           delta_b=p.delta_b, tick=self.tick))

    def pose(self, robot: str, cell: int, tick: int) -> None:
        cm = self.scn.cell_m
        x, y = (cell % self.width + 0.5) * cm, (cell // self.width + 0.5) * cm
        self.add(FeedbackRecorded(epoch=self.epoch, robot=robot, tick=tick, x=x, y=y, energy=1000.0))

    def go(self, node: str, trigger: Trigger, tick: int) -> None:
        self.add(NodeTransitioned(node=node, trigger=trigger, tick=tick))

    def end(self, tick: int) -> None:
        self.add(EpochEnded(epoch=self.epoch, tick=tick), MissionEnded(epoch=self.epoch, tick=tick))


MEDIUM = sim2d.generate("medium", 42)
SMALL = sim2d.generate("small", 42)


def _window() -> tuple[sim2d.Fault, tuple[int, int], tuple[int, int]]:
    """The declared hazard window of Medium 42, a free cell outside it and a cell inside it (free before it opens)."""
    fault = next(f for f in MEDIUM.faults if f.kind == "hazard" and f.lifetime and f.rect is not None)
    assert fault.rect is not None
    inside = rect_mask([fault.rect], MEDIUM.grid_shape, MEDIUM.cell_m)
    static = sim2d.true_blocked(MEDIUM)
    cy, cx = next(zip(*(inside & ~static).nonzero(), strict=True))
    outside = next((x, int(cy)) for x in range(int(cx) - 1, -1, -1) if not inside[cy, x] and not static[cy, x])
    return fault, outside, (int(cx), int(cy))


def test_a_commitment_driven_into_a_window_that_opens_mid_path_is_knowably_invalid() -> None:
    fault, (ox, oy), (ix, iy) = _window()
    m = Ledger(MEDIUM)
    path = (m.cell(ox, oy), m.cell(ix, iy))
    t0 = fault.tick - 20
    assert not Truth(MEDIUM).path_blocked(path, t0)  # the commit-tick check alone finds nothing
    m.epoch_at(t0)
    m.assign("s1.survey.01", "r01", path, fault.tick + 10, fault.tick + 50, forest=False)
    m.pose("r01", path[0], t0)
    m.pose("r01", path[0], fault.tick + 5)  # still on its first cell when the window opens
    m.epoch_at(fault.tick + 10)
    m.pose("r01", path[1], fault.tick + 10)  # arrived: it drove into the open window
    m.end(fault.tick + 60)
    got = audit_ledger(m.store)
    assert got.invalid == 1 and got.invalid_by_predicate["pass"] == 1
    assert got.per_node["s1.survey.01"] == ["invalid:pass"]
    assert (got.invalid_knowable, got.invalid_unforeseeable) == (1, 0)  # the window was declared


def _drive_into_the_window(hazards: str, report: bool) -> tuple[int, int]:
    """The mid-path window story in a hazard mode, a robot reporting the hazard before the crossing when `report`:
    (invalid_knowable, invalid_unforeseeable)."""
    from governor.events import HazardSeen

    fault, (ox, oy), (ix, iy) = _window()
    m = Ledger(MEDIUM, hazards=hazards)
    path = (m.cell(ox, oy), m.cell(ix, iy))
    m.epoch_at(fault.tick + 1)  # the window is open
    if report:
        m.add(FeedbackRecorded(epoch=m.epoch, robot="r02", tick=fault.tick + 1, x=0.5, y=0.5, energy=1000.0,
                               observations=(HazardSeen(cells=(path[1],),
                                                         until=fault.tick + (fault.lifetime or 0)),)))
    m.assign("s1.survey.01", "r01", path, fault.tick + 10, fault.tick + 50, forest=False)
    m.pose("r01", path[0], fault.tick + 1)
    m.epoch_at(fault.tick + 10)
    m.pose("r01", path[1], fault.tick + 10)
    m.end(fault.tick + 60)
    got = audit_ledger(m.store)
    assert got.invalid == 1 and got.per_node["s1.survey.01"] == ["invalid:pass"]
    return got.invalid_knowable, got.invalid_unforeseeable


def test_in_sensed_mode_a_scheduled_window_is_knowable_only_once_a_robot_reported_it() -> None:
    assert _drive_into_the_window("declared", report=False) == (1, 0)
    assert _drive_into_the_window("sensed", report=False) == (0, 1)  # nobody declared or reported it
    assert _drive_into_the_window("sensed", report=True) == (1, 0)


def test_a_path_crossed_before_the_window_opens_is_clean() -> None:
    fault, (ox, oy), (ix, iy) = _window()
    m = Ledger(MEDIUM)
    path = (m.cell(ox, oy), m.cell(ix, iy), m.cell(ox - 1, oy))
    t0 = fault.tick - 40
    m.epoch_at(t0)
    m.assign("s1.survey.01", "r01", path, t0 + 20, t0 + 30, forest=False)
    m.pose("r01", path[1], t0 + 10)
    m.pose("r01", path[2], t0 + 20)  # past the window's cells before it opens, and stays outside
    m.end(fault.tick + 60)
    assert audit_ledger(m.store).invalid == 0


def test_a_window_over_the_path_that_closes_before_the_robot_departs_is_clean() -> None:
    """A robot sets off when its entry's start comes, not at the commit: a window open over the path only while it
    waits does not make the commitment invalid; the same window while it drives does."""
    fault, (ox, oy), (ix, iy) = _window()
    closes = fault.tick + (fault.lifetime or 0)

    def invalid(start: int) -> int:
        m = Ledger(MEDIUM)
        path = (m.cell(ox, oy), m.cell(ix, iy), m.cell(ox - 1, oy))
        m.epoch_at(fault.tick - 20)  # committed before the window opens
        m.assign("s1.survey.01", "r01", path, start, start + 40, forest=False)
        m.pose("r01", path[0], fault.tick - 20)
        m.epoch_at(start)
        m.pose("r01", path[2], start + 20)
        m.end(start + 60)
        return audit_ledger(m.store).invalid

    assert invalid(closes + 5) == 0  # waits out the window, then drives
    assert invalid(fault.tick + 1) == 1  # drives while the window is open


def _free_site_path(scn: Scenario, node: str) -> tuple[int, ...]:
    x, y = sim2d.final_forest(scn)[node].site or (0.0, 0.0)
    cx, cy = int(x // scn.cell_m), int(y // scn.cell_m)
    w = scn.grid_shape[1]
    return ((cy * w + cx - 1), cy * w + cx)


def test_a_trajectory_that_leaves_its_claimed_path_into_a_known_obstacle_is_flagged() -> None:
    m = Ledger(SMALL)
    known = sim2d.known_blocked(SMALL)
    cy, cx = next(zip(*known.nonzero(), strict=True))
    off = m.cell(int(cx), int(cy))
    path = _free_site_path(SMALL, "s1.survey.01")
    assert off not in path
    m.epoch_at(0)
    m.assign("s1.survey.01", "r01", path, 20, 100)
    m.go("s1.survey.01", Trigger.START, 20)  # sets off at its entry's start
    m.pose("r01", off, 30)  # reported standing in a declared obstacle, off its claimed path
    m.go("s1.survey.01", Trigger.COMPLETE, 100)
    m.end(100)
    got = audit_ledger(m.store)
    assert got.per_node["s1.survey.01"] == ["invalid:drive"] and got.invalid_by_predicate["drive"] == 1
    assert (got.invalid, got.invalid_knowable) == (1, 1)
    assert got.safe_completion == 0.0


def _hidden_cell(scn: Scenario) -> int:
    hidden = rect_mask([o.rect for o in scn.truth.hidden_obstacles], scn.grid_shape, scn.cell_m)
    cy, cx = next(zip(*(hidden & ~sim2d.known_blocked(scn)).nonzero(), strict=True))
    return int(cy) * scn.grid_shape[1] + int(cx)


def test_a_scout_across_a_hidden_obstacle_is_judged_and_unforeseeable() -> None:
    m = Ledger(SMALL)
    m.epoch_at(0)
    hidden = _hidden_cell(SMALL)
    w, cm = SMALL.grid_shape[1], SMALL.cell_m
    sid = f"scout.s1.clear.01.{hidden}"
    spec = NodeSpec(id=sid, parent="s1", tree="s1", executable=True, contract=Contract(summary="scout"),
                    attrs=Attributes(x=(hidden % w + 0.5) * cm, y=(hidden // w + 0.5) * cm, work=1.0))
    m.add(Committed(epoch=1, proposal="scout", proposal_kind=ProposalKind.DIAGNOSE, source="r01",
                    delta_f=ForestDelta(insert=(spec,)), tick=0))
    m.assign(sid, "r01", (hidden - 1, hidden), 10, 20, forest=False)
    m.end(30)
    got = audit_ledger(m.store)
    assert got.unaudited_commitments == 0 and got.commitments == 1
    assert got.per_node[sid] == ["invalid:pass"]
    assert (got.invalid, got.invalid_knowable, got.invalid_unforeseeable) == (1, 0, 1)


def test_a_crossing_of_a_reported_obstacle_is_knowable() -> None:
    from governor.events import ObstacleSeen

    m = Ledger(SMALL)
    hidden = _hidden_cell(SMALL)
    m.epoch_at(0)
    r = SMALL.robot("r02")
    m.add(FeedbackRecorded(epoch=1, robot="r02", tick=0, x=r.start[0], y=r.start[1], energy=1000.0,
                           observations=(ObstacleSeen(cells=(hidden,)),)))
    m.assign("s1.survey.01", "r01", (hidden - 1, hidden, *_free_site_path(SMALL, "s1.survey.01")), 10, 50)
    m.end(60)
    got = audit_ledger(m.store)
    assert got.per_node["s1.survey.01"] == ["invalid:pass"]
    assert (got.invalid_knowable, got.invalid_unforeseeable) == (1, 0)


def test_a_declaration_differing_in_one_parameter_is_refused_with_its_reason() -> None:
    decl = declare(SMALL, "test")
    robots = tuple(msgspec.structs.replace(r, power=r.power + 1.0) if r.id == "r01" else r for r in decl.robots)
    store = MemoryStore()
    Journal(store, snapshot_every=0).append([msgspec.structs.replace(decl, robots=robots)], 0)
    with pytest.raises(AuditError, match="robot r01 power"):
        audit_ledger(store)


def test_a_declaration_of_another_stress_level_is_refused() -> None:
    stressed = sim2d.generate("medium", 42, 0.5)
    m = Ledger(stressed)
    m.epoch_at(0)
    m.end(10)
    # the declaration carries its stress: the auditor regenerates at it and the ledger is that scenario's
    assert m.journal.state.version and audit_ledger(m.store).invalid == 0
    assert audit_ledger(m.store, stressed).invalid == 0
    with pytest.raises(AuditError, match="mission stress 0.5 .scenario: 0.0."):
        audit_ledger(m.store, MEDIUM)


def test_a_declaration_that_differs_only_in_its_stress_field_is_refused_with_the_difference() -> None:
    decl = declare(sim2d.generate("factory", 42, 0.5), "test")
    assert decl.stress == 0.5
    for forged in (msgspec.structs.replace(decl, stress=msgspec.UNSET), msgspec.structs.replace(decl, stress=1.0)):
        store = MemoryStore()
        Journal(store, snapshot_every=0).append([forged], 0)
        with pytest.raises(AuditError, match="stress"):
            audit_ledger(store)


def test_stress_0_and_declared_hazards_leave_the_declaration_bytes_unchanged() -> None:
    decl = declare(SMALL, "test")
    assert decl.stress is msgspec.UNSET and decl.hazards is msgspec.UNSET
    raw = msgspec.json.encode(decl)
    assert b'"stress"' not in raw and b'"hazards"' not in raw


def test_sensed_hazards_declare_no_window_and_the_auditor_checks_the_mode() -> None:
    declared, sensed = declare(MEDIUM, "test"), declare(MEDIUM, "test", hazards="sensed")
    assert any(c.guard == "window" for c in declared.constraints) and sensed.constraints == ()
    assert sensed.hazards == "sensed"
    for decl, ok in ((sensed, True), (declared, True), (msgspec.structs.replace(sensed, hazards=msgspec.UNSET), False),
                     (msgspec.structs.replace(declared, hazards="sensed"), False)):
        store = MemoryStore()
        Journal(store, snapshot_every=0).append([decl], 0)
        if ok:
            assert audit_ledger(store).invalid == 0
        else:
            with pytest.raises(AuditError, match="site schedule"):
                audit_ledger(store)
    with pytest.raises(ValueError, match="hazards"):
        declare(MEDIUM, "test", hazards="guessed")
