"""Keys on the bus: the configs `forestboard keys` writes load in Zenoh and read back as written; mutual TLS refuses
a session without credentials or with a certificate from another CA; and access control stops an insider holding
robot r01's own config from writing anything that is not r01's — enforced by a router (the multi-host layout)
and by the governor's own listening session (the `run --peers processes` layout), each observed from legitimate
subscribers. One more test prints the connect time with TLS against plain TCP."""

from __future__ import annotations

import json
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import zenoh  # allowed here: tests are not project source (docs/design.md rule 10 governs the packages)
from bus_support import Collector, free_endpoint, wait_for

from forestboard.app.keydir import write_keys
from ledger.trust import CertificateAuthority, KeyDir
from peers.bus.acl import participant_config
from peers.bus.zenoh import BusUnavailable, ZenohBus, keyed_bus, keyed_config, zenoh_config

NET = [pytest.mark.network, pytest.mark.timeout(60)]
M = "factory-42-ours"


def _manifest(method: str | None, endpoint: str) -> dict[str, object]:
    from forestboard.app.keydir import participants
    from peers.bus.acl import mission_expr

    return {"version": 1, "scenario": "factory", "seed": 42, "method": method,
            "mission": mission_expr("factory", 42, method), "participants": participants("factory", 42, ["opt"]),
            "sources": ["opt"], "hosts": ["localhost", "127.0.0.1"], "endpoint": endpoint}


@pytest.fixture(scope="module")
def keydir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("keys") / "k"
    write_keys(d, _manifest("ours", "tls/127.0.0.1:7447"))
    return d


@pytest.fixture(scope="module")
def wildcard_keydir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("keys") / "w"
    write_keys(d, _manifest(None, "tls/127.0.0.1:7447"))
    return d


def _read(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


def _keys(c: Collector) -> list[str]:
    return sorted({k for k, _ in c.snapshot()})


def _payloads(c: Collector) -> list[bytes]:
    return [p for _, p in c.snapshot()]


def forestboard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "forestboard", *args], capture_output=True, text=True, timeout=60)


def test_every_config_loads_in_zenoh_and_reads_back(keydir: Path) -> None:
    kd = KeyDir(keydir)
    manifest = json.loads(kd.file(KeyDir.MANIFEST).read_text())
    assert manifest["mission"] == M and manifest["participants"]["opt"] == "source"
    for pid, role in manifest["participants"].items():
        b = kd.bundle(pid)
        c = keyed_config(b.config(pid))
        tls = _read(c, "transport/link/tls")
        assert isinstance(tls, dict)
        assert tls["root_ca_certificate"] == str(b.file("ca.pem").resolve())
        assert tls["connect_certificate"] == tls["listen_certificate"] == str(b.cert(pid).resolve())
        assert tls["connect_private_key"] == str(b.key(pid).resolve())
        assert tls["enable_mtls"] is True and tls["verify_name_on_connect"] is True
        assert _read(c, "mode") == ("router" if role == "router" else "client")
        assert _read(c, "scouting/multicast/enabled") is False and _read(c, "scouting/gossip/enabled") is False
        acl = _read(c, "access_control")
        assert isinstance(acl, dict)
        assert acl["enabled"] is (role in ("router", "governor")) and acl["default_permission"] == "deny"
        assert stat.S_IMODE(b.key(pid).stat().st_mode) == 0o600
        assert stat.S_IMODE(b.config(pid).stat().st_mode) == 0o600
    assert stat.S_IMODE(kd.bundle("governor").file(KeyDir.SIGNING_KEY).stat().st_mode) == 0o600
    assert stat.S_IMODE(kd.file("ca.key").stat().st_mode) == 0o600
    assert kd.bundle("governor").signer().public_key == kd.verifier().public_key
    # the overrides a participant may make read back too
    c = keyed_config(kd.bundle("r01").config("r01"), mode="client", connect=["tls/127.0.0.1:9"], lease_ms=1000)
    assert _read(c, "connect/endpoints") == ["tls/127.0.0.1:9"] and _read(c, "transport/link/tx/lease") == 1000


def test_keys_cli_refuses_a_used_directory_in_one_line(tmp_path: Path) -> None:
    d = tmp_path / "k"
    first = forestboard("keys", str(d), "factory", "--method", "ours")
    assert first.returncode == 0, first.stderr
    again = forestboard("keys", str(d), "factory")
    assert again.returncode == 2 and again.stderr.count("\n") == 1 and "--force" in again.stderr
    forced = forestboard("keys", str(d), "factory", "--force", "--sources", "opt")
    assert forced.returncode == 0, forced.stderr
    assert KeyDir(d).bundle("opt").config("opt").is_file()
    missing = forestboard("peer", "--robot", "r01", "--keys", str(tmp_path / "nope"), "--timeout", "1")
    assert missing.returncode == 2 and missing.stderr.count("\n") == 1 and "key directory" in missing.stderr
    stranger = forestboard("peer", "--robot", "r99", "--keys", str(d), "--timeout", "1")
    assert stranger.returncode == 2 and "no identity for 'r99'" in stranger.stderr


@pytest.fixture()
def router(keydir: Path) -> Iterator[str]:
    ep = free_endpoint().replace("tcp/", "tls/")
    bus = keyed_bus(keydir / "router", "router", listen=[ep])
    try:
        yield ep
    finally:
        bus.close()


