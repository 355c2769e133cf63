"""One ledger, one set of numbers: every command that shows how far a mission got (`run`, its progress line,
`info`, `audit`, `audit --metrics`, the `render` legend, the Foxglove `/progress` channel, `bench`) says the same
task nodes, completed, abandoned, failed checks and disturbances — on the factory, on Medium (which has surveys
and scouts, three of them abandoned for the next search point) and on a ledger cut off mid-mission. The expected
values are the independent auditor's recount (its executable nodes of the truth forest, its completed, its
failed predicates off the verdicts), never numbers written here."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from forestboard.cli import main


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _json(capsys: pytest.CaptureFixture[str], *argv: str, code: int = 0) -> Any:
    got, out, err = _cli(capsys, *argv)
    assert got == code, err
    return json.loads(out)


def _progress_channel(capsys: pytest.CaptureFixture[str], ledger: Path, tmp: Path) -> dict[str, Any]:
    out = tmp / f"{ledger.stem}.fox.mcap"
    code, _, err = _cli(capsys, "export", str(ledger), "--foxglove", str(out))
    assert code == 0, err
    with out.open("rb") as f:
        records = [json.loads(m.data) for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/progress"]
    assert records
    last: dict[str, Any] = records[-1]
    return last


def _nonzero(d: dict[str, int]) -> dict[str, int]:
    return {k: v for k, v in d.items() if v}


def _assert_agree(capsys: pytest.CaptureFixture[str], ledger: Path, tmp: Path, at: int | None) -> dict[str, Any]:
    """Every command's numbers for `ledger` (its first `at` events) against the auditor's recount."""
    when = ("--at", str(at)) if at is not None else ()
    metrics = _json(capsys, "audit", str(ledger), "--metrics", "--json", *when)
    info = _json(capsys, "info", str(ledger), "--json", code=0 if at is None else 3)
    audit = _json(capsys, "audit", str(ledger), "--json", *when)
    legend = _json(capsys, "render", str(ledger), "--png", str(tmp / f"{ledger.stem}.png"), "--json", *when)
    for name, c in (("info", info["counts"]), ("audit", audit["counts"]), ("render legend", legend["legend"])):
        assert c["version"] == metrics["version"], name
        assert c["completed"] == metrics["completed"], name
        assert c["commits"] == metrics["commits"], name
        assert c["failed_checks"] == sum(metrics["rejections"].values()), name
        assert _nonzero(c["failed_checks_by_predicate"]) == _nonzero(metrics["rejections"]), name
        assert c["disturbances"] == metrics["disturbances"], name
        assert c["inputs_rejected"] == metrics["inputs_rejected"], name
        if metrics["never_grounded"] == 0:  # every node of the truth forest is on the ledger
            assert c["task_nodes"] == metrics["executable_nodes"], name
        # the "abandoned" node state of a task node is never more than the audited abandoned work
        assert c["task_states"]["abandoned"] <= metrics["abandoned"], name
    assert audit["nodes"] == audit["counts"]["task_states"]
    if at is None:
        fox = _progress_channel(capsys, ledger, tmp)
        for key in ("completed", "task_nodes", "commits", "failed_checks", "disturbances"):
            assert fox[key] == info["counts"][key], key
    return metrics


@pytest.mark.timeout(300)
@pytest.mark.parametrize("scenario", ["factory", "medium"])
def test_every_command_says_the_same_numbers(scenario: str, capsys: pytest.CaptureFixture[str],
                                             tmp_path: Path) -> None:
    ledger = tmp_path / f"{scenario}.mcap"
    code, out, err = _cli(capsys, "run", scenario, "--peers", "inproc", "--ledger", str(ledger), "--json")
    assert code == 0, err
    run = json.loads(out)["metrics"]
    metrics = _assert_agree(capsys, ledger, tmp_path, None)
    for key in ("completed", "executable_nodes", "abandoned", "disturbances", "commits", "epochs"):
        assert run[key] == metrics[key], key
    assert run["failed_checks"] == sum(metrics["rejections"].values())
    final = [ln for ln in err.splitlines() if ln.startswith("epoch ")][-1]  # the progress line, not a terminal
    done = re.search(r"completed\s+(\d+)/(\d+)", final)
    assert done is not None, final
    assert (int(done[1]), int(done[2])) == (metrics["completed"], metrics["executable_nodes"]), final
    assert re.search(rf"failed checks\s+{sum(metrics['rejections'].values())}\b", final), final


@pytest.mark.timeout(300)
def test_a_ledger_cut_off_mid_mission_says_the_same_numbers(capsys: pytest.CaptureFixture[str],
                                                            tmp_path: Path) -> None:
    whole = tmp_path / "whole.mcap"
    assert _cli(capsys, "run", "medium", "--peers", "inproc", "--ledger", str(whole), "--quiet")[0] == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])  # a crash half way: the tail is torn
    info = _json(capsys, "info", str(cut), "--json", code=3)
    intact = info["chain"]["first_bad_seq"]
    assert 0 < intact < info["counts"]["version"] * 3
    metrics = _assert_agree(capsys, cut, tmp_path, intact)
    assert metrics["completed"] < metrics["executable_nodes"]  # it really is mid-mission


@pytest.mark.timeout(300)
def test_bench_rows_say_the_numbers_of_their_ledger(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "bench"
    code, _, err = _cli(capsys, "bench", "--scenarios", "factory", "--methods", "ours", "--seeds", "42",
                        "--jobs", "1", "--out", str(out))
    assert code == 0, err
    rows = json.loads((out / "runs.json").read_text())
    row = rows[0] if isinstance(rows, list) else rows["runs"][0]
    ledger = next((out / "ledgers").glob("*.mcap"))
    metrics = _json(capsys, "audit", str(ledger), "--metrics", "--json")
    info = _json(capsys, "info", str(ledger), "--json")
    for key in ("completed", "executable_nodes", "abandoned", "disturbances", "epochs"):
        assert row[key] == metrics[key], key
    assert row["completed"] == info["counts"]["completed"]
