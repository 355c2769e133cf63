"""`run --peers processes` hands each robot its own bundle and, however the run ends, removes every private key it
made: what stays beside the ledger is `ca.pem`, the governor's public key and the manifest, and `replay --keys`
proves authorship with them. The run that ends normally is tests/system/test_run_agent.py's; here the run is
interrupted at its first progress report, with the robot processes already started, or ended by SIGTERM
(exit 143, one line: SIGTERM ends a command the way Ctrl-C does)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from system_support import read_ledger_count, wait_for

from forestboard.app.session import run_mission
from governor.service.progress import Progress

KEPT = ["ca.pem", "governor-signing.pub", "manifest.json"]


def kept_public_only(keys: Path) -> list[str]:
    """The files left in a run's key directory (there are no folders, so no bundle is left)."""
    return sorted(p.relative_to(keys).as_posix() for p in keys.rglob("*"))


@pytest.mark.network
@pytest.mark.timeout(240)
def test_an_interrupted_processes_run_leaves_no_private_key(tmp_path: Path) -> None:
    seen: list[Path] = []

    def interrupt(_progress: Progress) -> None:
        seen.extend(sorted((tmp_path / "run.keys").rglob("*.key")))
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_mission("factory", 42, "ours", peers="processes", ledger=tmp_path / "run.mcap", on_progress=interrupt)
    parts = json.loads((tmp_path / "run.keys" / "manifest.json").read_text())["participants"]
    assert {"router", "governor"} <= set(parts) and set(parts.values()) <= {"router", "governor", "robot", "fleet"}
    assert len(seen) == 1 + len(parts) + 1, seen  # ca.key, the participants', the governor's signing key: all made
    assert kept_public_only(tmp_path / "run.keys") == KEPT


@pytest.mark.network
@pytest.mark.timeout(240)
def test_a_processes_run_ended_by_sigterm_leaves_no_private_key_and_says_so(tmp_path: Path) -> None:
    keys = tmp_path / "run.keys"
    run = subprocess.Popen([sys.executable, "-m", "forestboard", "run", "factory", "--ledger", str(tmp_path / "run.mcap"),
                            "--json", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: run.poll() is not None or (keys / "manifest.json").is_file()
                        and read_ledger_count(tmp_path / "run.mcap") > 1, 120, every=0.05), "the run never started"
        assert run.poll() is None and sorted(keys.rglob("*.key")), "no private key to remove"
        run.send_signal(signal.SIGTERM)
        _out, err = run.communicate(timeout=120)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
    assert run.returncode == 143, err[-800:]
    assert err.strip().splitlines()[-1] == "forestboard run: terminated" and "Traceback" not in err
    assert kept_public_only(keys) == KEPT
