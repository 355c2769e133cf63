"""A run that exits 0 still says what it should not hide, one warning line each on stderr: commitments the
auditor found invalid, and a mission stopped by the epoch limit with work left (which used to pass silently).
And two small papercuts: `bench --help` offers only the peers bench runs, and `scenario --png` says what it
wrote."""

from __future__ import annotations

from pathlib import Path

import pytest

import synthetic
from forestboard.cli import main
from forestboard.commands.run import _warnings
from governor.events import MissionEnded
from governor.service.journal import Journal
from ledger import MCAPStore


@pytest.mark.timeout(300)
def test_invalid_commitments_are_a_warning_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    gated, ungated = tmp_path / "gated.mcap", tmp_path / "ungated.mcap"
    assert main(["run", "--peers", "inproc", "--quiet", "--method", "noisy-agent-unverified",
                 "--ledger", str(ungated)]) == 0
    out, err = capsys.readouterr()
    invalid = int(next(line.split()[-1] for line in out.splitlines() if line.startswith("invalid ")))
    assert invalid > 0
    assert f"warning: the auditor found {invalid} invalid commitment(s)" in err
    # the control: the gated agent's run has none, and says nothing
    assert main(["run", "--peers", "inproc", "--quiet", "--method", "noisy-agent", "--ledger", str(gated)]) == 0
    out, err = capsys.readouterr()
    assert "invalid            0" in out and "warning" not in err


def _ended(path: Path, reason: str) -> str:
    with MCAPStore.create(path) as store:
        j = Journal(store, snapshot_every=50)
        j.append([synthetic.declaration(nodes=4, robots=1, trees=1)], 0)
        j.append([MissionEnded(epoch=1500, tick=30000, reason=reason)], 0)
    return str(path)


def test_the_epoch_limit_is_a_warning_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    metrics = {"epochs": 1500, "invalid": 0, "invalid_knowable": 0, "invalid_unforeseeable": 0}
    _warnings(_ended(tmp_path / "cap.mcap", "epoch limit reached"), metrics)
    assert "warning: the mission stopped at the epoch limit (1500 epochs)" in capsys.readouterr().err
    _warnings(_ended(tmp_path / "done.mcap", "all executable nodes completed"), metrics)
    assert capsys.readouterr().err == ""


def test_bench_help_offers_only_what_bench_runs(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit):
        main(["bench", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "{inproc}" in text and "{inproc,processes}" not in text
    assert "about two minutes on 2 workers" in text and "one-minute" not in text


def test_scenario_png_says_what_it_wrote(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "map.png"
    assert main(["scenario", "factory", "--png", str(out)]) == 0
    assert f"wrote {out}: the map of factory (seed 42)" in capsys.readouterr().err
    assert out.stat().st_size > 1000
