"""`forestboard play`: a recorded mission republished in simulated time, like `ros2 bag play`.

The ledger is read through the verifying scan (onto Zenoh a damaged file plays its intact prefix, with one
warning line; for Foxglove it is read as `view` reads it, forestboard.app.ledgerio.load_view).
Each event is sent when its simulated time comes: event time `t` (its log time) goes out `(t - start) / rate`
wall seconds after playing began, so `--rate 10` plays ten times faster and `--start T` begins at simulated
second T (earlier events are not sent, as `ros2 bag play --start-offset`). Playing waits for a link to the
endpoint, then `--delay` seconds (default 1, as `ros2 bag play --delay`) for subscribers' declarations to arrive.

Onto Zenoh (`--connect EP`): one message per event on `fb/<m>/play/<kind>` (governor.keyspace), its payload the
JSON record `forestboard log --json` prints (seq, times, epoch, kind, hash, the event whole). Those keys are
read-only for the mission: nothing of a mission subscribes to them, so a recording played beside a live mission
of the same id cannot reach it. The link is plain TCP (`--insecure`, said on stderr): a key bundle's access
rules grant no participant the play keys.

To the Foxglove app (`--foxglove PORT`): the view's stream (forestboard.view.foxglove, the same as `view`)
served on ws://127.0.0.1:PORT; playback starts at `--start` and `--rate` when the first client subscribes, the
app's time bar still controls it, and the command ends when playback reaches the end."""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from forestboard.app.joining import CONNECT_WAIT_S, check_endpoint
from forestboard.app.ledgerio import damage_line, load_view, open_for_reading
from forestboard.app.waiting import saying
from forestboard.errors import UserError
from governor import keyspace
from governor.events import MissionDeclared
from ledger import Envelope
from replay.eventlog import EventLog, LogFilter, record


def check_rate(rate: float, start_s: float) -> None:
    """UserError (exit 2) for a rate that is not a positive number or a negative start."""
    if not rate > 0 or rate == float("inf"):
        raise UserError(f"--rate must be a positive number, not {rate:g}")
    if not start_s >= 0:
        raise UserError(f"--start must be a non-negative number of seconds, not {start_s:g}")


def _envelopes(path: str) -> list[Envelope]:
    store, rec = open_for_reading(path)
    with store:
        envs = list(store.read())
    if not envs:
        raise UserError(f"{path}: the ledger holds no event")
    if rec.first_bad_seq is not None:
        print(f"warning: {damage_line(path, rec)}; playing the intact prefix", file=sys.stderr)
    return envs


def _connected(bus: Any, connect: str, delay_s: float, stop: threading.Event) -> None:
    """Wait (saying so every 5 s, at most CONNECT_WAIT_S) until the session has a link through `connect`, then
    `delay_s` more so the subscribers' declarations reach it (a message sent before them is not delivered, as
    in any publish/subscribe system)."""
    up = threading.Event()
    watch = bus.watch_connected(lambda on: up.set() if on else up.clear())
    try:
        deadline = time.monotonic() + CONNECT_WAIT_S
        with saying(lambda s: f"forestboard play: waiting for a link to {connect}: {s:.0f} s of "
                              f"{CONNECT_WAIT_S:.0f} s"):
            while not up.wait(0.1):
                if stop.is_set():
                    return
                if time.monotonic() > deadline:
                    raise UserError(f"--connect {connect}: nothing answered there within {CONNECT_WAIT_S:.0f} s "
                                    f"(a router, a governor or any Zenoh peer listening)")
    finally:
        watch.close()
    stop.wait(delay_s)


def play_zenoh(path: str, connect: str, rate: float, start_s: float, delay_s: float = 1.0,
               say: Callable[[str], None] = lambda s: print(s, file=sys.stderr, flush=True),
               stop: threading.Event | None = None) -> int:
    """Publish the ledger's events on fb/<m>/play/<kind> at `rate` from `start_s`; the number sent."""
    from peers.bus.zenoh import ZenohBus, zenoh_config
    from peers.errors import BusUnavailable, ConfigError

    check_endpoint(connect, "--connect")
    check_rate(rate, start_s)
    entries = list(EventLog(LogFilter()).entries(_envelopes(path)))
    first = entries[0].event
    if not isinstance(first, MissionDeclared):
        raise UserError(f"{path}: the ledger does not start with a mission declaration")
    mission = first.mission
    try:
        bus = ZenohBus(zenoh_config(mode="peer", connect=[connect]), wait=CONNECT_WAIT_S)
    except (BusUnavailable, ConfigError) as err:
        raise UserError(str(err)) from None
    stop = stop or threading.Event()
    try:
        _connected(bus, connect, delay_s, stop)
    except BaseException:
        bus.close()
        raise
    start_ns = int(start_s * 1e9)
    todo = [e for e in entries if e.log_time >= start_ns]
    say(f"forestboard play: {len(todo)} events of {mission} from {start_s:g} s at rate {rate:g} onto "
        f"{keyspace.play_expr(mission)} via {connect}")
    sent, t0 = 0, time.monotonic()
    try:
        for e in todo:
            due = t0 + (e.log_time - start_ns) / 1e9 / rate
            if stop.wait(max(0.0, due - time.monotonic())):
                break
            bus.publish(keyspace.play_key(mission, e.kind), json.dumps(record(e)).encode())
            sent += 1
    finally:
        bus.close()
    say(f"forestboard play: sent {sent} events in {time.monotonic() - t0:.1f} s")
    return sent


def play_foxglove(path: str, port: int, rate: float, start_s: float,
                  ready: Callable[[int], None] | None = None, stop: threading.Event | None = None) -> None:
    """Serve the ledger's view to the Foxglove app, playing from `start_s` at `rate` once a client subscribes,
    until playback ends (or `stop`)."""
    check_rate(rate, start_s)
    view = load_view(path)
    from forestboard.view import foxglove as foxglove_out

    try:
        foxglove_out.serve(view, port, ready=ready, stop=stop, play=(rate, int(start_s * 1e9)))
    except RuntimeError as err:
        raise UserError(f"cannot serve on 127.0.0.1:{port}: {err}") from None
