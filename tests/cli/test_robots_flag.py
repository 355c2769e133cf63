"""`--robots N`: one flag, the same on `run`, `scenario`, `keys`, `governor` and `bench`: a sized scenario (the
warehouse) is generated, declared, keyed and audited at N robots; a count out of range, not a number, or given to
a scenario of fixed size is one line and exit 2 before any file is made."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main

COMMANDS = {
    "run": ["run", "{scn}", "--peers", "inproc", "--ledger", "{tmp}/r.mcap"],
    "scenario": ["scenario", "{scn}"],
    "keys": ["keys", "{tmp}/keys", "{scn}"],
    "governor": ["governor", "{scn}", "--insecure", "--ledger", "{tmp}/g.mcap"],
    "bench": ["bench", "--scenarios", "{scn}", "--methods", "ours", "--out", "{tmp}/bench"],
}


def _argv(cmd: str, scn: str, tmp: Path, robots: str) -> list[str]:
    return [a.format(scn=scn, tmp=tmp) for a in COMMANDS[cmd]] + ["--robots", robots]


@pytest.mark.parametrize("cmd", sorted(COMMANDS))
@pytest.mark.parametrize(("scn", "robots", "needle"), [
    ("factory", "12", "scenario factory has a fixed fleet; only warehouse takes a robot count"),
    ("warehouse", "9", "--robots must be an integer from 10 to 500, not 9"),
    ("warehouse", "501", "--robots must be an integer from 10 to 500, not 501"),
    ("warehouse", "many", "--robots must be an integer, not 'many'"),
])
def test_a_bad_robot_count_is_one_line_and_exit_2_on_every_command(cmd: str, scn: str, robots: str, needle: str,
                                                                  tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(_argv(cmd, scn, tmp_path, robots)) == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if ": --insecure: " not in line]
    assert len(err) == 1 and needle in err[0] and "Traceback" not in err[0], err
    assert list(tmp_path.iterdir()) == []  # refused before any file is made


def test_scenario_shows_the_asked_fleet(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "warehouse", "--robots", "30", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["robots"] == 30 and row["robot_ids"][:2] == ["r001", "r002"] and row["robot_ids"][-1] == "r030"


def test_keys_make_one_bundle_per_robot_of_the_asked_fleet(tmp_path: Path) -> None:
    assert main(["keys", str(tmp_path / "k"), "warehouse", "--robots", "10", "--method", "ours"]) == 0
    manifest = json.loads((tmp_path / "k" / "manifest.json").read_text())
    robots = sorted(p for p, role in manifest["participants"].items() if role == "robot")
    assert robots == [f"r{k:03d}" for k in range(1, 11)]
    assert all((tmp_path / "k" / r).is_dir() for r in robots)


@pytest.mark.timeout(180)
def test_a_warehouse_run_is_declared_audited_and_timed_per_epoch(tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    ledger = tmp_path / "w.mcap"
    assert main(["run", "warehouse", "--robots", "10", "--peers", "inproc", "--ledger", str(ledger), "--json",
                 "--quiet"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["robots"] == 10
    assert summary["metrics"]["invalid_knowable"] == 0 and summary["metrics"]["safe_completion"] > 0.9
    side = json.loads(Path(f"{ledger}.run.json").read_text())
    per_epoch = side["epoch_decision_s"]
    assert len(per_epoch) == summary["metrics"]["epochs"] and all(t >= 0 for t in per_epoch)
    assert sum(per_epoch) <= side["decision_time_s"] + 1e-3 and "epoch_decide" not in side["stats"]


def test_a_governor_refuses_keys_made_for_another_fleet_size(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    keys = tmp_path / "k"
    assert main(["keys", str(keys), "warehouse", "--robots", "10", "--method", "ours"]) == 0
    capsys.readouterr()
    argv = ["governor", "warehouse", "--keys", str(keys / "governor"), "--ledger", str(tmp_path / "g.mcap")]
    assert main([*argv, "--robots", "11"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "made for 10 robots, not 11" in err[0], err
    assert not (tmp_path / "g.mcap").exists()
    from forestboard.app.keydir import check_mission, read_manifest

    check_mission(read_manifest(str(keys / "governor")), "warehouse", 42, "ours", 10)  # the right size passes
