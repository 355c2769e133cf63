"""How a participant process gets onto a mission's bus (`peer`, `agent`, `governor`, `router`): the endpoint
it is given, checked before any session opens; a robot's or a source's way in (mutual TLS from a key
directory, or plain TCP); and the file a participant leaves its proposal time in when the mission ends
(wall-clock never enters the ledger, so `run` collects it this way).

Liveliness lease of a robot peer's session: a killed peer's token vanishes at once (its socket closes); a
frozen one after ~0.95 x lease. 5 s keeps a peer starved by a loaded machine from looking dead."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from forestboard.app.keydir import keyed_bus_or_error, mission_or_discovery, read_manifest, verifier_or_error
from forestboard.errors import UserError
from ledger.trust import SealVerifier
from peers.bus.zenoh import ZenohBus, zenoh_config
from peers.errors import BusUnavailable, ConfigError

PEER_LEASE_MS = 5000
DEFAULT_EP = "tcp/127.0.0.1:7447"
CONNECT_WAIT_S = 30.0  # how long a peer (or a --connect governor) keeps trying to reach its endpoint

_ENDPOINT = re.compile(r"(tcp|tls)/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9][A-Za-z0-9.-]*):([0-9]{1,5})")


def check_endpoint(endpoint: str | None, flag: str) -> None:
    """A Zenoh endpoint given on the command line is `tcp/HOST:PORT` or `tls/HOST:PORT`, port 1-65535
    (UserError otherwise, before any session is opened)."""
    if endpoint is None:
        return
    m = _ENDPOINT.fullmatch(endpoint)
    if m is None or not 1 <= int(m.group(3)) <= 65535:
        raise UserError(f"{flag} {endpoint!r}: not an endpoint; expected tcp/HOST:PORT or tls/HOST:PORT "
                        f"(port 1-65535), e.g. tcp/127.0.0.1:7447")


def join_bus(pid: str, *, keys: str | None, connect: str | None, client: bool, timeout: float | None,
             mission: str | None) -> tuple[Any, str | None, str, SealVerifier | None]:
    """A robot's or a source's way onto the bus: (bus, mission id or None, the range key to discover it on,
    the governor's seal verifier or None). With a key directory: mutual TLS as `pid`, client mode, the mission
    from the manifest, seals checked. Without: plain TCP. Every failure is one line (UserError)."""
    check_endpoint(connect, "--connect")
    if timeout is not None and timeout <= 0:
        raise UserError(f"--timeout must be positive, not {timeout:g}")
    wait = CONNECT_WAIT_S if timeout is None else min(timeout, CONNECT_WAIT_S)
    if keys:  # the governor or router may not be listening yet: keep trying for a while
        named, expr = mission_or_discovery(read_manifest(keys))
        verifier = verifier_or_error(keys)
        bus = keyed_bus_or_error(keys, pid, mode="client", lease_ms=PEER_LEASE_MS, wait=wait,
                                 connect=[connect] if connect else None)
        return bus, mission or named, expr, verifier
    try:
        conf = zenoh_config(mode="client" if client else "peer", connect=[connect or DEFAULT_EP],
                            lease_ms=PEER_LEASE_MS)
        return ZenohBus(conf, wait=wait), mission, "fb/*/ledger/range", None
    except (BusUnavailable, ConfigError) as err:
        raise UserError(str(err)) from None


def timing_path(text: str | None, flag: str = "--timing-out") -> Path | None:
    """The FILE of `flag` (--timing-out, --head-out), its folder checked (UserError) before the participant joins."""
    if not text:
        return None
    path = Path(text)
    if not path.parent.is_dir():
        raise UserError(f"{flag} {path}: no such folder {path.parent}")
    return path


def write_timing(path: Path | None, participant: str, seconds: float) -> None:
    """Write the participant's proposal time to `path` whole (a reader never sees half a file)."""
    write_json(path, {"participant": participant, "proposal_time_s": seconds})


def write_json(path: Path | None, data: dict[str, Any]) -> None:
    """Write `data` as JSON to `path` whole (a reader never sees half a file); nothing when `path` is None."""
    if path is None:
        return
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data))
    tmp.replace(path)
