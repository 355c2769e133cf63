"""The fault campaign: schedules are a pure function of their seed and survive their JSON file; the checker names
what it finds; and a short campaign on Small (a fixed schedule, as CI runs it) holds every property."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from forestboard.app.chaos.campaign import Outcome
from forestboard.app.chaos.checker import PROPERTIES, check, ledger_hashes
from forestboard.app.chaos.schedule import KINDS, Fault, Schedule, generate_schedule, read_schedule

ROBOTS = ("r01", "r02", "r03", "r04", "r05", "r06")


def test_a_schedule_is_a_pure_function_of_its_seed_and_round_trips_through_its_file(tmp_path: Path) -> None:
    made = [generate_schedule("small", 42, s, ROBOTS, events=3165) for s in range(40)]
    assert made == [generate_schedule("small", 42, s, ROBOTS, events=3165) for s in range(40)]
    assert all(1 <= len(s.faults) <= 4 for s in made)
    assert all(158 <= f.at_seq <= 2373 for s in made for f in s.faults)
    assert {f.kind for s in made for f in s.faults} == set(KINDS)
    assert all(sum(f.kind == "kill" and f.target in ROBOTS for f in s.faults) <= 1 for s in made)
    for i, s in enumerate(made[:5]):
        s.write(tmp_path / f"s{i}.json")
        assert read_schedule(tmp_path / f"s{i}.json") == s
    only = generate_schedule("small", 42, 7, ROBOTS, kinds=("slow",))
    assert {f.kind for f in only.faults} == {"slow"}


def test_a_file_that_is_not_a_schedule_is_refused_in_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"scenario": "small", "seed": 42, "schedule_seed": 0,
                               "faults": [{"kind": "meteor", "target": "r01", "at_seq": 1, "duration_s": 1}]}))
    with pytest.raises(ValueError, match="unknown fault kinds"):
        read_schedule(bad)


def test_the_checker_names_the_property_the_schedule_the_fault_and_the_seq(tmp_path: Path) -> None:
    from forestboard.app.session import run_mission

    ledger = tmp_path / "run.mcap"
    run_mission("small", 42, "ours", ledger=ledger, secure=False)
    schedule = Schedule("small", 42, 5, (Fault("slow", "r02", 100, 2.0, 0.1, 50_000.0),))
    outcome = Outcome(ledger=ledger, exits={"governor": 0, "router": None, "r01": 0, "r03": 1})
    other = {0: "0" * 64}
    hashes = ledger_hashes(ledger)
    (tmp_path / "head-r01.json").write_text(json.dumps({"participant": "r01", "count": 10, "hash": hashes[9]}))
    (tmp_path / "head-r02.json").write_text(json.dumps({"participant": "r02", "count": 10, "hash": "f" * 64}))
    verdict = check(schedule, 5, outcome, tmp_path, other)
    props = {v.prop for v in verdict.violations}
    assert props <= set(PROPERTIES)
    assert {"verifies", "lockstep", "robots-exit"} <= props  # no key in tmp_path; another head; r03 exited 1
    lockstep = next(v for v in verdict.violations if v.prop == "lockstep")
    assert (lockstep.schedule, lockstep.seq, lockstep.event) == (5, 0, "mission-declared")
    assert "slow r02" in lockstep.fault and "schedule 5: lockstep violated" in lockstep.line()
    replica = [v for v in verdict.violations if v.prop == "replica-prefix"]
    assert [(v.seq, v.detail.split("'")[0]) for v in replica] == [(9, "robot r02")]
    assert verdict.metrics["completed"] == 75 and verdict.lost == []


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_short_campaign_on_small_holds_every_property(tmp_path: Path) -> None:
    schedule = Schedule("small", 42, 900, (
        Fault("pause", "router", 300, 12.0),
        Fault("partition", "r02", 600, 1.0),
        Fault("slow", "governor", 900, 3.0, 0.05, 200_000.0),
    ))
    schedule.write(tmp_path / "schedule.json")
    done = subprocess.run([sys.executable, "-m", "forestboard", "chaos", "--replay", str(tmp_path / "schedule.json"),
                           "--out", str(tmp_path / "out"), "--json"], capture_output=True, text=True, timeout=280)
    assert done.returncode == 0, done.stdout[-1500:] + done.stderr[-800:]
    result = json.loads(done.stdout)
    row = result["schedules"][0]
    assert row["violations"] == [] and row["lost"] == [] and row["applied"] == 3
    assert result["summary"]["properties_held"] == dict.fromkeys(PROPERTIES, 1)
    assert (tmp_path / "out" / "schedule-900" / "schedule.json").is_file()
    assert len(list((tmp_path / "out" / "schedule-900").glob("head-r0*.json"))) == 6


def test_shrinking_keeps_only_the_faults_the_failure_needs(tmp_path: Path) -> None:
    from forestboard.commands.chaos import _shrink

    culprit = Fault("pause", "router", 200, 15.0)
    sch = Schedule("small", 42, 3, (Fault("slow", "r01", 100, 2.0, 0.1, 1e5), culprit, Fault("kill", "r02", 300, 1.0)))
    runs: list[int] = []

    def judge(s: Schedule, _where: Path) -> tuple[None, Any]:
        runs.append(len(s.faults))
        return None, SimpleNamespace(violations=["v"] if culprit in s.faults else [])

    assert _shrink(sch, judge, tmp_path).faults == (culprit,)
    assert runs == [2, 1, 1]


@pytest.mark.parametrize("argv,says", [
    (("small", "--faults", "meteor"), "unknown kinds ['meteor']"),
    (("small", "--schedules", "0"), "at least 1"),
    ((), "name a SCENARIO"),
    (("--replay", "no-such-schedule.json"), "not a schedule file"),
])
def test_bad_campaign_input_is_one_line_and_exit_2(argv: tuple[str, ...], says: str,
                                                   capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    from forestboard.cli import main

    assert main(["chaos", *argv, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert says in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()
