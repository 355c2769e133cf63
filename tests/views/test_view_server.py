"""`forestboard view` serves a mission for playback: a client speaking Foxglove's WebSocket protocol on loopback
sees the advertised channels, receives the scene when it subscribes, and gets the mission's messages once it asks
the server to play. foxglove-sdk 0.30's server takes the protocol's v1 framing (JSON ops; binary message data,
playback control and playback state) under the subprotocol name `foxglove.sdk.v1`, and refuses a handshake
without it."""

from __future__ import annotations

import json
import os
import re
import selectors
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from websockets.sync.client import connect

from view_support import proto_fields

pytestmark = [pytest.mark.network, pytest.mark.timeout(150)]
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA, PLAYBACK_CONTROL, PLAYBACK_STATE = 0x01, 0x03, 0x05


def _serving_port(proc: subprocess.Popen[str], timeout: float) -> int:
    """The port from the server's 'serving ... at ws://HOST:PORT' line on stderr, waited for up to `timeout`."""
    assert proc.stderr is not None
    deadline, seen = time.monotonic() + timeout, []
    with selectors.DefaultSelector() as sel:
        sel.register(proc.stderr, selectors.EVENT_READ)
        while time.monotonic() < deadline:
            if not sel.select(timeout=max(0.0, deadline - time.monotonic())):
                break
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            found = re.search(r"ws://127\.0\.0\.1:(\d+)", line)
            if found:
                return int(found.group(1))
    raise AssertionError(f"the server did not report its port: {''.join(seen)!r}")


def _play(request_id: str, speed: float, seek_ns: int | None) -> bytes:
    rid = request_id.encode()
    return struct.pack("<BBfBQI", PLAYBACK_CONTROL, 0, speed, seek_ns is not None, seek_ns or 0, len(rid)) + rid


def _collect(ws: object, until: object, timeout: float) -> tuple[dict[str, dict], list[bytes]]:
    """JSON ops by name and binary frames, received until `until(ops, frames)` holds or `timeout` passes."""
    ops: dict[str, dict] = {}
    frames: list[bytes] = []
    deadline = time.monotonic() + timeout
    while not until(ops, frames):  # type: ignore[operator]
        left = deadline - time.monotonic()
        assert left > 0, f"timed out; ops {sorted(ops)}, {len(frames)} binary frames"
        try:
            msg = ws.recv(timeout=left)  # type: ignore[attr-defined]
        except TimeoutError:
            continue
        if isinstance(msg, str):
            body = json.loads(msg)
            ops.setdefault(body["op"], body)
            if body["op"] == "advertise":
                ops.setdefault("channels", {"all": []})["all"] += body["channels"]
        else:
            frames.append(msg)
    return ops, frames


def _data(frames: list[bytes], sub: int) -> list[bytes]:
    return [f[13:] for f in frames if f[0] == MESSAGE_DATA and struct.unpack_from("<I", f, 1)[0] == sub]


def test_a_foxglove_client_sees_channels_scene_and_playback(factory_ledger: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "view", str(factory_ledger), "--port", "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env=dict(os.environ, PYTHONUNBUFFERED="1"))
    with proc:
        _exercise(proc)


def _exercise(proc: subprocess.Popen[str]) -> None:
    try:
        port = _serving_port(proc, timeout=30)
        with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10,
                     close_timeout=2) as ws:
            assert ws.subprotocol == SUBPROTOCOL
            ops, _ = _collect(ws, lambda o, f: "serverInfo" in o and len(o.get("channels", {}).get("all", [])) >= 9,
                              timeout=10)
            info = ops["serverInfo"]
            assert {"playbackControl", "time"} <= set(info["capabilities"])
            channels = {c["topic"]: c for c in ops["channels"]["all"]}
            assert channels["/map"]["schemaName"] == "foxglove.SceneUpdate"
            assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
            assert channels["/log"]["schemaName"] == "foxglove.Log"
            assert channels["/energy"]["schemaEncoding"] == "jsonschema"
            subs = {"/map": 1, "/sites": 2, "/tf": 3, "/log": 4}
            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": sid, "channelId": channels[t]["id"]} for t, sid in subs.items()]}))
            _, frames = _collect(ws, lambda o, f: _data(f, 1) and _data(f, 2), timeout=10)
            assert b"obstacles" in _data(frames, 1)[0]  # the map's scene arrives on subscribing, before playing
            ws.send(_play("play-1", speed=2000.0, seek_ns=0))
            _, frames = _collect(ws, lambda o, f: len(_data(f, 3)) >= 5 and _data(f, 4), timeout=20)
            assert any(f[0] == PLAYBACK_STATE and b"play-1" in f for f in frames)  # the answer to the request
            names = {proto_fields(d)[4][0] for d in _data(frames, 4)}
            assert b"commit" in names or b"rejection" in names
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=45) == 130  # bounded; a loaded machine takes its time to shut the server down
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
