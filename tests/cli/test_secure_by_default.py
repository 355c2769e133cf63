"""Every networked participant is secure by default: `router`, `governor`, `peer` and `agent` refuse to start
without `--keys DIR` or an explicit `--insecure` (one line naming both, exit 2, before any session opens), refuse
both at once, and an `--insecure` one says so on stderr."""

from __future__ import annotations

from pathlib import Path

import pytest

from forestboard.cli import main

COMMANDS = {
    "router": ("router",),
    "governor": ("governor", "factory", "--ledger", "{tmp}/g.mcap"),
    "peer": ("peer", "--robot", "r01"),
    "agent": ("agent", "--source", "agent"),
}
# what makes each command stop with exit 2 right after the security choice, before it opens a session
BAD_INPUT = {"router": ("--listen", "nope"), "governor": ("--stress", "2"), "peer": ("--connect", "nope"),
             "agent": ("--connect", "nope")}


def _run(capsys: pytest.CaptureFixture[str], tmp_path: Path, command: str, *extra: str) -> tuple[int, list[str]]:
    code = main([a.format(tmp=tmp_path) for a in COMMANDS[command]] + list(extra))
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_without_keys_or_insecure_a_participant_refuses_to_start(command: str, tmp_path: Path,
                                                                 capsys: pytest.CaptureFixture[str]) -> None:
    code, lines = _run(capsys, tmp_path, command)
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith(f"forestboard {command}: error:") and "--keys DIR" in lines[0]
    assert "--insecure" in lines[0]
    assert not (tmp_path / "g.mcap").exists()


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_keys_and_insecure_together_are_refused(command: str, tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    code, lines = _run(capsys, tmp_path, command, "--keys", str(tmp_path), "--insecure")
    assert code == 2 and len(lines) == 1 and "--keys and --insecure exclude each other" in lines[0], lines


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_insecure_says_so_on_stderr(command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, lines = _run(capsys, tmp_path, command, "--insecure", *BAD_INPUT[command])
    assert code == 2 and len(lines) == 2, lines
    assert lines[0].startswith(f"forestboard {command}: --insecure: plain TCP, no TLS, no access control")
    assert lines[1].startswith(f"forestboard {command}: error:")
