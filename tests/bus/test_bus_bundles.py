"""One bundle per participant: `forestboard keys DIR` gives each participant `DIR/<id>/` with only its own private
key (the governor's alone adds the signing key; `ca.key` stays at the top); every key file is 0600 and every
folder 0700 even over an existing 0755 folder; a bundle copied anywhere connects as is, and a missing file is one
line naming it before any connection is tried; and certificates name their role, so a client refuses a robot's
certificate in the router's place (control: the router's own is accepted)."""

from __future__ import annotations

import json
import shutil
import stat
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from bus_support import free_endpoint
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID

from ledger.trust import KeyDir
from peers.bus.zenoh import BusUnavailable, ZenohBus, keyed_bus, keyed_config

def forestboard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "forestboard", *args], capture_output=True, text=True, timeout=60)


@pytest.fixture(scope="module")
def keydir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("bundles") / "k"
    made = forestboard("keys", str(d), "factory", "--method", "ours", "--sources", "opt")
    assert made.returncode == 0, made.stderr
    return d


def _private_keys(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.rglob("*") if p.is_file() and b"PRIVATE KEY" in p.read_bytes())


def test_a_robots_bundle_holds_no_private_key_but_its_own(keydir: Path) -> None:
    manifest = json.loads((keydir / KeyDir.MANIFEST).read_text())
    for pid in manifest["participants"]:
        own = [f"{pid}.key"] + ([KeyDir.SIGNING_KEY] if pid == "governor" else [])
        assert _private_keys(keydir / pid) == sorted(own), pid
        assert sorted(p.name for p in (keydir / pid).iterdir()) == sorted(
            own + ["ca.pem", f"{pid}.pem", f"{pid}.json5", KeyDir.SIGNING_PUB, KeyDir.MANIFEST])
    assert sorted(p.name for p in keydir.iterdir() if p.is_file()) == [
        "ca.key", "ca.pem", KeyDir.SIGNING_PUB, KeyDir.MANIFEST]
    assert KeyDir(keydir / "governor").signer().public_key == KeyDir(keydir / "r01").verifier().public_key


def test_every_key_is_0600_and_every_folder_0700_even_over_an_existing_0755_folder(tmp_path: Path) -> None:
    d = tmp_path / "k"
    d.mkdir(mode=0o755)
    d.chmod(0o755)
    (d / "notes.txt").write_text("kept")
    made = forestboard("keys", str(d), "factory", "--force")
    assert made.returncode == 0, made.stderr
    (d / "r01").chmod(0o755)
    (d / "r01" / "r01.key").chmod(0o644)
    again = forestboard("keys", str(d), "factory", "--force")
    assert again.returncode == 0, again.stderr
    folders = [d, *(p for p in d.rglob("*") if p.is_dir())]
    assert len(folders) == 1 + 14
    assert {p: stat.S_IMODE(p.stat().st_mode) for p in folders} == dict.fromkeys(folders, 0o700)
    keys = [p for p in d.rglob("*") if p.suffix in (".key", ".json5")]
    assert len(keys) == 1 + 14 + 14 + 1  # ca.key, a key and a config each, the signing key
    assert {p: stat.S_IMODE(p.stat().st_mode) for p in keys} == dict.fromkeys(keys, 0o600)
    assert (d / "notes.txt").read_text() == "kept"


def test_certificates_name_their_role(keydir: Path) -> None:
    def cert(pid: str) -> x509.Certificate:
        return x509.load_pem_x509_certificate((keydir / pid / f"{pid}.pem").read_bytes())

    for pid in ("router", "governor"):
        names = cert(pid).extensions.get_extension_for_class(x509.SubjectAlternativeName).value
        assert names.get_values_for_type(x509.DNSName) == ["localhost"], pid
        usages = cert(pid).extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert set(usages) == {ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH}
    for pid in ("r01", "opt"):
        with pytest.raises(x509.ExtensionNotFound):
            cert(pid).extensions.get_extension_for_class(x509.SubjectAlternativeName)
        assert list(cert(pid).extensions.get_extension_for_class(x509.ExtendedKeyUsage).value) == [
            ExtendedKeyUsageOID.CLIENT_AUTH]
    config = keyed_config(keydir / "r01" / "r01.json5")  # the key Zenoh reads: it drops unknown ones silently
    assert json.loads(config.get_json("transport/link/tls/verify_name_on_connect")) is True


