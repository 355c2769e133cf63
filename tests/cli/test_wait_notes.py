"""A wait is never silence: a governor connecting to a router that is not up, a governor whose robots have not
joined, and a peer whose governor is not there each say, every 5 seconds, what they wait for. Each process is
one this test starts, on a free loopback port, bounded by its own timeout flag or killed by its pid."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from forestboard.app.waiting import saying, unchanged


def free_endpoint() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _stderr_within(args: list[str], seconds: float, cwd: Path) -> tuple[int | None, str]:
    """Run forestboard with `args`, killed (by its pid) if it is still running after `seconds`."""
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", *args], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)
    try:
        _, err = proc.communicate(timeout=seconds)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate(timeout=30)
        return None, err
    return proc.returncode, err


@pytest.mark.timeout(90)
def test_a_governor_says_it_waits_for_its_router(tmp_path: Path) -> None:
    ep = free_endpoint()
    _, err = _stderr_within(["governor", "factory", "--seed", "42", "--ledger", str(tmp_path / "g.mcap"),
                             "--insecure", "--connect", ep], 12.0, tmp_path)
    notes = [ln for ln in err.splitlines() if "waiting for the router at " + ep in ln]
    assert notes, err
    assert not (tmp_path / "g.mcap").exists()  # nothing written while the bus is not there


@pytest.mark.timeout(90)
def test_a_governor_says_it_waits_for_robots_then_gives_up(tmp_path: Path) -> None:
    code, err = _stderr_within(["governor", "factory", "--seed", "42", "--ledger", str(tmp_path / "g.mcap"),
                                "--insecure", "--listen", free_endpoint(), "--join-timeout", "11"], 60.0, tmp_path)
    assert code == 1, err
    notes = [ln for ln in err.splitlines() if "waiting for a robot of mission factory-42-ours to join" in ln]
    assert len(notes) >= 2 and "of 11 s" in notes[0], err  # one at 5 s, one at 10 s


@pytest.mark.timeout(90)
def test_a_peer_says_it_waits_for_its_governor(tmp_path: Path) -> None:
    code, err = _stderr_within(["peer", "--robot", "r01", "--insecure", "--connect", free_endpoint(),
                                "--timeout", "11"], 60.0, tmp_path)
    assert code == 2, err
    notes = [ln for ln in err.splitlines() if ln.startswith("peer r01: ") and "waiting for" in ln
             or "looking for a mission" in ln]
    assert notes, err


def test_a_note_comes_only_while_the_wait_does_not_move() -> None:
    value = [0]
    what = unchanged(lambda: value[0], lambda s: f"stuck for {s:g} s")
    value[0] = 1
    assert what(5.0) is None  # it moved since the start: nothing to say
    assert what(10.0) == "stuck for 5 s"
    assert what(15.0) == "stuck for 10 s"
    value[0] = 2
    assert what(20.0) is None
    assert what(25.0) == "stuck for 5 s"


def test_saying_stops_with_its_block() -> None:
    lines: list[str] = []

    class Out:
        def write(self, s: str) -> None:
            lines.extend(x for x in s.splitlines() if x)

        def flush(self) -> None:
            pass

    with saying(lambda s: "still waiting", every=0.01, stream=Out()):  # type: ignore[arg-type]
        deadline = time.monotonic() + 10
        while not lines and time.monotonic() < deadline:
            time.sleep(0.01)
    said = len(lines)
    time.sleep(0.1)
    assert said >= 1 and len(lines) == said and set(lines) == {"still waiting"}
