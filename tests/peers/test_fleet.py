"""Fleets over the in-memory bus (no network): robots grouped into fleets, each fleet one runner with one
verified replica, write the ledger the in-process run writes (robots one per runner) whatever the grouping; a
robot of a fleet that dies in a fault drill is the only one found lost, and the others of its fleet answer on
after it; and the robot-set syntax of `peer --robots` / `keys --fleet`."""

from __future__ import annotations

import threading
from typing import Any

import pytest

from forestboard.app.fleets import default_fleet_size, fleets_of, parse_fleet, robot_set
from forestboard.app.methods import method
from forestboard.app.session import run_mission
from forestboard.errors import UserError
from governor.events import FeedbackRecorded, MissionEnded, RobotLost, decode_event
from governor.service.journal import Journal
from governor.service.service import GovernorService
from ledger import MemoryStore
from peers.bus.memory import MemoryNetwork
from peers.convert import declare
from peers.errors import PeerError
from peers.robot.fleet import FleetRunner
from sim2d import generate


def fleet_mission(groups: list[list[str]], faults: dict[str, int] | None = None,
                  scenario: str = "small") -> tuple[list[Any], str]:
    """One lockstep seed-42 mission over the memory bus with one FleetRunner per group; its events."""
    scn = generate(scenario, 42)
    meth = method("ours")
    decl = declare(scn, "ours", beta=meth.beta)
    store = MemoryStore()
    journal = Journal(store, snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    service = GovernorService(net.bus(), journal, meth.cycle(42), answer_timeout=60.0, grace=0.5)
    service.start()
    runners = [FleetRunner(net.bus(), decl.mission, g, faults={r: s for r, s in (faults or {}).items() if r in g})
               for g in groups]
    threads = [threading.Thread(target=r.run, kwargs={"timeout": 120}, daemon=True) for r in runners]
    for t in threads:
        t.start()
    service.run()
    for t in threads:
        t.join(timeout=30)
    service.close()
    return [decode_event(bytes(e.payload)) for e in store.read(0, store.head().count)], store.head().hash


@pytest.mark.timeout(120)
def test_fleets_write_the_in_process_ledger_whatever_the_grouping(tmp_path: Any) -> None:
    reference = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "ref.mcap")
    robots = sorted(r.id for r in generate("small", 42).robots)
    for groups in ([robots], [robots[:4], robots[4:]], [robots[::2], robots[1::2]]):
        evs, head = fleet_mission(groups)
        assert len(evs) == reference.events and head == reference.head_hash, groups


@pytest.mark.timeout(120)
def test_a_robot_of_a_fleet_dies_alone() -> None:
    robots = sorted(r.id for r in generate("small", 42).robots)
    control, _ = fleet_mission([robots])
    assert not [e for e in control if isinstance(e, RobotLost)]  # the same fleet without the drill: none lost
    victim, at = robots[2], len(control) // 3
    evs, _ = fleet_mission([robots], faults={victim: at})
    lost = [(i, e.robot) for i, e in enumerate(evs) if isinstance(e, RobotLost)]
    assert [r for _, r in lost] == [victim]
    after = {e.robot for e in evs[lost[0][0]:] if isinstance(e, FeedbackRecorded)}
    assert after == set(robots) - {victim}  # the rest of its fleet answered on
    assert max(i for i, e in enumerate(evs) if isinstance(e, FeedbackRecorded) and e.robot == victim) < lost[0][0]
    assert isinstance(evs[-1], MissionEnded)


def test_a_fleet_refuses_what_it_cannot_run() -> None:
    net = MemoryNetwork()
    with pytest.raises(PeerError, match="at least one robot"):
        FleetRunner(net.bus(), "m", [])
    with pytest.raises(PeerError, match="does not run"):
        FleetRunner(net.bus(), "m", ["r01"], faults={"r02": 5})


def test_robot_sets() -> None:
    assert robot_set("r01-r04") == ["r01", "r02", "r03", "r04"]
    assert robot_set("r01-r03,r07, r09-r10,r02") == ["r01", "r02", "r03", "r07", "r09", "r10"]
    assert robot_set("r098-r101") == ["r098", "r099", "r100", "r101"]
    assert robot_set("arm-1-arm-3") == ["arm-1", "arm-2", "arm-3"]
    assert robot_set("arm-7") == ["arm-7"]  # no range: one id holding a dash
    for bad, why in (("", "names no robot"), ("r05-r01", "backwards"), ("r0-r99999", "more than 10,000"),
                     ("r01,a b", "not a robot id")):
        with pytest.raises(UserError, match=why):
            robot_set(bad)
    assert parse_fleet("r01-r02", 3) == ("fleet3", ["r01", "r02"])
    assert parse_fleet("north=r05,r07", 1) == ("north", ["r05", "r07"])
    with pytest.raises(UserError, match="not a valid fleet id"):
        parse_fleet("a/b=r01", 1)


def test_fleet_sizes() -> None:
    assert default_fleet_size(12, cores=2) == 6 and default_fleet_size(13, cores=2) == 7
    assert default_fleet_size(3, cores=8) == 1 and default_fleet_size(200, cores=1) == 200
    assert fleets_of(["r03", "r01", "r02"], 2) == {"fleet1": ["r01", "r02"], "fleet2": ["r03"]}
    with pytest.raises(UserError, match="at least 1"):
        fleets_of(["r01"], 0)


@pytest.mark.timeout(60)
def test_a_fleet_naming_a_robot_the_mission_lacks_says_so() -> None:
    scn = generate("small", 42)
    decl = declare(scn, "ours", beta=method("ours").beta)
    journal = Journal(MemoryStore(), snapshot_every=1000)
    journal.append([decl], 0)
    net = MemoryNetwork()
    service = GovernorService(net.bus(), journal, method("ours").cycle(42))
    service.start()
    try:
        with pytest.raises(PeerError, match="robot 'r99' is not part of mission"):
            FleetRunner(net.bus(), decl.mission, ["r01", "r99"], catch_up_timeout=10).run(timeout=10)
    finally:
        service.close()
