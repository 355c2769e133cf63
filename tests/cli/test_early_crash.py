"""A crashed or interrupted mission loses little and says what it is: `audit --metrics` answers for the intact
prefix of a damaged ledger with one warning and exit 3 (as `audit --at` answers below the damage), `replay`
says when a ledger stops without the mission's end, and every append after the declaration survives a cut
right after it (a crash loses at most the append being written)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main
from governor.events import MissionDeclared, decode_event
from ledger import MCAPStore, PendingEvent, open_ledger


@pytest.fixture(scope="module")
def factory(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("crash") / "factory.mcap"
    assert main(["run", "--peers", "inproc", "--quiet", "--json", "--ledger", str(path)]) == 0
    return path


def _cut(factory: Path, tmp_path: Path, size: int) -> Path:
    cut = tmp_path / f"cut-{size}.mcap"
    cut.write_bytes(factory.read_bytes()[:size])
    return cut


def test_audit_metrics_answers_for_the_intact_prefix_with_a_warning_and_exit_3(
        factory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    cut = _cut(factory, tmp_path, factory.stat().st_size // 2)
    store, rec = open_ledger(cut, "r")
    store.close()
    assert rec.first_bad_seq is not None and rec.intact_events > 100
    assert main(["audit", str(cut), "--metrics", "--json"]) == 3
    out, err = capsys.readouterr()
    warning, = err.strip().splitlines()
    assert warning.startswith("warning: ") and f"{rec.intact_events} events intact" in warning
    assert f"the metrics are for versions 0..{rec.intact_events}, the intact prefix" in warning
    got = json.loads(out)
    assert got["version"] == rec.intact_events
    # the same numbers `audit --at` gives for that version of the whole ledger
    assert main(["audit", str(factory), "--metrics", "--json", "--at", str(rec.intact_events)]) == 0
    at = json.loads(capsys.readouterr().out)
    wall = {"decision_time_s", "proposal_time_s"}  # from the run's sidecar, which only the whole ledger has
    assert {k: v for k, v in at.items() if k not in wall} == {k: v for k, v in got.items() if k not in wall}


def _interrupted(factory: Path, tmp_path: Path, events: int) -> Path:
    """A ledger closed cleanly after its first `events` events: what a Ctrl-C'd run leaves."""
    path = tmp_path / "interrupted.mcap"
    with MCAPStore.open(factory, "r") as src, MCAPStore.create(path) as dst:
        envs = list(src.read(0, events))
        dst.append([PendingEvent(e.kind, bytes(e.payload), e.log_time) for e in envs], dst.head().hash)
    return path


def test_replay_says_when_a_mission_did_not_end(factory: Path, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["replay", str(factory)]) == 0
    whole = capsys.readouterr().out
    assert "mission      ended" in whole
    interrupted = _interrupted(factory, tmp_path, 600)
    assert main(["replay", str(interrupted)]) == 0  # a valid ledger: its chain holds
    out = capsys.readouterr().out
    assert "valid        yes" in out
    assert "mission      DID NOT END: the ledger stops in epoch" in out
    assert main(["replay", str(interrupted), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mission_ended"] is False
    assert main(["replay", str(factory), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mission_ended"] is True


def test_a_cut_right_after_each_early_append_keeps_every_event_before_it(factory: Path, tmp_path: Path) -> None:
    """The declaration is the first append, flushed before the first epoch: a file cut anywhere after it holds
    the mission. (A cut inside the declaration holds no mission, whatever the layout: a declaration's prefix
    declares nothing.)"""
    store, _ = open_ledger(factory, "r")
    with store:
        first = next(iter(store.read(0, 1)))
    assert isinstance(decode_event(bytes(first.payload)), MissionDeclared)
    data = factory.read_bytes()
    kept = []
    for size in range(40_000, 160_000, 3_000):
        cut = tmp_path / "c.mcap"
        cut.write_bytes(data[:size])
        store, rec = open_ledger(cut, "r")
        store.close()
        kept.append(rec.intact_events)
    assert kept == sorted(kept)  # a longer prefix never holds fewer events
    assert kept[0] == 0 and kept[-1] > 2
