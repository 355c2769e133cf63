"""CI gating and guidance: `run --fail-on` and `audit --fail-on` exit 4 when an audited count they name is above
0 — shown on the noisy agent without its gate, which commits invalid work, with the full method as the control
(same scenario, same flags: exit 0) — and the `run` summary ends with commands that work on the ledger it wrote."""

from __future__ import annotations

import json
import shlex
from pathlib import Path
from typing import Any

import pytest

from forestboard.cli import main

GATES = "invalid,lock,duplicate,abandoned"


def _cli(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    capsys.readouterr()
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    tmp = tmp_path_factory.mktemp("gate")
    out: dict[str, Any] = {"tmp": tmp}
    for method in ("noisy-agent-unverified", "ours"):
        ledger = tmp / f"{method}.mcap"
        code = main(["run", "factory", "--method", method, "--peers", "inproc", "--ledger", str(ledger), "--quiet",
                     "--json", "--fail-on", GATES])
        out[method] = (code, ledger)
    return out


def _metrics(capsys: pytest.CaptureFixture[str], ledger: Path) -> dict[str, Any]:
    code, out, err = _cli(capsys, "audit", str(ledger), "--metrics", "--json")
    assert code == 0, err
    value: dict[str, Any] = json.loads(out)
    return value


@pytest.mark.timeout(300)
def test_run_fails_on_invalid_commitments_and_its_control_passes(capsys: pytest.CaptureFixture[str],
                                                                  runs: dict[str, Any]) -> None:
    noisy_code, noisy = runs["noisy-agent-unverified"]
    ours_code, ours = runs["ours"]
    m = _metrics(capsys, noisy)
    assert m["invalid"] > 0  # what the gate is for: the auditor finds invalid work on this ledger
    assert noisy_code == 4 and noisy.exists()  # the ledger is kept: the gate judges it, it does not lose it
    c = _metrics(capsys, ours)
    assert (c["invalid"], c["lock_violations"], c["duplicates"], c["abandoned"]) == (0, 0, 0, 0)
    assert ours_code == 0


@pytest.mark.timeout(300)
def test_audit_fails_on_the_counts_it_names(capsys: pytest.CaptureFixture[str], runs: dict[str, Any]) -> None:
    _, noisy = runs["noisy-agent-unverified"]
    _, ours = runs["ours"]
    m = _metrics(capsys, noisy)
    code, out, err = _cli(capsys, "audit", str(noisy), "--fail-on", GATES)
    assert code == 4 and out  # the usual audit is printed, then the gate
    assert err.strip().splitlines() == [f"forestboard audit: --fail-on: invalid {m['invalid']}"
                                        + (f", lock {m['lock_violations']}" if m["lock_violations"] else "")
                                        + (f", duplicate {m['duplicates']}" if m["duplicates"] else "")
                                        + (f", abandoned {m['abandoned']}" if m["abandoned"] else "")
                                        + " (audited counts above 0); exit 4"]
    assert _cli(capsys, "audit", str(noisy), "--metrics", "--json", "--fail-on", "invalid")[0] == 4
    assert _cli(capsys, "audit", str(ours), "--fail-on", GATES)[0] == 0
    if m["duplicates"] == 0:  # a gate is per count: one at 0 passes on the same ledger
        assert _cli(capsys, "audit", str(noisy), "--fail-on", "duplicate")[0] == 0


def test_an_unknown_gate_is_one_line_before_anything_runs(capsys: pytest.CaptureFixture[str],
                                                           tmp_path: Path) -> None:
    ledger = tmp_path / "never.mcap"
    code, out, err = _cli(capsys, "run", "factory", "--peers", "inproc", "--ledger", str(ledger),
                          "--fail-on", "invalid,typo")
    assert code == 2 and "unknown typo" in err and len(err.strip().splitlines()) == 1
    assert not ledger.exists()
    assert _cli(capsys, "audit", str(tmp_path / "x.mcap"), "--fail-on", "nope")[0] == 2


@pytest.mark.timeout(300)
def test_the_run_summary_ends_with_commands_that_work(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    ledger = tmp_path / "next.mcap"
    code, out, err = _cli(capsys, "run", "factory", "--peers", "inproc", "--ledger", str(ledger), "--quiet")
    assert code == 0, err
    lines = out.splitlines()
    _, info, _ = _cli(capsys, "info", str(ledger), "--json")
    assert f"ended              {json.loads(info)['ended_reason']}" in lines  # why it ended, as info says
    start = lines.index("next:")
    commands = [shlex.split(x.split("  #")[0]) for x in lines[start + 1:]]
    assert len(commands) >= 4 and all(c[0] == "forestboard" for c in commands)
    assert {c[1] for c in commands} >= {"info", "log", "audit", "render", "view"}
    for c in commands:
        if c[1] == "view":  # it serves until stopped
            continue
        got, _, err = _cli(capsys, *c[1:])
        assert got == 0, (c, err)
