"""`forestboard compare`: a ledger with itself shows no difference; two methods on the same mission differ where
they differ; two different missions, a damaged ledger and a bad picture path are one line each."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main
from whatif_support import envelopes, record


@pytest.fixture(scope="module")
def two(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("two")
    return record(tmp, "factory", "ours"), record(tmp, "factory", "greedy")


def _json(capsys: pytest.CaptureFixture[str], *args: str) -> dict:  # type: ignore[type-arg]
    assert main(["compare", *args, "--json"]) == 0
    return json.loads(capsys.readouterr().out)  # type: ignore[no-any-return]


@pytest.mark.timeout(300)
def test_a_ledger_compared_with_itself_shows_no_difference_and_two_methods_do(
        two: tuple[Path, Path], capsys: pytest.CaptureFixture[str]) -> None:
    ours, greedy = two
    same = _json(capsys, str(ours), str(ours))
    assert same["first_differing_seq"] is None and same["identical_metrics"] and same["epochs_differing"] == 0
    assert same["commitments"]["only_a"] == same["commitments"]["only_b"] == 0 and same["commitments"]["both"] > 0
    assert all(m["delta"] == 0 for m in same["metrics"].values())
    assert main(["compare", str(ours), str(ours)]) == 0
    assert capsys.readouterr().out.strip().endswith("no difference")
    # control: two methods on the same mission differ, from the first event after the declaration's
    other = _json(capsys, str(ours), str(greedy))
    assert other["first_differing_seq"] == 0  # the declarations name different methods
    assert other["epochs_differing"] > 0 and other["fork_point"] is None
    committed = {c for e in other["epochs"] for c in (x["node"] for x in e["only_b"])}
    assert committed and other["methods"] == {"a": "ours", "b": "greedy"}
    assert other["metrics"]["commits"]["delta"] == other["metrics"]["commits"]["b"] - other["metrics"]["commits"]["a"]


@pytest.mark.timeout(300)
def test_compare_draws_both_missions(two: tuple[Path, Path], tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pair.png"
    assert main(["compare", str(two[0]), str(two[1]), "--png", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 50_000
    assert main(["compare", str(two[0]), str(two[1]), "--png", str(tmp_path / "nope" / "x.png")]) == 2
    assert main(["compare", str(two[0]), str(two[1]), "--png", str(tmp_path / "x.gif")]) == 2
    capsys.readouterr()


@pytest.mark.timeout(300)
def test_two_missions_or_a_damaged_ledger_are_one_line(two: tuple[Path, Path], tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "seed43.mcap"
    from forestboard.app.session import run_mission

    run_mission("factory", 43, "ours", peers="inproc", ledger=other)
    assert main(["compare", str(two[0]), str(other)]) == 2
    assert "not the same mission" in capsys.readouterr().err
    damaged = tmp_path / "damaged.mcap"
    data = bytearray(two[0].read_bytes())
    at = len(data) // 2
    data[at:at + 64] = b"\0" * 64
    damaged.write_bytes(bytes(data))
    assert main(["compare", str(two[0]), str(damaged)]) == 3
    err = capsys.readouterr().err.strip()
    assert "damaged" in err and len(err.splitlines()) == 1
    assert len(envelopes(two[0])) > 0
