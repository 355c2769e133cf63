"""A fork re-runs its original's prefix from the declaration and must come out equal to it byte for byte; with no
change it goes on as the original went on; a fork of a fork re-runs both forks; an original no re-run can
reproduce is named at its first differing seq (exit 3)."""

from __future__ import annotations

from pathlib import Path

import pytest

from forestboard.app.fork import fork_mission
from forestboard.cli import main
from governor.events import Forked, decode_event
from replay.compare import compare, read_side
from ledger import MCAPStore
from whatif_support import envelopes, epoch_seq, record, rewritten


@pytest.fixture(scope="module")
def factory(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return record(tmp_path_factory.mktemp("factory"), "factory", "ours")


def _same_prefix(original: Path, fork: Path, n: int) -> None:
    """The fork's first `n` envelopes are the original's, byte for byte, and the next is its `forked` event."""
    a, b = envelopes(original), envelopes(fork)
    assert [(e.kind, bytes(e.payload), e.log_time, e.hash) for e in b[:n]] == \
        [(e.kind, bytes(e.payload), e.log_time, e.hash) for e in a[:n]]
    forked = decode_event(b[n].payload)
    assert isinstance(forked, Forked) and forked.origin_head == a[n - 1].hash and forked.origin_events == n


def _epochs(path: Path) -> int:
    return sum(1 for e in envelopes(path) if e.kind == "epoch-started")


@pytest.mark.timeout(300)
def test_a_fork_at_any_epoch_of_the_factory_reproduces_its_prefix_and_without_a_change_goes_on_the_same(
        factory: Path, tmp_path: Path) -> None:
    last = _epochs(factory)
    for epoch in (1, 37, last):
        out = tmp_path / f"fork-{epoch}.mcap"
        result, forked = fork_mission(str(factory), epoch, out)
        n = epoch_seq(factory, epoch)
        _same_prefix(factory, out, n)
        # no change: the same events follow, one seq on (payloads name ledger versions, which the forked event
        # moved by one)
        a, b = envelopes(factory), envelopes(out)
        assert [e.kind for e in b[n + 1:]] == [e.kind for e in a[n:]]
        with MCAPStore.open(factory, "r") as sa, MCAPStore.open(out, "r") as sb:
            cmp = compare(read_side(sa), read_side(sb))
        assert cmp["commitments"]["only_a"] == cmp["commitments"]["only_b"] == 0
        assert cmp["identical_metrics"] and cmp["epochs_differing"] == 0
        assert cmp["first_differing_seq"] == n and cmp["fork_point"]["epoch"] == epoch
        assert result.metrics.epochs == last


@pytest.mark.timeout(300)
def test_a_fork_of_a_fork_re_runs_both_and_its_own_change_decides(factory: Path, tmp_path: Path) -> None:
    first, second = tmp_path / "f1.mcap", tmp_path / "f2.mcap"
    fork_mission(str(factory), 10, first, method="static-graph")
    fork_mission(str(first), 30, second, method="ours")
    n = epoch_seq(first, 30)
    _same_prefix(first, second, n)
    forks = [decode_event(e.payload) for e in envelopes(second) if e.kind == "forked"]
    assert [(f.epoch, f.origin_method, f.method) for f in forks] == [(10, "ours", "static-graph"),
                                                                      (30, "static-graph", "ours")]
    with MCAPStore.open(first, "r") as sa, MCAPStore.open(second, "r") as sb:
        assert compare(read_side(sa), read_side(sb))["fork_point"]["epoch"] == 30


@pytest.mark.timeout(300)
def test_an_original_no_re_run_reproduces_is_named_at_its_first_differing_seq(
        factory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    seq = next(e.seq for e in envelopes(factory) if e.kind == "feedback" and e.seq > epoch_seq(factory, 5))
    changed = rewritten(factory, tmp_path / "changed.mcap", seq)
    # the copy is the original but for that one event (so what the fork finds is that event, not the copy)
    a, b = envelopes(factory), envelopes(changed)
    assert [k for k, (x, y) in enumerate(zip(a, b)) if bytes(x.payload) != bytes(y.payload)] == [seq]
    code = main(["fork", str(changed), "--epoch", "20", "--peers", "inproc", "--ledger", str(tmp_path / "f.mcap"),
                 "--quiet"])
    err = capsys.readouterr().err
    assert code == 3 and f"differs from the original at seq {seq}:" in err and len(err.strip().splitlines()) == 1
    # control: forking before the changed event reproduces its prefix
    assert main(["fork", str(changed), "--epoch", "5", "--peers", "inproc", "--ledger",
                 str(tmp_path / "g.mcap"), "--quiet", "--json"]) == 0


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_fork_in_the_middle_of_a_medium_mission_reproduces_its_prefix(tmp_path: Path) -> None:
    original = record(tmp_path, "medium", "noisy-agent-unverified")
    middle = _epochs(original) // 2
    out = tmp_path / "fork.mcap"
    fork_mission(str(original), middle, out)
    _same_prefix(original, out, epoch_seq(original, middle))
    with MCAPStore.open(original, "r") as sa, MCAPStore.open(out, "r") as sb:
        cmp = compare(read_side(sa), read_side(sb))
    assert cmp["identical_metrics"] and cmp["commitments"]["only_a"] == cmp["commitments"]["only_b"] == 0


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_fork_runs_with_robot_processes_too(factory: Path, tmp_path: Path) -> None:
    out = tmp_path / "fork.mcap"
    assert main(["fork", str(factory), "--epoch", "40", "--peers", "processes", "--insecure", "--ledger", str(out),
                 "--quiet", "--json"]) == 0
    _same_prefix(factory, out, epoch_seq(factory, 40))
