"""A mission's key directory: one relocatable bundle per participant, and the issuer's files above them.

Layout (as `ledger.trust.KeyDir` documents it): at the top of DIR, the site CA (`ca.pem`, `ca.key`), the
governor's public signing key and the manifest — what the issuer keeps, and what `replay --keys DIR` needs. Each
participant (the router, the governor, each robot of the scenario, each declared source) gets a bundle
`DIR/<id>/` holding only what it needs: its certificate and private key, `ca.pem`, the governor's public key,
its Zenoh config `<id>.json5` and the manifest; the governor's bundle alone also holds the signing key, and
`ca.key` is never copied into a bundle. A bundle is what `--keys` names and what is copied to a participant's
host: the config names its files relative to the bundle (`peers.bus.zenoh.keyed_config` resolves them on
load), so it works wherever it lands. Only listeners' certificates (the router's and the governor's) carry the
hosts as subjectAltNames; robots' and sources' are client-only, so none of them can answer as the router.
Private keys and configs are 0600, every folder 0700, whatever existed before.

Default endpoints: the router listens on `tls/<first host>:<port>`; every other participant connects there in
client mode (the governor's config also carries the access-control rules, so it enforces them itself when it
listens instead: `forestboard governor --keys DIR/governor --listen EP`). Without a method, the rules cover
every method of that scenario and seed (mission chunk `<scenario>-<seed>-$*`; Zenoh's access control takes
sub-chunk wildcards — measured) and a peer finds its mission by querying `fb/<scenario>-<seed>-$*/ledger/range`.

An existing non-empty directory is refused unless `force`, which replaces the files and bundles written here
(and only those). A run removes every private key it made when it ends (`remove_private_keys`). Everything a
`--keys` participant reads from its bundle goes through here too, each failure one line (UserError). The Zenoh
session is opened only by `keyed_bus_or_error`, which imports it when called, so making keys never loads the
bus."""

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
LISTENERS = ("router", "governor")  # the participants that may listen: their certificates name the hosts
_OURS = ("*.pem", "*.key", "*.json5", "governor-signing.key", "governor-signing.pub", "manifest.json")


def participants(scenario: str, seed: int, sources: list[str], fleets: dict[str, list[str]] | None = None,
                 robots: int | None = None) -> dict[str, str]:
    """{participant id: role} of a mission: router, governor, each robot not in a fleet, each fleet (its robots
    hold no identity of their own: the fleet's certificate writes for them), each declared source; the robots
    are those of a sized scenario at `robots`."""
    if seed < 0:
        raise UserError(f"--seed must be a non-negative integer, not {seed}")
    scn = scenario_or_error(scenario, seed, robots=robots)
    team = sorted(x.id for x in scn.robots)
    in_fleet = _check_fleets(fleets or {}, team)
    out = {"router": "router", "governor": "governor"}
    for r in team:
        if r not in in_fleet:
            out[r] = "robot"
    for f in sorted(fleets or {}):
        if f in out or f in team:
            raise UserError(f"--fleet: {f!r} is already a participant of the mission")
        out[f] = "fleet"
    for s in sources:
        if not keyspace.valid_id(s):
            raise UserError(f"--sources: {s!r} is not a valid id (1-64 letters, digits, '_' or '-')")
        if s in out or s in team:
            raise UserError(f"--sources: {s!r} is already a participant ({out.get(s, 'robot')})")
        out[s] = "source"
    return out


def _check_fleets(fleets: dict[str, list[str]], robots: list[str]) -> dict[str, str]:
    """{robot: its fleet} (UserError for a fleet naming a robot the mission does not have, or one already in
    another fleet)."""
    owner: dict[str, str] = {}
    for f, members in sorted(fleets.items()):
        for r in members:
            if r not in robots:
                raise UserError(f"--fleet {f}: robot {r!r} is not part of the scenario (robots {robots[0]}..."
                                f"{robots[-1]})")
            if r in owner:
                raise UserError(f"--fleet {f}: robot {r!r} is already in fleet {owner[r]}")
            owner[r] = f
    return owner


def mission_manifest(scenario: str, seed: int, method: str | None, sources: Sequence[str],
                     hosts: Sequence[str] | None, port: int,
                     fleets: dict[str, list[str]] | None = None, robots: int | None = None) -> dict[str, Any]:
    """The manifest of a mission's key directory, every part checked (UserError): the method when named, the
    participants, the fleets and their robots, the router's port; hosts default to localhost and 127.0.0.1."""
    if method is not None:
        method_or_error(method)
    parts = participants(scenario, seed, list(sources), fleets, robots)
    reached = tuple(hosts) if hosts else DEFAULT_HOSTS
    if not 0 < port < 65536:
        raise UserError(f"--port must be 1-65535, not {port}")
    return {
        "version": MANIFEST_VERSION, "scenario": scenario, "seed": seed, "method": method,
        "mission": mission_expr(scenario, seed, method), "participants": parts,
        "fleets": {f: sorted(r) for f, r in sorted((fleets or {}).items())},
        "sources": list(sources), "hosts": list(reached), "endpoint": f"tls/{reached[0]}:{port}",
    }


