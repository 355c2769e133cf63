"""`run --foxglove`: a mission streamed live to the Foxglove app while it runs. A client speaking Foxglove's
WebSocket protocol (subprotocol `foxglove.sdk.v1`) on loopback sees the advertised channels and receives the map,
the sites, the robots' transforms (interpolated between reports, too) and the log while the mission is held at an epoch's end, then the rest; the
ledger is the one the run writes without the stream."""

from __future__ import annotations

import json
import socket
import struct
import threading
from pathlib import Path
from typing import Any

import pytest
from websockets.sync.client import connect

from forestboard.app.session import run_mission
from test_view_server import SUBPROTOCOL, _collect, _data

HELD_EPOCH = 3  # the mission waits at the end of this epoch until the client has seen its scene


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.network
@pytest.mark.timeout(120)
def test_a_foxglove_client_receives_the_mission_while_it_runs(tmp_path: Path) -> None:
    port, listening, seen = _free_port(), threading.Event(), threading.Event()
    held: list[int] = []
    out: dict[str, Any] = {}

    def progress(p: Any) -> None:
        if p.epoch == HELD_EPOCH:
            held.append(p.epoch)
            assert seen.wait(timeout=60), "the client saw no scene while the mission was held"

    def run() -> None:
        out["result"] = run_mission("factory", 42, "ours", peers="inproc", ledger=tmp_path / "live.mcap",
                                    foxglove=port, on_live=lambda _p: listening.set(), on_progress=progress)

    mission = threading.Thread(target=run, daemon=True)
    mission.start()
    assert listening.wait(timeout=60)
    with connect(f"ws://127.0.0.1:{port}", subprotocols=[SUBPROTOCOL], open_timeout=10, close_timeout=2) as ws:
        ops, _ = _collect(ws, lambda o, f: len(o.get("channels", {}).get("all", [])) >= 9, timeout=20)
        assert "time" in ops["serverInfo"]["capabilities"]
        channels = {c["topic"]: c for c in ops["channels"]["all"]}
        assert channels["/robots"]["schemaName"] == "foxglove.SceneUpdate"
        assert channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
        subs = {"/map": 1, "/sites": 2, "/tf": 3, "/log": 4, "/paths": 5}
        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
            {"id": sid, "channelId": channels[t]["id"]} for t, sid in subs.items()]}))
        _, frames = _collect(ws, lambda o, f: all(_data(f, s) for s in (1, 2, 3)), timeout=60)
        # received while the mission was running: it cannot pass HELD_EPOCH before the client has seen the scene
        # (on a loaded machine the client may see it before the mission even reaches that epoch)
        assert mission.is_alive() and held in ([], [HELD_EPOCH])
        assert b"obstacles" in _data(frames, 1)[0]
        seen.set()
        _, rest = _collect(ws, lambda o, f: _data(f, 4) and len(_data(f, 3)) >= 250 or not mission.is_alive(),
                           timeout=60)
        assert _data(frames + rest, 4) and _data(frames + rest, 5)  # log entries and committed paths came live
        tf_times = [struct.unpack_from("<Q", f, 5)[0] for f in frames + rest
                    if f[0] == 1 and struct.unpack_from("<I", f, 1)[0] == 3]  # MessageData: sub id, log time
        tf_times = sorted(set(tf_times))
        assert tf_times[-1] >= 40_000_000_000, "too little of the mission came live to judge its poses"
        gaps = [b - a for a, b in zip(tf_times, tf_times[1:], strict=False)]
        assert max(gaps) <= 200_000_000, f"poses came live with a gap of {max(gaps) / 1e9} s (under 5 Hz)"
    mission.join(timeout=60)
    assert held == [HELD_EPOCH] and not mission.is_alive()  # it waited there, then went on to its end
    oracle = json.loads((Path(__file__).parents[2] / "bench" / "oracle_heads.json").read_text())
    assert out["result"].head_hash == oracle["runs"]["factory:42:ours"]["head_hash"]  # the stream changes no byte
