"""`forestboard info` as `ros2 bag info` reads a bag: start, end and duration in simulated time, whether and why
the mission ended, the MCAP channels with message counts and schemas, size, integrity and authorship; and any
other MCAP file (a Foxglove export) listed by channel with the line that it is not a ledger. Every number is
checked against an independent reading (the plain `mcap` reader, the ledger's own events)."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from forestboard.cli import main
from ledger import open_ledger
from governor.events import MissionEnded, decode_event


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def ledger(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("bag") / "factory.mcap"
    assert main(["run", "factory", "--peers", "inproc", "--ledger", str(path), "--quiet", "--json"]) == 0
    return path


def _topics(path: Path) -> Counter[str]:
    with path.open("rb") as f:
        return Counter(ch.topic for _, ch, _ in make_reader(f).iter_messages())


def _info(capsys: pytest.CaptureFixture[str], path: Path, code: int = 0) -> dict[str, Any]:
    got, out, err = _cli(capsys, "info", str(path), "--json")
    assert got == code, err
    value: dict[str, Any] = json.loads(out)
    return value


def test_info_says_when_and_why_the_mission_ended_and_what_each_channel_holds(
        capsys: pytest.CaptureFixture[str], ledger: Path) -> None:
    info = _info(capsys, ledger)
    store, _ = open_ledger(ledger, "r")
    with store:
        last = decode_event(bytes(list(store.read())[-1].payload))
    assert isinstance(last, MissionEnded)
    assert info["ended"] and info["ended_reason"] == last.reason
    tick_s = 0.5  # the factory's declared tick, checked below against the ledger's own clock
    assert info["end_s"] == pytest.approx(last.tick * info["simulated_s"] / info["ticks"]) == last.tick * tick_s
    assert info["start_s"] == 0.0
    chans = {c["topic"]: c for c in info["mcap"]["channels"]}
    assert {t: c["messages"] for t, c in chans.items()} == dict(_topics(ledger))
    assert chans["/forestboard/ledger"]["schema"] == "forestboard.LedgerBatch"
    assert chans["/forestboard/ledger"]["schema_encoding"] == "jsonschema"
    assert info["mcap"]["complete"] and info["chain"]["intact"]
    text = _cli(capsys, "info", str(ledger))[1]
    assert f"ended:      yes: {last.reason}" in text and "/forestboard/ledger" in text and "duration:" in text


def test_a_mission_cut_off_says_it_did_not_end(capsys: pytest.CaptureFixture[str], ledger: Path,
                                               tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(ledger.read_bytes()[: ledger.stat().st_size * 2 // 3])
    info = _info(capsys, cut, code=3)
    assert not info["ended"] and info["ended_reason"] is None
    assert not info["mcap"]["complete"] and info["mcap"]["channels"]
    code, out, _ = _cli(capsys, "info", str(cut))
    assert code == 3 and "ended:      no:" in out


def test_a_foxglove_export_is_listed_by_channel_and_said_not_to_be_a_ledger(
        capsys: pytest.CaptureFixture[str], ledger: Path, tmp_path: Path) -> None:
    fox = tmp_path / "fox.mcap"
    assert _cli(capsys, "export", str(ledger), "--foxglove", str(fox))[0] == 0
    info = _info(capsys, fox, code=2)
    assert info["ledger"] is False and "not a forestboard ledger" in info["note"]
    assert {c["topic"]: c["messages"] for c in info["mcap"]["channels"]} == dict(_topics(fox))
    schemas = {c["topic"]: c["schema"] for c in info["mcap"]["channels"]}
    assert schemas["/log"] == "foxglove.Log" and schemas["/tf"] == "foxglove.FrameTransforms"
    code, out, err = _cli(capsys, "info", str(fox))
    assert code == 2 and "not a forestboard ledger" in out and "/sites" in out
    assert len(err.strip().splitlines()) == 1 and "not a forestboard ledger" in err


def test_a_file_that_is_not_mcap_is_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    junk = tmp_path / "junk.mcap"
    junk.write_text("not a recording\n")
    code, out, err = _cli(capsys, "info", str(junk))
    assert code == 2 and not out and len(err.strip().splitlines()) == 1 and "not an MCAP file" in err
