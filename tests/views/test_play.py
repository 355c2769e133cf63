"""`forestboard play`: a recorded mission republished in simulated time — onto Zenoh, one message per event on
the read-only keys fb/<m>/play/<kind> carrying what `log --json` prints, from --start on; and to a Foxglove client,
playing from --start once it subscribes and ending by itself when playback ends. Loopback, free ports, bounded
waits; the only process started is the player, ended by itself or killed by its pid."""

from __future__ import annotations

import json
import os
import struct
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from websockets.sync.client import connect

from forestboard.cli import main
from peers.bus.zenoh import ZenohBus, zenoh_config
from test_view_server import SUBPROTOCOL, _collect, _data, _serving_port

pytestmark = [pytest.mark.network]


def _free_endpoint() -> str:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _log(capsys: pytest.CaptureFixture[str], ledger: Path) -> list[dict[str, Any]]:
    capsys.readouterr()
    assert main(["log", str(ledger), "--json"]) == 0
    return [json.loads(x) for x in capsys.readouterr().out.splitlines()]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("start", [0.0, 500.0])
def test_play_publishes_every_event_on_its_play_key(capsys: pytest.CaptureFixture[str], factory_ledger: Path,
                                                    start: float) -> None:
    want = [r for r in _log(capsys, factory_ledger) if r["log_time_ns"] >= start * 1e9]
    mission = want[0]["event"]["mission"] if start == 0 else _log(capsys, factory_ledger)[0]["event"]["mission"]
    ep = _free_endpoint()
    got: list[tuple[str, dict[str, Any]]] = []
    lock, done = threading.Lock(), threading.Event()

    def take(key: str, payload: bytes) -> None:
        with lock:
            got.append((key, json.loads(payload)))
            if len(got) >= len(want):
                done.set()

    listener = ZenohBus(zenoh_config(mode="peer", listen=[ep]))
    try:
        listener.subscribe(f"fb/{mission}/play/*", take)
        code = main(["play", str(factory_ledger), "--connect", ep, "--insecure", "--rate", "2000",
                     "--start", str(start)])
        assert code == 0
        assert done.wait(30), f"{len(got)} of {len(want)} events arrived"
    finally:
        listener.close()
    with lock:
        records = sorted((r for _, r in got), key=lambda r: r["seq"])
        keys = {k for k, _ in got}
    assert records == want
    assert keys == {f"fb/{mission}/play/{r['kind']}" for r in want}


def test_play_refuses_bad_flags(capsys: pytest.CaptureFixture[str], factory_ledger: Path) -> None:
    for argv, says in [(["--connect", "tcp/127.0.0.1:7447"], "needs --insecure"),
                       (["--connect", "tcp/127.0.0.1:7447", "--insecure", "--rate", "0"], "--rate must be"),
                       (["--foxglove", "0", "--start", "-3"], "--start must be"),
                       (["--connect", "nowhere", "--insecure"], "not an endpoint")]:
        capsys.readouterr()
        assert main(["play", str(factory_ledger), *argv]) == 2
        err = capsys.readouterr().err
        assert says in err and "Traceback" not in err


def _tf_times(ledger_fox: Path) -> list[int]:
    with ledger_fox.open("rb") as f:
        return [m.log_time for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/tf"]


@pytest.mark.timeout(150)
def test_play_to_foxglove_starts_at_the_asked_time_and_ends_by_itself(capsys: pytest.CaptureFixture[str],
                                                                      factory_ledger: Path, tmp_path: Path) -> None:
    fox = tmp_path / "fox.mcap"
    assert main(["export", str(factory_ledger), "--foxglove", str(fox)]) == 0
    times = _tf_times(fox)
    start_ns = 500 * 10**9
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "play", str(factory_ledger), "--foxglove", "0",
                             "--rate", "500", "--start", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, env=dict(os.environ, PYTHONUNBUFFERED="1"))
    with proc:
        _watch_play(proc, times, start_ns)


def _watch_play(proc: subprocess.Popen[str], times: list[int], start_ns: int) -> None:
    try:
        port = _serving_port(proc, timeout=30)
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10, close_timeout=2) as ws:
            ops, _ = _collect(ws, lambda o, f: len(o.get("channels", {}).get("all", [])) >= 9, timeout=10)
            tf = next(c for c in ops["channels"]["all"] if c["topic"] == "/tf")
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": tf["id"]}]}))
            _, frames = _collect(ws, lambda o, f: _data(f, 1) and struct.unpack_from(
                "<Q", [x for x in f if x[0] == 1][-1], 5)[0] >= times[-1], timeout=60)
        stamps = [struct.unpack_from("<Q", f, 5)[0] for f in frames if f[0] == 1]
        assert stamps[0] <= start_ns  # the latest pose at the start time, sent on subscribing
        assert all(t > start_ns for t in stamps[1:])  # then only what comes after the start
        assert stamps[-1] == times[-1]  # played to the end
        assert proc.wait(timeout=60) == 0  # and ends by itself
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