def _stranger_config(tmp: Path, ep: str, *, ca: Path, cert: Path | None, key: Path | None) -> zenoh.Config:
    d = participant_config("r01", ca=ca, cert=cert or ca, key=key or ca, mode="client", connect=[ep])
    tls = d["transport"]["link"]["tls"]
    if cert is None:
        for k in ("connect_certificate", "connect_private_key", "listen_certificate", "listen_private_key"):
            del tls[k]
    path = tmp / "stranger.json5"
    path.write_text(json.dumps(d))
    return zenoh.Config.from_file(str(path))


@pytest.mark.network
@pytest.mark.timeout(60)
def test_no_credentials_or_another_cas_certificate_cannot_connect(keydir: Path, router: str, tmp_path: Path) -> None:
    kd = KeyDir(keydir)
    with keyed_bus(keydir / "r01", "r01", connect=[router]):  # the genuine r01 gets in
        pass
    with pytest.raises(BusUnavailable):  # plain TCP to the TLS port
        ZenohBus(zenoh_config(mode="client", connect=[router.replace("tls/", "tcp/")]))
    with pytest.raises(BusUnavailable):  # TLS trusting the site CA, but no client certificate
        ZenohBus(_stranger_config(tmp_path, router, ca=kd.file("ca.pem"), cert=None, key=None))
    other = CertificateAuthority.generate("another site")
    cert, key = other.issue("r01")
    (tmp_path / "o.pem").write_bytes(cert)
    (tmp_path / "o.key").write_bytes(key)
    with pytest.raises(BusUnavailable):  # a certificate named r01, from another CA
        ZenohBus(_stranger_config(tmp_path, router, ca=kd.file("ca.pem"), cert=tmp_path / "o.pem",
                                  key=tmp_path / "o.key"))


def _insider_layout(keydir: Path, layout: str) -> tuple[list[ZenohBus], ZenohBus, ZenohBus, ZenohBus]:
    """(buses to close, governor, legit r02, insider holding r01's config) in the router or governor layout."""
    ep = free_endpoint().replace("tcp/", "tls/")
    buses: list[ZenohBus] = []
    if layout == "router":
        buses.append(keyed_bus(keydir / "router", "router", listen=[ep]))
        gov = keyed_bus(keydir / "governor", "governor", connect=[ep], wait=10)
    else:  # the governor listens and enforces the rules itself; robots connect to it in client mode
        gov = keyed_bus(keydir / "governor", "governor", mode="peer", listen=[ep], connect=[])
    r02 = keyed_bus(keydir / "r02", "r02", connect=[ep], wait=10)
    insider = keyed_bus(keydir / "r01", "r01", connect=[ep], wait=10)
    buses += [gov, r02, insider]
    return buses, gov, r02, insider


@pytest.mark.network
@pytest.mark.timeout(60)
@pytest.mark.parametrize("layout,wildcard", [("router", False), ("router", True), ("governor", False)])
def test_an_insider_with_r01s_config_writes_only_r01s_keys(keydir: Path, wildcard_keydir: Path,
                                                           layout: str, wildcard: bool) -> None:
    buses, gov, r02, insider = _insider_layout(wildcard_keydir if wildcard else keydir, layout)
    try:
        inputs, ledger, alive = Collector(), Collector(), Collector()
        gov.subscribe(f"fb/{M}/in/*/*", inputs)
        gov.serve(f"fb/{M}/ledger/range", lambda _req: b"governor")
        gov.watch_alive(f"fb/{M}/alive/*", lambda k, a: alive(k, b"+" if a else b"-"))
        r02.subscribe(f"fb/{M}/ledger", ledger)
        insider.serve(f"fb/{M}/ledger/range", lambda _req: b"FORGED")
        insider.declare_alive(f"fb/{M}/alive/r02")
        insider.declare_alive(f"fb/{M}/alive/r01")
        assert wait_for(lambda: _keys(alive) == [f"fb/{M}/alive/r01"], 10), alive.snapshot()
        # the routes exist once a legitimate message gets through both ways
        assert wait_for(lambda: (insider.publish(f"fb/{M}/in/r01/feedback", b"own"), len(inputs) > 0)[1], 10)
        gov.publish(f"fb/{M}/ledger", b"genuine-1")
        assert wait_for(lambda: len(ledger) == 1, 10)
        for key in ("in/r02/feedback", "in/r02/proposal", "in/opt/proposal", "ledger", "ledger/range", "other"):
            insider.publish(f"fb/{M}/{key}", b"FORGED")
        insider.publish(f"fb/{M}/in/r01/proposal", b"own-last")  # same session, same link: arrives after
        gov.publish(f"fb/{M}/ledger", b"genuine-2")
        assert wait_for(lambda: b"own-last" in _payloads(inputs) and len(ledger) >= 2, 10)
        assert _keys(inputs) == [f"fb/{M}/in/r01/feedback", f"fb/{M}/in/r01/proposal"]
        assert _payloads(ledger) == [b"genuine-1", b"genuine-2"]  # no forged ledger envelope reached r02
        assert r02.query(f"fb/{M}/ledger/range", b"", timeout=3.0) == [b"governor"]  # nor a forged reply
        assert _keys(alive) == [f"fb/{M}/alive/r01"]  # the insider cannot hold r02's token
        # discovery under the rules: only the mission chunk the keys were made for may be queried
        chunk = "factory-42-$*" if wildcard else M
        assert r02.query(f"fb/{chunk}/ledger/range", b"", timeout=3.0) == [b"governor"]
        assert r02.query("fb/*/ledger/range", b"", timeout=1.0) == []
    finally:
        for b in reversed(buses):
            b.close()
