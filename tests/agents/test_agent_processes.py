"""The scripted agent as a process (`forestboard agent`) beside a governor process and robot peer processes over
Zenoh on loopback: the lockstep ledger ends with the same head hash as the in-process run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from agent_support import free_endpoint, read_ledger, run_mission
from peers.sources.agent import AgentClient
from peers.sources.agent_backends import ScriptedBackend
from sim2d import generate


def spawn(log: Path, *args: str) -> subprocess.Popen[bytes]:
    with log.open("wb") as err:
        return subprocess.Popen([sys.executable, "-m", "forestboard", *args], stdout=subprocess.DEVNULL, stderr=err)


@pytest.mark.network
@pytest.mark.timeout(600)
def test_a_lockstep_run_with_the_scripted_agent_has_the_same_head_in_process_and_as_processes(
        tmp_path: Path) -> None:
    reference = run_mission({"agent": lambda bus, m: AgentClient(bus, m, "agent", ScriptedBackend())})
    ep = free_endpoint()
    ledger = tmp_path / "agent.mcap"
    gov = spawn(tmp_path / "governor.err", "governor", "factory", "--insecure", "--seed", "42", "--sources", "agent",
                "--listen", ep, "--ledger", str(ledger), "--quiet")
    procs: list[subprocess.Popen[bytes]] = []
    try:
        procs = [spawn(tmp_path / f"{r.id}.err", "peer", "--robot", r.id, "--insecure", "--connect", ep,
                       "--timeout", "400") for r in generate("factory", 42).robots]
        procs.append(spawn(tmp_path / "agent.err", "agent", "--source", "agent", "--insecure", "--backend",
                           "scripted", "--connect", ep, "--timeout", "400"))
        assert gov.wait(timeout=450) == 0, (tmp_path / "governor.err").read_text()[-800:]
        codes: list[Any] = [p.wait(timeout=60) for p in procs]
        assert codes == [0] * len(procs), (tmp_path / "agent.err").read_text()[-800:]
    finally:
        for p in (gov, *procs):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    envs = read_ledger(ledger)
    assert len(envs) == len(reference) and envs[-1].hash == reference[-1].hash
