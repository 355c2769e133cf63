"""A writer killed mid-append loses no event it acknowledged, and the file reopens as a valid chain."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from ledger import open_ledger, verify_chain

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent


def _run_and_kill(path: Path, acks_before_kill: int) -> int:
    """Start a writer, wait for ``acks_before_kill`` acknowledgements, SIGKILL it; return the last acked seq."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), str(HERE)])}
    proc = subprocess.Popen([sys.executable, str(HERE / "crash_writer.py"), str(path), "100000"],
                            stdout=subprocess.PIPE, text=True, env=env, cwd=ROOT)
    assert proc.stdout is not None
    last = -1
    try:
        ready = proc.stdout.readline()
        assert ready.startswith("ready"), ready
        for _ in range(acks_before_kill):
            line = proc.stdout.readline()
            assert line, "writer exited before it was killed"
            last = int(line)
        os.kill(proc.pid, signal.SIGKILL)
        for line in proc.stdout:  # acknowledgements already printed before the kill landed
            last = int(line)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    return last


@pytest.mark.timeout(60)
@pytest.mark.network
def test_sigkill_mid_write_loses_no_acknowledged_event(tmp_path: Path) -> None:
    path = tmp_path / "crash.mcap"
    for round_, acks in enumerate((300, 200)):
        last = _run_and_kill(path, acks)
        store, rec = open_ledger(path)
        with store:
            got = list(store.read())
        assert store.head().count >= last + 1, f"round {round_}: acked seq {last} lost ({rec})"
        check = verify_chain(got)
        assert check.ok and check.valid_count == len(got)
        assert rec.reason is not None  # never closed: reported, recovered by a full scan
