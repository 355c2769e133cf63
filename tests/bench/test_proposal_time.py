"""Like-for-like time: `run --json` reports decision time and proposal time apart, for every method, and neither
enters the ledger. A baseline's allocator runs in the governor and is proposal time, not decision time; ours'
proposal time is the robots' bid planning (plus any in-process source). With robot processes each robot writes
its bid time to a file of the run's (`peer --timing-out`) and the run sums them."""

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
    # `audit --metrics` reads both back from the sidecar
    assert main(["audit", ours["ledger"], "--metrics", "--json"]) == 0
    audited = json.loads(capsys.readouterr().out)
    assert (audited["decision_time_s"], audited["proposal_time_s"]) == (
        ours["metrics"]["decision_time_s"], ours["metrics"]["proposal_time_s"])


@pytest.mark.network
@pytest.mark.timeout(240)
def test_with_robot_processes_the_robots_bid_time_comes_back_beside_the_ledger(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    ours = _run(capsys, tmp_path, "ours", "--peers", "processes", "--insecure", "--agent", "scripted")
    greedy = _run(capsys, tmp_path, "greedy", "--peers", "processes", "--insecure")
    assert ours["processes"] > 2 and ours["metrics"]["decision_time_s"] > 0
    assert ours["metrics"]["proposal_time_s"] > ours["sidecar"]["stats"]["t_propose"]  # robots' and agent's files
    assert greedy["metrics"]["proposal_time_s"] == greedy["sidecar"]["stats"]["t_propose"] > 0


def test_the_files_the_children_write_are_what_the_run_sums(tmp_path: Path) -> None:
    from forestboard.app.joining import write_timing
    from forestboard.app.launch import Launch

    launch = Launch("processes", None, 1, ["r01", "r02"])  # one process per robot: a file each
    try:
        folder = Path(launch.timing.name)
        write_timing(folder / "r01.json", "r01", 0.25)
        assert launch.proposal_time(1.0, robot_bids=True) is None  # r02 left no file: unknown, never a guess
        assert launch.proposal_time(1.0, robot_bids=False) == 1.0  # a baseline's robots' bids are not its own
        write_timing(folder / "r02.json", "r02", 0.5)
        assert launch.proposal_time(1.0, robot_bids=True) == 1.75
    finally:
        launch.close()


def test_a_peers_timing_file_in_a_missing_folder_is_one_line(capsys: pytest.CaptureFixture[str],
                                                             tmp_path: Path) -> None:
    assert main(["peer", "--robot", "r01", "--insecure", "--timing-out", str(tmp_path / "nope" / "t.json")]) == 2
    err = capsys.readouterr().err.split("\n", 1)[1]  # after the --insecure notice
    assert err.count("\n") == 1 and "--timing-out" in err and "no such folder" in err, err