def write_keys(directory: Path, manifest: dict[str, Any], *, force: bool = False) -> None:
    """Write a whole key directory for `manifest`; UserError if the directory is in use and not `force`."""
    _prepare(directory, force)
    top = KeyDir(directory)
    acl = access_control(manifest["mission"], manifest["participants"], manifest.get("fleets"))
    text = (json.dumps(manifest, indent=2) + "\n").encode()
    try:
        ca = CertificateAuthority.generate()
        ca.save(top.file("ca.pem"), top.file("ca.key"))
        signer = Signer.generate()
        signer.verifier().save(top.file(KeyDir.SIGNING_PUB))
        for pid, role in manifest["participants"].items():
            bundle = top.bundle(pid)
            _mkdir(bundle.path)
            _write_bundle(bundle, pid, role, ca, manifest, acl if role in LISTENERS else None)
            if role == "governor":
                signer.save(bundle.file(KeyDir.SIGNING_KEY))
            for name in ("ca.pem", KeyDir.SIGNING_PUB):
                _write(bundle.file(name), top.file(name).read_bytes(), 0o644)
            _write(bundle.file(KeyDir.MANIFEST), text, 0o644)
    except TrustError as err:
        raise UserError(str(err)) from None
    _write(top.file(KeyDir.MANIFEST), text, 0o644)  # last: a complete directory is one with a manifest


def _write_bundle(bundle: KeyDir, pid: str, role: str, ca: CertificateAuthority, manifest: dict[str, Any],
                  acl: dict[str, Any] | None) -> None:
    """A participant's certificate (naming the hosts only for a listener), private key and Zenoh config, the
    config naming its files relative to the bundle."""
    cert, key = ca.issue(pid, tuple(manifest["hosts"]) if role in LISTENERS else ())
    _write(bundle.cert(pid), cert, 0o644)
    _write(bundle.key(pid), key, 0o600)
    router = role == "router"
    conf = participant_config(
        pid, ca="ca.pem", cert=bundle.cert(pid).name, key=bundle.key(pid).name,
        mode="router" if router else "client", listen=[manifest["endpoint"]] if router else [],
        connect=[] if router else [manifest["endpoint"]], acl=acl)
    _write(bundle.config(pid), (json.dumps(conf, indent=2) + "\n").encode(), 0o600)


def remove_private_keys(directory: Path) -> None:
    """Remove every bundle and the CA's private key from a key directory, keeping `ca.pem`, the governor's
    public key and the manifest (enough for `replay --keys`)."""
    _remove_ours(directory, top=False)
    (directory / "ca.key").unlink(missing_ok=True)


def _prepare(directory: Path, force: bool) -> None:
    """Make `directory` ready for a new key set: created (or made) 0700, emptied of our files with `force`."""
    if directory.exists() and not directory.is_dir():
        raise UserError(f"{directory}: exists and is not a directory")
    if directory.is_dir() and any(directory.iterdir()):
        if not force:
            raise UserError(f"{directory}: exists and is not empty; keys are never overwritten (use --force)")
        _remove_ours(directory, top=True)
    _mkdir(directory)


def _remove_ours(directory: Path, *, top: bool) -> None:
    """Unlink the files written here in each bundle (a subfolder holding a manifest), which then goes when
    empty, and with `top` at the top of `directory` too."""
    bundles = [d for d in directory.iterdir() if d.is_dir() and (d / KeyDir.MANIFEST).is_file()]
    for folder in [*bundles, directory] if top else bundles:
        for pattern in _OURS:
            for p in folder.glob(pattern):
                if p.is_file():
                    p.unlink()
    for b in bundles:
        if not any(b.iterdir()):
            b.rmdir()


def _mkdir(directory: Path) -> None:
    """Create `directory` if need be and make it 0700 whatever it was (UserError in one line)."""
    try:
        directory.mkdir(parents=True, exist_ok=True, mode=0o700)
        directory.chmod(0o700)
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


def fleet_of_bundle(directory: str) -> tuple[str, list[str]] | None:
    """(fleet id, its robots) when the bundle `directory` holds a fleet's identity, else None (UserError when
    it is no key directory)."""
    manifest = read_manifest(directory)
    fleets = manifest.get("fleets") or {}
    if not isinstance(fleets, dict):
        raise UserError(f"{directory}: the manifest's fleets are not a mapping")
    here = KeyDir(directory)
    held = sorted(f for f in fleets if keyspace.valid_id(str(f)) and here.config(str(f)).is_file())
    return (held[0], [str(r) for r in fleets[held[0]]]) if held else None


def check_mission(manifest: dict[str, Any], scenario: str, seed: int, method: str, robots: int | None = None) -> None:
    """UserError unless the key directory was made for this mission (its rules would deny everything else): the
    scenario, seed and method, and for a sized scenario its robot count (robots with a bundle of their own and
    robots of fleets)."""
    want = (manifest.get("scenario"), manifest.get("seed"))
    if want != (scenario, seed) or manifest.get("method") not in (None, method):
        made = f"{want[0]}/seed {want[1]}" + (f"/{manifest['method']}" if manifest.get("method") else "")
        raise UserError(f"the key directory was made for {made}, not {scenario}/seed {seed}/{method}")
    if robots is not None:
        keyed = sum(1 for role in dict(manifest.get("participants") or {}).values() if role == "robot")
        keyed += sum(len(list(members)) for members in dict(manifest.get("fleets") or {}).values())
        if keyed != robots:
            raise UserError(f"the key directory was made for {keyed} robots, not {robots} (forestboard keys ... "
                            f"--robots {robots})")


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
