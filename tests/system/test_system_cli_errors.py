"""A governor whose port is taken, or a peer with nothing to connect to, says so in one line (exit 2) — no
traceback, and no ledger left behind that would make the next run refuse with "exists"."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from system_support import forestboard, free_endpoint

pytestmark = [pytest.mark.network, pytest.mark.timeout(120)]


def test_governor_on_a_taken_port_writes_no_ledger(tmp_path: Path) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        ep = f"tcp/127.0.0.1:{s.getsockname()[1]}"
        ledger = tmp_path / "l.mcap"
        r = forestboard("governor", "small", "--insecure", "--ledger", str(ledger), "--listen", ep, "--quiet")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()[1:]  # after the --insecure notice
    assert len(lines) == 1 and ep in lines[0] and "Traceback" not in r.stderr
    assert not ledger.exists()


def test_client_peer_with_nothing_listening_gives_up_in_one_line() -> None:
    ep = free_endpoint()
    r = forestboard("peer", "--robot", "r01", "--insecure", "--client", "--connect", ep, "--timeout", "1")
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()[1:]  # after the --insecure notice
    assert len(lines) == 1 and lines[0].startswith("forestboard peer: error: cannot open a Zenoh session")
    assert ep in lines[0]
