"""Lockstep that load cannot change, with real processes: a robot peer process (one robot, or the fleet process
hosting it) frozen with SIGSTOP for 3 s in the middle of a mission and then continued is a slow robot, not a lost one (its liveliness token outlives the
freeze: PEER_LEASE_MS and the governor's grace), so the mission's ledger ends with the same head hash as the
in-process run. The ledger itself shows that the barrier held: the epoch open when the robot was thawed had not
ended while it was frozen, and the robot's report for that epoch was recorded only after the thaw."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from system_support import child_pids, events, forestboard, read_ledger, read_ledger_count, wait_for

from forestboard.app.fleets import robot_set
from forestboard.app.joining import PEER_LEASE_MS
from governor.events import EpochEnded, EpochStarted, FeedbackRecorded, InputRejected, RobotLost

FREEZE_S = 3.0
GRACE_S = 2.0  # the governor's default --grace


def robot_peer_of(run_pid: int, robot: str) -> int | None:
    """The pid of the `forestboard peer --robot ROBOT` (or `--robots SET` holding ROBOT) process the run started,
    if it is up."""
    for pid in child_pids(run_pid):
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"peer" not in argv:
            continue
        if b"--robot" in argv and argv[argv.index(b"--robot") + 1] == robot.encode():
            return pid
        if b"--robots" in argv and robot in robot_set(argv[argv.index(b"--robots") + 1].decode()):
            return pid
    return None


def test_a_frozen_robot_outlives_the_freeze() -> None:
    """The token of a frozen peer vanishes only after ~0.95 x its lease (measured with zenoh); the freeze must end
    well before that plus the grace."""
    assert FREEZE_S < 0.95 * PEER_LEASE_MS / 1000


@pytest.mark.network
@pytest.mark.timeout(600)
@pytest.mark.parametrize("fleet_size", ["1", "6"], ids=["one-robot-process", "fleet-of-6"])
def test_a_robot_stopped_for_three_seconds_mid_mission_changes_nothing(tmp_path: Path, fleet_size: str) -> None:
    ref = forestboard("run", "factory", "--seed", "42", "--peers", "inproc", "--json", "--quiet",
                      "--ledger", str(tmp_path / "inproc.mcap"), timeout=300)
    assert ref.returncode == 0, ref.stderr[-800:]
    reference = json.loads(ref.stdout)
    ledger = tmp_path / "processes.mcap"
    run = subprocess.Popen([sys.executable, "-m", "forestboard", "run", "factory", "--seed", "42", "--peers",
                            "processes", "--fleet-size", fleet_size, "--json", "--quiet", "--ledger", str(ledger)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    victim: int | None = None
    try:
        middle = reference["events"] // 3
        assert wait_for(lambda: run.poll() is None and read_ledger_count(ledger) >= middle, 240, every=0.05), \
            "the processes run never reached the middle of the mission"
        victim = robot_peer_of(run.pid, "r03")
        assert victim is not None, "no peer process for r03"
        before = read_ledger_count(ledger)
        os.kill(victim, signal.SIGSTOP)
        time.sleep(FREEZE_S)  # the stimulus itself (how long the robot is frozen), not a synchronisation
        during = read_ledger_count(ledger)
        os.kill(victim, signal.SIGCONT)
        out, err = run.communicate(timeout=300)
    finally:
        if victim is not None:
            try:
                os.kill(victim, signal.SIGCONT)
            except ProcessLookupError:
                pass
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
    assert run.returncode == 0, err.decode()[-1500:]
    got = json.loads(out)
    evs = events(read_ledger(ledger))
    assert before < len(evs) and during < len(evs), "the freeze did not land mid-mission"
    assert not [e for e in evs if isinstance(e, RobotLost)], "a frozen robot was declared lost"
    held = max(i for i, e in enumerate(evs[:during]) if isinstance(e, EpochStarted))  # open at the thaw
    epoch = evs[held].epoch  # type: ignore[attr-defined]
    ended = next(i for i, e in enumerate(evs) if isinstance(e, EpochEnded) and e.epoch == epoch)
    reported = next(i for i, e in enumerate(evs)
                    if isinstance(e, FeedbackRecorded) and e.epoch == epoch and e.robot == "r03")
    assert during <= reported < ended, "the epoch open during the freeze ended without the frozen robot's report"
    assert not [e for e in evs if isinstance(e, InputRejected)]
    assert got["head_hash"] == reference["head_hash"]
    assert got["events"] == reference["events"]
