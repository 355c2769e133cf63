"""Like-for-like time: `run --json` reports decision time and proposal time apart, for every method, and neither
enters the ledger. A baseline's allocator runs in the governor and is proposal time, not decision time; ours'
proposal time is the robots' bid planning (plus any in-process source). With robot processes the robots' part is
not collected, so ours' proposal time is null there."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main

pytestmark = pytest.mark.timeout(180)


def _run(capsys: pytest.CaptureFixture[str], tmp_path: Path, method: str, *extra: str) -> dict:
    ledger = tmp_path / f"{method}.mcap"
    assert main(["run", "factory", "--seed", "42", "--method", method, "--ledger", str(ledger), "--json",
                 "--quiet", *extra]) == 0
    out = json.loads(capsys.readouterr().out)
    out["sidecar"] = json.loads(Path(f"{ledger}.run.json").read_text())
    return out


def test_run_json_reports_decision_and_proposal_time_apart(capsys: pytest.CaptureFixture[str],
                                                           tmp_path: Path) -> None:
    ours = _run(capsys, tmp_path, "ours", "--peers", "inproc")
    greedy = _run(capsys, tmp_path, "greedy", "--peers", "inproc")
    for r in (ours, greedy):
        m, side = r["metrics"], r["sidecar"]
        assert m["decision_time_s"] == side["decision_time_s"] == side["stats"]["t_decide"] > 0
        assert m["proposal_time_s"] == side["proposal_time_s"] > 0
    # greedy: the allocator alone, timed in the governor and left out of its decision time
    assert greedy["metrics"]["proposal_time_s"] == greedy["sidecar"]["stats"]["t_propose"]
    # ours: the robots' bid planning on top of the in-process sources (the repairer)
    assert ours["metrics"]["proposal_time_s"] > ours["sidecar"]["stats"]["t_propose"]


@pytest.mark.network
@pytest.mark.timeout(240)
def test_with_robot_processes_ours_proposal_time_is_null_and_a_baselines_is_measured(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    ours = _run(capsys, tmp_path, "ours", "--peers", "processes", "--insecure")
    greedy = _run(capsys, tmp_path, "greedy", "--peers", "processes", "--insecure")
    assert ours["metrics"]["proposal_time_s"] is None and ours["metrics"]["decision_time_s"] > 0
    assert greedy["metrics"]["proposal_time_s"] == greedy["sidecar"]["stats"]["t_propose"] > 0
