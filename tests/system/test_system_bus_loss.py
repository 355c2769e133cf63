"""The bus itself failing is not the loss of the robots behind it (the router layout with keys, Small seed 42).

A router paused (SIGSTOP) past every session's lease makes every liveliness token vanish from the governor's view
at once: the governor's own link to the router is gone, not the robots. The governor must hold the open epoch, go
on when the bus is back, and declare nobody lost — so the ledger ends with the head of an unfaulted run (made in
the same test, in-process: a lockstep ledger does not depend on who runs it, or where). The control: the same pause
with one robot really killed during it still declares that robot lost, once the grace has passed after the
governor is reconnected."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from system_support import events, free_endpoint, read_ledger, read_ledger_count, wait_for

from governor.events import MissionEnded, RobotLost

PAUSE_S = 15.0  # past the router's 10 s lease: every session's link to it expires


def _popen(args: list[str], err: Path) -> subprocess.Popen[bytes]:
    with open(err, "wb") as f:
        return subprocess.Popen([sys.executable, "-m", "forestboard", *args], stdout=subprocess.DEVNULL, stderr=f)


@contextmanager
def _router_layout(tmp: Path) -> Iterator[tuple[dict[str, subprocess.Popen[bytes]], Path]]:
    """A router, the governor and Small's six robots, all with keys, all ended by pid when the block ends."""
    from sim2d import generate

    kdir, ledger = tmp / "keys", tmp / "ledger.mcap"
    made = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(kdir), "small", "--method", "ours"],
                          capture_output=True, text=True, timeout=60)
    assert made.returncode == 0, made.stderr
    ep = free_endpoint().replace("tcp/", "tls/")
    procs: dict[str, subprocess.Popen[bytes]] = {}
    try:
        procs["router"] = _popen(["router", "--keys", str(kdir / "router"), "--listen", ep], tmp / "router.err")
        procs["governor"] = _popen(["governor", "small", "--keys", str(kdir / "governor"), "--connect", ep, "--ledger",
                                    str(ledger), "--quiet", "--join-timeout", "120"], tmp / "governor.err")
        for r in sorted(x.id for x in generate("small", 42).robots):
            procs[r] = _popen(["peer", "--robot", r, "--keys", str(kdir / r), "--connect", ep, "--timeout", "200"],
                              tmp / f"peer-{r}.err")
        yield procs, ledger
    finally:
        for p in procs.values():
            if p.poll() is None:
                if p is procs.get("router"):
                    os.kill(p.pid, signal.SIGCONT)
                p.kill()
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


def _unfaulted_head(tmp: Path) -> str:
    from forestboard.app.session import run_mission

    return run_mission("small", 42, "ours", ledger=tmp / "unfaulted.mcap").head_hash


def _pause_router_mid_mission(procs: dict[str, subprocess.Popen[bytes]], ledger: Path,
                              during: Callable[[], None] | None = None) -> None:
    """SIGSTOP the router once the mission is under way, SIGCONT it PAUSE_S later (calling `during` meanwhile)."""
    assert wait_for(lambda: read_ledger_count(ledger) > 200 or procs["governor"].poll() is not None, 120,
                    every=0.05), "the mission never got under way"
    assert procs["governor"].poll() is None, "the mission ended before the fault"
    router = procs["router"]
    os.kill(router.pid, signal.SIGSTOP)
    try:
        if during is not None:
            during()
        wait_for(lambda: False, PAUSE_S, every=0.2)
    finally:
        os.kill(router.pid, signal.SIGCONT)


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_router_paused_past_its_lease_loses_no_robot_and_leaves_the_head_unchanged(tmp_path: Path) -> None:
    expected = _unfaulted_head(tmp_path)
    with _router_layout(tmp_path) as (procs, ledger):
        _pause_router_mid_mission(procs, ledger)
        gov = procs["governor"]
        assert wait_for(lambda: gov.poll() is not None, 200, every=0.2), "the mission did not end"
        assert gov.returncode == 0, (tmp_path / "governor.err").read_text()[-800:]
    envs = read_ledger(ledger)
    evs = events(envs)
    assert not [e for e in evs if isinstance(e, RobotLost)]
    assert isinstance(evs[-1], MissionEnded)
    assert envs[-1].hash == expected


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_robot_killed_while_the_router_is_paused_is_still_lost(tmp_path: Path) -> None:
    with _router_layout(tmp_path) as (procs, ledger):
        victim = procs["r01"]

        def kill_victim() -> None:
            victim.kill()
            victim.wait(timeout=10)

        _pause_router_mid_mission(procs, ledger, during=kill_victim)
        gov = procs["governor"]
        assert wait_for(lambda: gov.poll() is not None, 200, every=0.2), "the mission did not end"
        assert gov.returncode == 0, (tmp_path / "governor.err").read_text()[-800:]
    lost = [e for e in events(read_ledger(ledger)) if isinstance(e, RobotLost)]
    assert [e.robot for e in lost] == ["r01"]
