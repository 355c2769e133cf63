"""A mission's key directory: one identity per participant, and the bus configs that use them.

Layout (as `ledger.trust.KeyDir` documents it): a site CA; a certificate (common name = participant id,
subjectAltNames = every host, since any participant may listen) and private key for the router, the governor,
each robot of the scenario and each declared source; the governor's Ed25519 ledger-signing key and its public
key; one Zenoh config per participant, `<id>.json5` (mutual TLS with absolute paths, the default endpoints,
and for the router and the governor the access-control rules of `peers.bus.acl`); and manifest.json. Private
keys and configs are 0600, the directory 0700.

Default endpoints: the router listens on `tls/<first host>:<port>`; every other participant connects there in
client mode (the governor's config also carries the access-control rules, so it enforces them itself when it
listens instead: `forestboard governor --keys DIR --listen EP`). Without a method, the rules cover every
method of that scenario and seed (mission chunk `<scenario>-<seed>-$*`; Zenoh's access control takes sub-chunk
wildcards — measured) and a peer finds its mission by querying `fb/<scenario>-<seed>-$*/ledger/range`.

An existing non-empty directory is refused unless `force`, which replaces the files written here (and only
those). Everything a `--keys DIR` participant reads from the directory goes through here too, each failure one
line (UserError). The Zenoh session is opened only by `keyed_bus_or_error`, which imports it when called, so
making keys never loads the bus."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from forestboard.app.mission import method_or_error, scenario_or_error
from forestboard.errors import UserError
from governor import keyspace
from ledger.trust import CertificateAuthority, KeyDir, SealVerifier, Signer, TrustError
from peers.bus.acl import DEFAULT_HOSTS, access_control, mission_expr, participant_config
from peers.errors import PeerError

MANIFEST_VERSION = 1
_OURS = ("*.pem", "*.key", "*.json5", "governor-signing.key", "governor-signing.pub", "manifest.json")


def participants(scenario: str, seed: int, sources: list[str]) -> dict[str, str]:
    """{participant id: role} of a mission: router, governor, each robot, each declared source."""
    if seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {seed}")
    scn = scenario_or_error(scenario, seed)
    out = {"router": "router", "governor": "governor"}
    for r in sorted(x.id for x in scn.robots):
        out[r] = "robot"
    for s in sources:
        if not keyspace.valid_id(s):
            raise UserError(f"--sources: {s!r} is not a valid id (1-64 letters, digits, '_' or '-')")
        if s in out:
            raise UserError(f"--sources: {s!r} is already a participant ({out[s]})")
        out[s] = "source"
    return out


def mission_manifest(scenario: str, seed: int, method: str | None, sources: Sequence[str],
                     hosts: Sequence[str] | None, port: int) -> dict[str, Any]:
    """The manifest of a mission's key directory, every part checked (UserError): the method when named, the
    participants, the router's port; hosts default to localhost and 127.0.0.1."""
    if method is not None:
        method_or_error(method)
    parts = participants(scenario, seed, list(sources))
    reached = tuple(hosts) if hosts else DEFAULT_HOSTS
    if not 0 < port < 65536:
        raise UserError(f"--port must be 1-65535, not {port}")
    return {
        "version": MANIFEST_VERSION, "scenario": scenario, "seed": seed, "method": method,
        "mission": mission_expr(scenario, seed, method), "participants": parts,
        "sources": list(sources), "hosts": list(reached), "endpoint": f"tls/{reached[0]}:{port}",
    }


def write_keys(directory: Path, manifest: dict[str, Any], *, force: bool = False) -> None:
    """Write a whole key directory for `manifest`; UserError if the directory is in use and not `force`."""
    _prepare(directory, force)
    kd = KeyDir(directory)
    parts: dict[str, str] = manifest["participants"]
    hosts = tuple(manifest["hosts"])
    acl = access_control(manifest["mission"], parts)
    try:
        ca = CertificateAuthority.generate()
        ca.save(kd.file("ca.pem"), kd.file("ca.key"))
        for pid, role in parts.items():
            cert, key = ca.issue(pid, hosts)
            _write(kd.cert(pid), cert, 0o644)
            _write(kd.key(pid), key, 0o600)
            conf = participant_config(
                pid, ca=kd.file("ca.pem"), cert=kd.cert(pid), key=kd.key(pid),
                mode="router" if role == "router" else "client",
                listen=[manifest["endpoint"]] if role == "router" else [],
                connect=[] if role == "router" else [manifest["endpoint"]],
                acl=acl if role in ("router", "governor") else None)
            _write(kd.config(pid), (json.dumps(conf, indent=2) + "\n").encode(), 0o600)
        signer = Signer.generate()
        signer.save(kd.file(KeyDir.SIGNING_KEY))
        signer.verifier().save(kd.file(KeyDir.SIGNING_PUB))
    except TrustError as err:
        raise UserError(str(err)) from None
    _write(kd.file(KeyDir.MANIFEST), (json.dumps(manifest, indent=2) + "\n").encode(), 0o644)


