"""Rule 7, measured: in lockstep the ledger is a pure function of (scenario, seed, method). The same mission run
with its robot peers as threads over the in-memory bus and as OS processes over Zenoh writes byte-identical
ledgers (equal head hashes), and `forestboard replay` of either ledger rebuilds that head and the run's state
digest."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from forestboard.app.session import run_mission

CASES = [(scenario, seed) for scenario in ("small", "factory") for seed in (42, 43, 44)]


def replay_json(ledger: str) -> dict[str, object]:
    done = subprocess.run([sys.executable, "-m", "forestboard", "replay", ledger, "--json"],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout)


@pytest.mark.network
@pytest.mark.timeout(180)
@pytest.mark.parametrize(("scenario", "seed"), CASES)
def test_inproc_and_processes_write_the_same_ledger(tmp_path: Path, scenario: str, seed: int) -> None:
    inproc = run_mission(scenario, seed, "ours", peers="inproc", ledger=tmp_path / "inproc.mcap")
    procs = run_mission(scenario, seed, "ours", peers="processes", ledger=tmp_path / "processes.mcap")
    assert procs.processes > 1
    assert procs.events == inproc.events
    assert procs.head_hash == inproc.head_hash
    assert procs.state_digest == inproc.state_digest
    assert procs.metrics.epochs == inproc.metrics.epochs
    for result in (inproc, procs):
        replayed = replay_json(result.ledger)
        assert replayed["valid"] is True
        assert replayed["events"] == result.events
        assert replayed["head_hash"] == result.head_hash
        assert replayed["state_digest"] == result.state_digest
