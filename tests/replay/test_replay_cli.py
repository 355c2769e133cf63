"""The replay/audit/diff commands as a user meets them: valid ledgers, damaged ledgers, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.writer import Writer

from forestboard.cli import main
from ledger import MCAPStore, PendingEvent


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_replay_json_reports_a_valid_ledger(ledger_file, capsys) -> None:
    path, journal = ledger_file
    code, out, _ = _run(capsys, "replay", str(path), "--json")
    got = json.loads(out)
    assert code == 0
    assert set(got) == {"events", "version", "head_hash", "state_digest", "valid", "first_bad_seq", "forked",
                        "authorship", "mission_ended"}
    assert got["valid"] is True and got["first_bad_seq"] is None and got["forked"] == []  # not a fork
    assert got["events"] == got["version"] == journal.state.version
    assert got["head_hash"] == journal.head


def test_replay_to_a_version_agrees_with_and_without_snapshots(ledger_file, capsys) -> None:
    path, _ = ledger_file
    _, a, _ = _run(capsys, "replay", str(path), "--to", "123", "--json")
    _, b, _ = _run(capsys, "replay", str(path), "--to", "123", "--no-snapshots", "--json")
    assert json.loads(a) == json.loads(b)
    assert json.loads(a)["version"] == 123


def test_a_truncated_ledger_exits_3_and_says_where(ledger_file, tmp_path: Path, capsys) -> None:
    path, journal = ledger_file
    cut = tmp_path / "cut.mcap"
    data = path.read_bytes()
    cut.write_bytes(data[: len(data) * 2 // 3])
    code, out, err = _run(capsys, "replay", str(cut), "--json")
    got = json.loads(out)
    assert code == 3
    assert got["valid"] is False and 0 < got["first_bad_seq"] < journal.state.version
    assert got["events"] == got["first_bad_seq"]
    assert err.count("\n") == 1 and f"seq {got['first_bad_seq']}" in err and "intact" in err


@pytest.mark.parametrize("case", ["missing", "not-mcap", "mcap-not-ledger", "directory"])
def test_bad_files_get_one_line_and_exit_2(case: str, tmp_path: Path, capsys) -> None:
    path = tmp_path / "input.mcap"
    if case == "not-mcap":
        path.write_text("this is not a ledger\n")
    elif case == "mcap-not-ledger":
        with open(path, "wb") as f:
            w = Writer(f)
            w.start()
            w.finish()
    elif case == "directory":
        path.mkdir()
    for command in (["replay", str(path)], ["audit", str(path)], ["diff", str(path), "0", "1"]):
        code, _, err = _run(capsys, *command)
        assert code == 2, (case, command)
        assert err.count("\n") == 1 and "error" in err and "Traceback" not in err


def test_an_event_of_unknown_kind_invalidates_the_ledger_from_there(tmp_path: Path, capsys) -> None:
    path = tmp_path / "odd.mcap"
    with MCAPStore.create(path) as store:
        store.append([PendingEvent("teleported", b'{"kind":"teleported","robot":"r01"}', 0)], store.head().hash)
    code, out, err = _run(capsys, "replay", str(path), "--json")
    assert code == 3 and json.loads(out)["first_bad_seq"] == 0
    assert "not a known event" in err and err.count("\n") == 1


def test_a_version_out_of_range_is_one_line(ledger_file, capsys) -> None:
    path, journal = ledger_file
    for argv in (["replay", str(path), "--to", "999999"], ["audit", str(path), "--at", "-4"],
                 ["diff", str(path), "0", "999999"]):
        code, _, err = _run(capsys, *argv)
        assert code == 2 and "out of range" in err and err.count("\n") == 1


def test_diff_between_two_versions(ledger_file, capsys) -> None:
    path, _ = ledger_file
    code, out, _ = _run(capsys, "diff", str(path), "50", "90", "--json")
    got = json.loads(out)
    assert code == 0 and got["from"] == 50 and got["to"] == 90 and "nodes" in got
