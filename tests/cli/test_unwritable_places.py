"""Where a ledger cannot be written, every mission command says so in one line, exit 2, and writes nothing:
`run --ledger` into a read-only folder, `run` in a read-only working directory (the default `runs/` cannot be
made), `governor --ledger` into a read-only folder. Two runs started together on the default ledger path each
get a ledger of their own (the file is made atomically; a name taken meanwhile moves on to the next), and
`run --foxglove PORT` on a taken port fails before any ledger exists.

A read-only folder is a read-only tmpfs mount when the tests run as root (root ignores permission bits), else a
folder without write permission; the control writes into the same kind of folder made writable."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from forestboard.cli import main

READ_ONLY = "Read-only file system" if os.geteuid() == 0 else "Permission denied"


@pytest.fixture
def read_only(tmp_path: Path) -> Iterator[Path]:
    """A folder nobody (root included) can write into."""
    folder = tmp_path / "ro"
    folder.mkdir()
    if os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
        return
    made = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if made.returncode != 0:
        pytest.skip(f"cannot mount a read-only tmpfs here: {made.stderr.strip()}")
    try:
        yield folder
    finally:
        subprocess.run(["umount", str(folder)], check=True)


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [line for line in err.strip().splitlines() if ": --insecure: " not in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_the_read_only_fixture_refuses_a_write(read_only: Path) -> None:
    with pytest.raises(OSError):
        (read_only / "x").write_bytes(b"x")


def test_run_ledger_into_a_read_only_folder_is_one_line(read_only: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["run", "--peers", "inproc", "--quiet", "--ledger", str(read_only / "a.mcap")])
    assert code == 2
    assert f"a.mcap: cannot write the ledger here ({READ_ONLY})" in _one_line(capsys)
    assert list(read_only.iterdir()) == []


def test_run_in_a_read_only_working_directory_is_one_line(read_only: Path, monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(read_only)
    code = main(["run", "--peers", "inproc", "--quiet"])
    assert code == 2
    assert f"runs: cannot make the folder for the ledger ({READ_ONLY}); choose another --ledger" in _one_line(capsys)


@pytest.mark.network
@pytest.mark.timeout(60)
def test_governor_ledger_into_a_read_only_folder_is_one_line(read_only: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["governor", "factory", "--insecure", "--listen", f"tcp/127.0.0.1:{_free_port()}",
                 "--ledger", str(read_only / "g.mcap")])
    assert code == 2
    assert f"g.mcap: cannot write the ledger here ({READ_ONLY})" in _one_line(capsys)


def test_a_default_name_taken_meanwhile_moves_on_to_the_next(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The race of two runs, made certain: the name the run chose is taken between its choice and its creation."""
    from forestboard.app import session

    monkeypatch.chdir(tmp_path)
    chosen = session.default_ledger("factory", 42, "ours")
    chosen.parent.mkdir()
    chosen.write_bytes(b"another run's ledger")
    store, path = session._new_ledger(chosen, ("factory", 42, "ours"))
    store.close()
    assert path == Path("runs/factory-s42-ours-2.mcap") and path.stat().st_size > 0
    assert chosen.read_bytes() == b"another run's ledger"
    with pytest.raises(session.UserError, match="a run never overwrites a ledger"):  # a --ledger path: never moved
        session._new_ledger(chosen, None)


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_two_runs_started_together_on_the_default_path_both_succeed(tmp_path: Path) -> None:
    runs = [subprocess.Popen([sys.executable, "-m", "forestboard", "run", "--peers", "inproc", "--quiet"],
                             cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            for _ in range(2)]
    outs = [p.communicate(timeout=220) for p in runs]
    for p, (_out, err) in zip(runs, outs, strict=True):
        assert p.returncode == 0 and "Traceback" not in err, err
    ledgers = sorted(f.name for f in (tmp_path / "runs").glob("*.mcap"))
    assert ledgers == ["factory-s42-ours-2.mcap", "factory-s42-ours.mcap"]
    heads = {line.split()[-1] for out, _ in outs for line in out.splitlines() if line.startswith("head hash")}
    assert len(heads) == 1  # the same mission twice: the same ledger, in two files


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.timeout(60)
def test_run_foxglove_on_a_taken_port_writes_no_ledger(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        ledger = tmp_path / "l.mcap"
        argv = ["run", "--peers", "inproc", "--quiet", "--ledger", str(ledger), "--foxglove", str(port)]
        assert main(argv) == 2
        assert f"--foxglove {port}: the port is taken" in _one_line(capsys)
        assert list(tmp_path.iterdir()) == []
        assert main(argv) == 2  # the same command again says the same, not "a run never overwrites a ledger"
        assert "the port is taken" in _one_line(capsys)