@pytest.fixture()
def router(keydir: Path) -> Iterator[str]:
    ep = free_endpoint().replace("tcp/", "tls/")
    bus = keyed_bus(keydir / "router", "router", listen=[ep])
    try:
        yield ep
    finally:
        bus.close()


@pytest.mark.network
@pytest.mark.timeout(60)
def test_a_bundle_copied_anywhere_connects_as_is(keydir: Path, router: str, tmp_path: Path) -> None:
    moved = tmp_path / "elsewhere" / "robothost"
    shutil.copytree(keydir / "r01", moved)
    config = keyed_config(moved / "r01.json5")
    assert json.loads(config.get_json("transport/link/tls/connect_certificate")) == str(moved / "r01.pem")
    with keyed_bus(moved, "r01", connect=[router], wait=10):
        pass


def test_a_missing_file_is_one_line_naming_it_before_any_connection(keydir: Path, tmp_path: Path) -> None:
    robot, router = tmp_path / "r01", tmp_path / "router"
    shutil.copytree(keydir / "r01", robot)
    shutil.copytree(keydir / "router", router)
    (robot / "r01.pem").unlink()
    (router / "router.key").unlink()
    ep = free_endpoint().replace("tcp/", "tls/")  # nothing listens: a connection attempt would say so instead
    peer = forestboard("peer", "--robot", "r01", "--keys", str(robot), "--connect", ep, "--timeout", "20")
    assert peer.returncode == 2 and peer.stderr.count("\n") == 1, peer.stderr
    assert str(robot / "r01.pem") in peer.stderr and "connect" not in peer.stderr.split(":")[-1]
    listen = forestboard("router", "--keys", str(router), "--listen", ep)
    assert listen.returncode == 2 and listen.stderr.count("\n") == 1, listen.stderr
    assert str(router / "router.key") in listen.stderr
    top = forestboard("peer", "--robot", "r01", "--keys", str(keydir), "--connect", ep, "--timeout", "20")
    assert top.returncode == 2 and top.stderr.count("\n") == 1, top.stderr
    assert f"its bundle is {keydir / 'r01'}" in top.stderr  # the whole directory is no participant's


def _swapped_router(keydir: Path, tmp: Path, holder: str) -> Path:
    """The router's bundle with `holder`'s certificate and key put in the router's place."""
    b = tmp / f"router-as-{holder}"
    shutil.copytree(keydir / "router", b)
    for suffix in (".pem", ".key"):
        (b / f"router{suffix}").unlink()
        shutil.copy(keydir / holder / f"{holder}{suffix}", b / f"router{suffix}")
    return b


@pytest.mark.network
@pytest.mark.timeout(60)
@pytest.mark.parametrize("holder,accepted", [("r02", False), ("opt", False), ("router", True)])
def test_a_client_refuses_a_server_holding_a_robots_certificate(keydir: Path, tmp_path: Path, holder: str,
                                                                accepted: bool) -> None:
    ep = free_endpoint().replace("tcp/", "tls/").replace("127.0.0.1", "localhost")
    server = ZenohBus(keyed_config(_swapped_router(keydir, tmp_path, holder) / "router.json5", listen=[ep]))
    try:
        if accepted:  # control: the same bundle with the router's own certificate
            with keyed_bus(keydir / "r01", "r01", connect=[ep], wait=5):
                pass
        else:
            with pytest.raises(BusUnavailable):
                keyed_bus(keydir / "r01", "r01", connect=[ep], wait=2)
    finally:
        server.close()
