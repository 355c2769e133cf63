"""`forestboard scenario`: counts as a table or JSON, clear one-line errors for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from forestboard.cli import main


def test_json_has_exactly_the_documented_keys(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenario", "factory", "--seed", "42", "--json"]) == 0
    row = json.loads(capsys.readouterr().out)
    assert list(row) == ["scenario", "seed", "robots", "robot_ids", "executable_nodes", "unknown_fraction", "trees",
                         "cross_tree_dependencies", "resources", "faults"]
    assert (row["robots"], row["executable_nodes"], row["trees"], row["cross_tree_dependencies"]) == (12, 72, 5, 16)
    assert row["robot_ids"][0] == "r01" and len(row["robot_ids"]) == 12


def test_table_and_png(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "small.png"
    assert main(["scenario", "small", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    assert "executable nodes" in out and "76" in out
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["scenario", "huge"], "valid names: factory, small, medium, large, xl"),
        (["scenario", "small", "--seed", "-1"], "non-negative"),
        (["scenario", "factory", "--stress", "2"], "stress"),
    ],
)
def test_bad_input_is_one_line_without_traceback(capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
