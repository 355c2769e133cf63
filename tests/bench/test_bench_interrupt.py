"""SIGTERM to `forestboard bench` ends the grid at once: exit 130, one line, and no worker process left running
its job; the next invocation resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _wait(pred, timeout: float) -> bool:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not pred():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


@pytest.mark.timeout(180)
def test_sigterm_ends_the_workers_too(tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "bench", "--scenarios", "medium", "--seeds", "42-45",
                             "--methods", "ours", "--jobs", "2", "--out", str(out), "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        ledgers = out / "ledgers"
        assert _wait(lambda: ledgers.is_dir() and any(ledgers.glob("*.mcap")), 120), "no job started"
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert err.strip().splitlines()[-1] == "forestboard bench: interrupted"
        assert "Traceback" not in err
        assert _wait(lambda: not _group_alive(proc.pid), 30), "a worker outlived the bench"
    finally:
        if _group_alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.wait(timeout=10)
