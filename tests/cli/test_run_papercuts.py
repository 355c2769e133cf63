"""The papercuts of `run`, `peer`, `router` and `governor`: a malformed endpoint is one line and exit 2 before any
session opens (never Zenoh's own error), `--ledger` into a missing folder is one line, `peer --timeout` bounds
the whole wait, `governor` ends with exit 1 when no robot joins, every `governor` flag has help, the
unknown-scenario message names the scenarios once, and the progress line says what it counts."""

from __future__ import annotations

import argparse
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forestboard.cli import build_parser, main
from forestboard.app.progress import progress_printer
from governor.service.progress import Progress
from sim2d import NAMES

BAD_ENDPOINTS = ["foo", "tcp/127.0.0.1", "tcp/127.0.0.1:abc", "tcp/127.0.0.1:0", "tcp/127.0.0.1:65536",
                 "udp/127.0.0.1:7447", "tcp/:7447", "tcp/127.0.0.1:7447?x=1"]


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def _one_line(err: str) -> str:
    """The one line of an error (the notice an --insecure participant prints first aside)."""
    lines = [line for line in err.strip().splitlines() if ": --insecure: " not in line]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "ZError" not in err and ".rs:" not in err, err
    return lines[0]


@pytest.mark.parametrize("endpoint", BAD_ENDPOINTS)
@pytest.mark.parametrize("argv", [
    ("peer", "--robot", "r01", "--insecure", "--timeout", "5", "--connect"),
    ("agent", "--source", "agent", "--insecure", "--timeout", "5", "--connect"),
    ("router", "--insecure", "--listen"),
    ("governor", "factory", "--insecure", "--ledger", "{tmp}/g.mcap", "--listen"),
    ("governor", "factory", "--insecure", "--ledger", "{tmp}/g.mcap", "--connect"),
], ids=["peer", "agent", "router", "governor-listen", "governor-connect"])
def test_a_malformed_endpoint_is_one_line_and_exit_2(argv: tuple[str, ...], endpoint: str, tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = _run(capsys, *(a.format(tmp=tmp_path) for a in argv), endpoint)
    assert code == 2
    assert "not an endpoint; expected tcp/HOST:PORT or tls/HOST:PORT" in _one_line(err)
    assert not (tmp_path / "g.mcap").exists()


def test_zenoh_config_errors_are_plain_text() -> None:
    from peers.bus.zenoh import zenoh_config
    from peers.errors import ConfigError

    with pytest.raises(ConfigError) as caught:
        zenoh_config(connect=["foo"])
    assert "Endpoints must be of the form" in str(caught.value) and ".rs:" not in str(caught.value)


@pytest.mark.parametrize("command", ["run", "governor"])
def test_ledger_into_a_missing_folder_is_one_line_and_makes_no_folder(command: str, tmp_path: Path,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    where = tmp_path / "missing" / "deeper" / "x.mcap"
    extra = ["--peers", "inproc"] if command == "run" else ["--insecure", "--listen", "tcp/127.0.0.1:1"]
    code, _, err = _run(capsys, command, "factory", "--ledger", str(where), *extra)
    assert code == 2 and "no such folder for --ledger" in _one_line(err)
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("command", ["run", "governor"])
def test_the_unknown_scenario_message_names_the_scenarios_once(command: str, tmp_path: Path,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--peers", "inproc"] if command == "run" else ["--insecure", "--ledger", str(tmp_path / "g.mcap")]
    code, _, err = _run(capsys, command, "nope", *extra)
    line = _one_line(err)
    assert code == 2 and "unknown scenario 'nope'" in line
    assert all(line.count(n) == 1 for n in NAMES), line


def test_every_governor_flag_has_help() -> None:
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for command in ("governor", "run", "peer", "router"):
        missing = [a.dest for a in sub.choices[command]._actions if not a.help]
        assert not missing, f"{command}: {missing}"


def test_the_progress_line_counts_failed_checks_by_that_name(capsys: pytest.CaptureFixture[str]) -> None:
    show = progress_printer(False)
    show(Progress(epoch=3, completed=1, executable=9, commits=4, rejections=7, lost=()))  # type: ignore[operator]
    err = capsys.readouterr().err
    assert "failed checks     7" in err and "rejections" not in err


def test_run_agent_flags_are_checked(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    for argv, says in [(("--agent-url", "http://x/v1"), "need --agent"),
                       (("--agent", "openai"), "needs --url"),
                       (("--agent", "scripted", "--agent-source", "r01"), "already a participant"),
                       (("--agent", "scripted", "--agent-source", "a b"), "not a valid id")]:
        code, _, err = _run(capsys, "run", "factory", "--peers", "inproc", "--ledger", str(tmp_path / "a.mcap"),
                            *argv)
        assert code == 2 and says in _one_line(err), err
        assert not (tmp_path / "a.mcap").exists()


def free_endpoint() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _forestboard(*args: str, timeout: float) -> tuple[subprocess.CompletedProcess[str], float]:
    t0 = time.monotonic()
    done = subprocess.run([sys.executable, "-m", "forestboard", *args], capture_output=True, text=True,
                          timeout=timeout)
    return done, time.monotonic() - t0


@pytest.mark.network
@pytest.mark.timeout(120)
def test_peer_timeout_bounds_discovery(tmp_path: Path) -> None:
    _, startup = _forestboard("peer", "--help", timeout=45)  # this machine's interpreter start-up, as loaded now
    done, took = _forestboard("peer", "--robot", "r01", "--insecure", "--connect", free_endpoint(), "--timeout", "2",
                              timeout=55)
    assert done.returncode == 2 and "no governor answered" in _one_line(done.stderr)
    # discovery alone used to wait 30 s more than --timeout; start-up is measured beside it, not assumed
    assert took < 2 * startup + 20, f"peer --timeout 2 took {took:.1f} s (start-up {startup:.1f} s)"


@pytest.mark.network
@pytest.mark.timeout(60)
def test_governor_exits_1_when_no_robot_joins(tmp_path: Path) -> None:
    ledger = tmp_path / "g.mcap"
    done, _ = _forestboard("governor", "factory", "--insecure", "--ledger", str(ledger), "--listen", free_endpoint(),
                           "--join-timeout", "1", "--quiet", timeout=45)
    assert done.returncode == 1, done.stderr
    assert "no robot of mission factory-42-ours joined within 1 s" in _one_line(done.stderr)
    from ledger import MCAPStore

    with MCAPStore.open(ledger, "r") as store:
        assert store.head().count == 1  # the declaration alone: no empty mission was run
    assert done.stdout == ""


@pytest.mark.parametrize("command", ["run", "governor"])
@pytest.mark.parametrize("flags, says", [(("--stress", "2"), "--stress must be a number in [0, 1]"),
                                         (("--stress", "abc"), "--stress must be a number in [0, 1]"),
                                         (("--stress", "nan"), "--stress must be a number in [0, 1]"),
                                         (("--hazards", "guessed"), "--hazards must be one of declared, sensed")])
def test_bad_stress_or_hazards_is_one_line_and_writes_nothing(command: str, flags: tuple[str, ...], says: str,
                                                              tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--peers", "inproc"] if command == "run" else ["--insecure", "--listen", "tcp/127.0.0.1:1"]
    code, _, err = _run(capsys, command, "factory", "--ledger", str(tmp_path / "x.mcap"), *extra, *flags)
    assert code == 2 and says in _one_line(err)
    assert not (tmp_path / "x.mcap").exists()


def test_run_json_reports_stress_and_hazards_and_the_ledger_declares_them(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from governor.events import MissionDeclared, decode_event
    from ledger import MCAPStore

    code, out, _ = _run(capsys, "run", "factory", "--peers", "inproc", "--quiet", "--json", "--stress", "0.5",
                        "--hazards", "sensed", "--ledger", str(tmp_path / "s.mcap"))
    summary = json.loads(out)
    assert code == 0 and (summary["stress"], summary["hazards"]) == (0.5, "sensed")
    with MCAPStore.open(tmp_path / "s.mcap", "r") as store:
        decl = decode_event(next(iter(store.read(0, 1))).payload)
    assert isinstance(decl, MissionDeclared) and (decl.stress, decl.hazards, decl.constraints) == (0.5, "sensed", ())


@pytest.mark.network
@pytest.mark.timeout(120)
def test_governor_resume_refuses_a_ledger_declared_at_another_stress_or_hazard_mode(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    ledger = tmp_path / "s.mcap"
    assert main(["run", "factory", "--peers", "inproc", "--quiet", "--stress", "0.5", "--ledger", str(ledger)]) == 0
    capsys.readouterr()
    for flags in (["--stress", "0"], ["--stress", "0.5", "--hazards", "sensed"]):
        code, _, err = _run(capsys, "governor", "factory", "--insecure", "--ledger", str(ledger), "--resume",
                            "--listen", free_endpoint(), *flags)
        assert code == 2 and "declared at stress 0.5 with declared hazards" in _one_line(err)


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_stressed_sensed_mission_writes_the_same_ledger_with_robot_processes(tmp_path: Path) -> None:
    """Robot processes learn the stress level from the declaration and simulate that world: the lockstep ledger
    is byte-identical to the in-process one (at stress 0.5 the factory has another layout)."""
    import json

    heads = []
    for peers in ("inproc", "processes"):
        done, _ = _forestboard("run", "factory", "--stress", "0.5", "--hazards", "sensed", "--peers", peers,
                               "--insecure", "--quiet", "--json", "--ledger", str(tmp_path / f"{peers}.mcap"),
                               timeout=280)
        assert done.returncode == 0, done.stderr
        heads.append(json.loads(done.stdout)["head_hash"])
    assert heads[0] == heads[1]
