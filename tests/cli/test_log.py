"""`forestboard log`: one line per event of a real factory ledger, JSON lines that carry every event whole, the
filters (kind, robot, node, epochs) against a recount from the unfiltered log, a damaged ledger shown up to its
intact prefix (exit 3), bad filters as one line (exit 2), and --follow on a ledger a writer thread is still
appending to."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from forestboard.app.eventlog import follow
from forestboard.cli import main
from ledger import MCAPStore, PendingEvent, open_ledger
from replay.eventlog import EventLog, LogFilter, line


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def ledger(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("log") / "factory.mcap"
    assert main(["run", "factory", "--peers", "inproc", "--ledger", str(path), "--quiet", "--json"]) == 0
    return path


def _records(capsys: pytest.CaptureFixture[str], ledger: Path, *flags: str) -> list[dict[str, Any]]:
    code, out, err = _cli(capsys, "log", str(ledger), "--json", *flags)
    assert code == 0, err
    return [json.loads(x) for x in out.splitlines()]


def test_every_event_is_one_line_in_chain_order(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    code, out, _ = _cli(capsys, "log", str(ledger))
    info = json.loads(_cli(capsys, "info", str(ledger), "--json")[1])
    lines = out.splitlines()
    assert code == 0 and len(lines) == info["events"]
    assert [int(x.split()[0]) for x in lines] == list(range(info["events"]))
    assert "mission-declared" in lines[0] and "mission-ended" in lines[-1]
    rejected = next(x for x in lines if " verification " in x and "rejected" in x)
    assert "failed" in rejected  # a rejection says which predicates failed


def test_json_lines_carry_every_event_whole(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    recs = _records(capsys, ledger)
    info = json.loads(_cli(capsys, "info", str(ledger), "--json")[1])
    kinds: dict[str, int] = {}
    for r in recs:
        kinds[r["kind"]] = kinds.get(r["kind"], 0) + 1
        assert r["event"]["kind"] == r["kind"]
    assert kinds == info["events_per_kind"]
    store, _ = open_ledger(ledger, "r")
    with store:
        last = list(store.read())[-1]
    assert recs[-1]["hash"] == last.hash == info["head_hash"]


def test_filters_keep_what_they_name(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    every = _records(capsys, ledger)

    def mentions(r: dict[str, Any], word: str) -> bool:
        return word in json.dumps(r["event"])

    commits = _records(capsys, ledger, "--kind", "commit,verification")
    assert commits == [r for r in every if r["kind"] in ("commit", "verification")] and commits
    r03 = _records(capsys, ledger, "--robot", "r03")
    assert r03 and len(r03) < len(every) and all(mentions(r, '"r03"') for r in r03)
    assert [r["seq"] for r in r03] == [r["seq"] for r in every if mentions(r, '"r03"')]
    node = next(r["event"]["node"] for r in every if r["kind"] == "node-transitioned")
    of_node = _records(capsys, ledger, "--node", node)
    assert {"commit", "node-transitioned"} <= {r["kind"] for r in of_node}
    assert all(mentions(r, json.dumps(node)) for r in of_node)
    window = _records(capsys, ledger, "--epochs", "5-6", "--kind", "feedback")
    assert window == [r for r in every if 5 <= r["epoch"] <= 6 and r["kind"] == "feedback"] and window


def test_bad_filters_are_one_line(capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    for flags, says in [(("--kind", "comit"), "unknown event kind(s) comit"), (("--epochs", "9-3"), "need 0"),
                        (("--epochs", "x"), "must be A-B")]:
        code, out, err = _cli(capsys, "log", str(ledger), *flags)
        assert code == 2 and says in err and len(err.strip().splitlines()) == 1 and not out


def test_a_damaged_ledger_shows_its_intact_prefix_and_exits_3(capsys: pytest.CaptureFixture[str], ledger: Path,
                                                              tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(ledger.read_bytes()[: ledger.stat().st_size // 2])
    code, out, err = _cli(capsys, "log", str(cut))
    intact = json.loads(_cli(capsys, "info", str(cut), "--json")[1])["chain"]["first_bad_seq"]
    assert code == 3 and len(out.splitlines()) == intact > 0
    assert f"damaged at seq {intact}" in err


@pytest.mark.timeout(60)
def test_follow_shows_events_as_a_writer_appends_them(ledger: Path, tmp_path: Path) -> None:
    store, _ = open_ledger(ledger, "r")
    with store:
        source = list(store.read())
    growing = tmp_path / "growing.mcap"
    started = threading.Event()

    def writer() -> None:
        with MCAPStore.create(growing) as out:
            head = out.head().hash
            for i in range(0, len(source), 400):
                batch = out.append([PendingEvent(e.kind, bytes(e.payload), e.log_time) for e in source[i:i + 400]],
                                   head)
                head = batch[-1].hash
                started.set()
                time.sleep(0.15)

    stop = threading.Event()
    thread = threading.Thread(target=writer)
    got: list[str] = []
    follower = follow(str(growing), EventLog(LogFilter()), poll_s=0.05, stop=stop)
    thread.start()
    try:
        deadline = threading.Timer(45, stop.set)
        deadline.start()
        for entry in follower:  # it ends by itself at the mission-ended event
            got.append(line(entry))
        deadline.cancel()
    finally:
        thread.join(timeout=30)
    assert started.is_set() and not stop.is_set()
    assert len(got) == len(source) and "mission-ended" in got[-1]
    assert [int(x.split()[0]) for x in got] == list(range(len(source)))