def _prepare(directory: Path, force: bool) -> None:
    """Make `directory` ready for a new key set: created 0700, or emptied of our files with `force`."""
    if directory.exists() and not directory.is_dir():
        raise UserError(f"{directory}: exists and is not a directory")
    if directory.is_dir() and any(directory.iterdir()):
        if not force:
            raise UserError(f"{directory}: exists and is not empty; keys are never overwritten (use --force)")
        for pattern in _OURS:
            for p in directory.glob(pattern):
                if p.is_file():
                    p.unlink()
    try:
        directory.mkdir(parents=True, exist_ok=True, mode=0o700)
    except OSError as err:
        raise UserError(f"{directory}: cannot create ({err.strerror})") from None


def _write(path: Path, data: bytes, mode: int) -> None:
    """Create `path` with `mode` from the start (never readable by others, not even briefly)."""
    try:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode)
    except OSError as err:
        raise UserError(f"{path}: cannot write ({err.strerror})") from None
    with os.fdopen(fd, "wb") as f:
        f.write(data)


def read_manifest(directory: str | Path) -> dict[str, Any]:
    """The manifest of a key directory; UserError in one line when missing or not ours."""
    path = KeyDir(directory).file(KeyDir.MANIFEST)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{directory}: not a key directory ({path.name} is missing; make one with "
                        f"`forestboard keys`)") from None
    except (OSError, ValueError) as err:
        raise UserError(f"{path}: unreadable manifest ({err})") from None
    if not isinstance(data, dict) or not isinstance(data.get("participants"), dict) or "mission" not in data:
        raise UserError(f"{path}: not a forestboard key manifest")
    return data


def keyed_bus_or_error(directory: str, pid: str, *, mode: str | None = None, connect: list[str] | None = None,
                       listen: list[str] | None = None, lease_ms: int | None = None, wait: float = 0.0) -> Any:
    """Participant `pid`'s bus from key directory `directory`; every failure as one line (UserError)."""
    from peers.bus.zenoh import keyed_bus  # Zenoh, loaded only to open a session

    try:
        return keyed_bus(directory, pid, mode=mode, connect=connect, listen=listen,  # type: ignore[arg-type]
                         lease_ms=lease_ms, wait=wait)
    except (TrustError, PeerError) as err:
        raise UserError(str(err)) from None


def check_mission(manifest: dict[str, Any], scenario: str, seed: int, method: str) -> None:
    """UserError unless the key directory was made for this mission (its rules would deny everything else)."""
    want = (manifest.get("scenario"), manifest.get("seed"))
    if want != (scenario, seed) or manifest.get("method") not in (None, method):
        made = f"{want[0]}/seed {want[1]}" + (f"/{manifest['method']}" if manifest.get("method") else "")
        raise UserError(f"the key directory was made for {made}, not {scenario}/seed {seed}/{method}")


def mission_or_discovery(manifest: dict[str, Any]) -> tuple[str | None, str]:
    """(the mission id if the manifest names one, the range key expression a peer may query to discover
    it)."""
    m = str(manifest["mission"])
    return (None if "$" in m or "*" in m else m), f"fb/{m}/ledger/range"


def signer_or_error(directory: str) -> Signer:
    """The governor's ledger-signing key from `directory` (UserError when it cannot be read)."""
    try:
        return KeyDir(directory).signer()
    except TrustError as err:
        raise UserError(str(err)) from None


def verifier_or_error(directory: str) -> SealVerifier:
    """The governor's public signing key from `directory` (UserError when it cannot be read)."""
    try:
        return KeyDir(directory).verifier()
    except TrustError as err:
        raise UserError(str(err)) from None
