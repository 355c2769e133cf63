"""`forestboard run --agent scripted`: the agent is a declared source of the mission, in-process (a thread over
the memory bus) and as a `forestboard agent` process beside the robot processes (over mutual TLS, with its own
identity in the run's keys); both give the same lockstep ledger, and it is not the ledger of the run without it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.app.agents import AgentSpec
from forestboard.app.session import run_mission
from governor.events import AgentAnswered, MissionDeclared
from system_support import events, forestboard, read_ledger


@pytest.mark.network
@pytest.mark.timeout(400)
def test_run_with_the_scripted_agent_has_the_same_head_in_process_and_as_processes(tmp_path: Path) -> None:
    inproc = run_mission("factory", 42, "ours", peers="inproc", ledger=tmp_path / "inproc.mcap",
                         agent=AgentSpec())
    plain = run_mission("factory", 42, "ours", peers="inproc", ledger=tmp_path / "plain.mcap")
    done = forestboard("run", "factory", "--seed", "42", "--agent", "scripted", "--ledger",
                       str(tmp_path / "processes.mcap"), "--json", "--quiet", timeout=300)
    assert done.returncode == 0, done.stderr[-800:]
    procs = json.loads(done.stdout)
    assert procs["processes"] == 1 + -(-12 // procs["fleet_size"]) + 1 and procs["security"].startswith("mutual TLS")
    assert (procs["head_hash"], procs["events"]) == (inproc.head_hash, inproc.events)
    assert inproc.head_hash != plain.head_hash
    evs = events(read_ledger(tmp_path / "processes.mcap"))
    declared = next(e for e in evs if isinstance(e, MissionDeclared))
    assert declared.sources == ("agent",)
    answered = [e for e in evs if isinstance(e, AgentAnswered)]
    assert answered and {e.source for e in answered} == {"agent"}
    manifest = json.loads((tmp_path / "processes.keys" / "manifest.json").read_text())
    assert manifest["sources"] == ["agent"] and manifest["participants"]["agent"] == "source"
    # each child had its own bundle; none is left, nor any private key, and what is left proves authorship
    assert sorted(p.name for p in (tmp_path / "processes.keys").iterdir()) == [
        "ca.pem", "governor-signing.pub", "manifest.json"]
    replayed = forestboard("replay", str(tmp_path / "processes.mcap"), "--keys", str(tmp_path / "processes.keys"))
    assert replayed.returncode == 0 and "is signed by the governor key" in replayed.stdout, replayed.stdout[-400:]
