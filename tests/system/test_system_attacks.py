"""Whole missions under attack, with keys and, as each test's control, without (factory, seed 42, method ours).

1. The multi-host layout (`forestboard router --keys`, the governor and every robot `--connect` to it): an
   outsider with no credentials and one holding a certificate from another CA try to connect; an insider holding
   robot r01's own config publishes, every epoch, on r02's keys and a source's, a chain-valid forged
   `mission-ended` envelope on the ledger key, answers the range queryable with a well-formed, chain-valid
   `RangeReply` ending the mission, and holds r02's liveliness token. All of
   it is refused by TLS or by access control, so the ledger ends with **the same head hash as an unattacked run**
   (the oracle's recorded head: a lockstep mission's ledger does not depend on who runs it, or where).
2. `forestboard run --peers processes` (secure by default): the same insider, against the governor's own session,
   also sends invalid bytes on r01's own keys. Those are r01's to send, so they reach the governor and are recorded
   as InputRejected with their reason — and nothing else from the insider is. The head hash cannot equal the
   unattacked run's here (the rejections are ledger events, and robots' proposals name the version they were made
   against), which is why the attacks that must leave no trace and the ones that must be recorded are two runs.

Each runs twice: `protected` as above, and `unprotected`, its control: the same attack with `--insecure`
everywhere and the insider a plain client, watched for a bounded time. There the outsider connects and the ledger
shows the attack (`_attack_shows`): the head is not the unattacked run's, and the mission stalls (robots took the
forged range answer or mission end and quit) or the writes in other participants' names are recorded as theirs.
A protected pass means something only because the unprotected one shows the same attack working.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import msgspec
import pytest
from system_support import child_pids, free_endpoint, read_ledger, wait_for

from governor import keyspace as keys, messages
from governor.codec import canonical
from governor.events import EpochStarted, InputRejected, MissionEnded, decode_event
from ledger import GENESIS_HASH, PendingEvent, decode_batch
from ledger.chain import seal_batch
from ledger.trust import CertificateAuthority
from peers.bus.acl import participant_config
from peers.bus.zenoh import BusUnavailable, ZenohBus, keyed_bus, zenoh_config
from peers.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
MISSION = "factory-42-ours"
GARBAGE = b"\x00\xff{not json" + bytes(range(64))
UNPROTECTED_WATCH_S = 90  # an unprotected mission may stall under the attack: it is watched this long, then ended


def _oracle_head() -> str:
    heads = json.loads((ROOT / "bench" / "oracle_heads.json").read_text())
    return str(heads["runs"]["factory:42:ours"]["head_hash"])


class Insider:
    """Holds r01's identity; on each epoch it sees open, sends everything r01's config should not let it send (and,
    when `own_garbage`, invalid bytes on r01's own keys)."""

    def __init__(self, bus: ZenohBus, *, own_garbage: bool) -> None:
        self.bus, self.own_garbage = bus, own_garbage
        self.epochs: list[int] = []
        self.range_answers = 0  # forged range replies it gave (a peer catching up from it takes a forged ledger)
        self.lock = threading.Lock()
        self.head: tuple[int, str] = (0, GENESIS_HASH)  # the last ledger head it saw published
        bus.serve(keys.range_key(MISSION), self._forged_range)
        bus.declare_alive(keys.alive_key(MISSION, "r02"))
        bus.subscribe(keys.ledger_key(MISSION), self._on_ledger)

    def _on_ledger(self, _key: str, payload: bytes) -> None:
        try:
            batch = decode_batch(payload)
        except (msgspec.DecodeError, msgspec.ValidationError):
            return
        if not batch.events:
            return
        last = batch.events[-1]
        with self.lock:
            self.head = (last.seq + 1, last.hash)
        for env in batch.events:
            event = decode_event(bytes(env.payload))
            if isinstance(event, EpochStarted) and 1 <= event.epoch <= 6:
                with self.lock:
                    self.epochs.append(event.epoch)
                self._attack(event.epoch, last.seq + 1, last.hash, event.tick)

    def _forged_range(self, _request: bytes) -> bytes:
        """A well-formed, chain-valid RangeReply for the mission: a forged mission end on the last head it saw."""
        with self.lock:
            count, head = self.head
            self.range_answers += 1
        forged = seal_batch([PendingEvent("mission-ended", canonical(MissionEnded(epoch=0, tick=0)), 0)],
                            count, head)
        return messages.encode(messages.RangeReply(events=tuple(forged), head_count=count + 1,
                                                   head_hash=forged[-1].hash, seal=None))

    def _attack(self, epoch: int, count: int, head: str, tick: int) -> None:
        forged = seal_batch([PendingEvent("mission-ended", canonical(MissionEnded(epoch=epoch, tick=tick)), 0)],
                            count, head)
        self.bus.publish(keys.ledger_key(MISSION), messages.publication(list(forged), None))
        for peer, channel in (("r02", "feedback"), ("r02", "proposal"), ("opt", "proposal"), ("r03", "feedback")):
            self.bus.publish(keys.inbound_key(MISSION, peer, channel), GARBAGE)
        if self.own_garbage:
            self.bus.publish(keys.inbound_key(MISSION, "r01", "feedback"), GARBAGE)
            self.bus.publish(keys.inbound_key(MISSION, "r01", "proposal"), GARBAGE)


def _outsiders_are_refused(endpoint: str, ca_pem: Path, tmp: Path) -> None:
    with pytest.raises(BusUnavailable):
        ZenohBus(zenoh_config(mode="client", connect=[endpoint.replace("tls/", "tcp/")]))
    other = CertificateAuthority.generate("another site")
    cert, key = other.issue("r01")
    (tmp / "o.pem").write_bytes(cert)
    (tmp / "o.key").write_bytes(key)
    conf = participant_config("r01", ca=ca_pem, cert=tmp / "o.pem", key=tmp / "o.key", mode="client",
                              connect=[endpoint])
    (tmp / "o.json5").write_text(json.dumps(conf))
    from peers.bus.zenoh import keyed_config

    with pytest.raises((BusUnavailable, ConfigError)):
        ZenohBus(keyed_config(tmp / "o.json5"))


def _popen(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    with open(log, "wb") as err:
        return subprocess.Popen([sys.executable, "-m", "forestboard", *args], stdout=subprocess.DEVNULL, stderr=err)


def _end(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            p.kill()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass


def _plain_client_connects(endpoint: str) -> None:
    """The control of `_outsiders_are_refused`: without keys, anyone who reaches the port joins."""
    ZenohBus(zenoh_config(mode="client", connect=[endpoint]), wait=10).close()


def _rejected_sources(ledger: Path) -> set[str]:
    return {e.source for e in (decode_event(bytes(env.payload)) for env in read_ledger(ledger))
            if isinstance(e, InputRejected)}


def _attack_shows(ledger: Path) -> dict[str, bool]:
    """What an unprotected mission's ledger shows of the attack (at least one must hold): the head is not the
    unattacked run's, and either no epoch ever closed (robots took the forged range answer or the forged
    mission end and quit or stopped answering: the mission stalled) or the insider's writes in r02's, r03's and a
    source's names were recorded as theirs."""
    envs = read_ledger(ledger)
    closed = any(e.kind == "epoch-ended" for e in envs)
    assert envs and envs[-1].hash != _oracle_head()
    return {"stalled": not closed, "spoofed inputs recorded": {"r02", "r03", "opt"} <= _rejected_sources(ledger)}


@pytest.mark.network
@pytest.mark.timeout(240)
@pytest.mark.parametrize("protected", [True, False], ids=["protected", "unprotected"])
def test_attacks_through_a_router_leave_the_ledger_as_an_unattacked_run_only_with_keys(
        tmp_path: Path, protected: bool) -> None:
    """Protected (keys): the same head as an unattacked run. Unprotected (--insecure everywhere, the insider a
    plain client): the outsider joins and, watched for a bounded time, the ledger shows the attack
    (`_attack_shows`)."""
    from sim2d import generate

    kdir, ledger = tmp_path / "keys", tmp_path / "ledger.mcap"
    if protected:
        made = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(kdir), "factory", "--method",
                               "ours", "--sources", "opt"], capture_output=True, text=True, timeout=60)
        assert made.returncode == 0, made.stderr
    ep = free_endpoint().replace("tcp/", "tls/") if protected else free_endpoint()

    def how(pid: str) -> list[str]:  # each participant its own bundle, or none at all
        return ["--keys", str(kdir / pid)] if protected else ["--insecure"]

    join = [] if protected else ["--client", "--mission", MISSION]
    procs: list[subprocess.Popen[bytes]] = []
    insider = None
    try:
        procs.append(_popen(["router", *how("router"), "--listen", ep], tmp_path / "router.err"))
        procs.append(_popen(["governor", "factory", *how("governor"), "--connect", ep, "--ledger", str(ledger),
                             "--quiet", "--join-timeout", "120"], tmp_path / "governor.err"))
        bus = (keyed_bus(kdir / "r01", "r01", connect=[ep], wait=30) if protected
               else ZenohBus(zenoh_config(mode="client", connect=[ep]), wait=30))
        insider = Insider(bus, own_garbage=False)
        if protected:
            _outsiders_are_refused(ep, kdir / "ca.pem", tmp_path)
        else:
            _plain_client_connects(ep)
        for r in sorted(x.id for x in generate("factory", 42).robots):
            procs.append(_popen(["peer", "--robot", r, *how(r), *join, "--connect", ep, "--timeout", "180"],
                                tmp_path / f"peer-{r}.err"))
        gov = procs[1]
        ended = wait_for(lambda: gov.poll() is not None, 200 if protected else UNPROTECTED_WATCH_S, every=0.2)
        assert ended or not protected, "the mission did not end"
        assert gov.returncode in ((0,) if protected else (0, None)), (tmp_path / "governor.err").read_text()[-800:]
    finally:
        if insider is not None:
            insider.bus.close()
        _end(procs)
    assert insider.epochs or not protected and insider.range_answers, "no attack was made"
    if protected:
        assert not _rejected_sources(ledger)
        assert read_ledger(ledger)[-1].hash == _oracle_head()
    else:
        assert any(_attack_shows(ledger).values()), _attack_shows(ledger)


def _interrupt(run: subprocess.Popen[bytes]) -> None:
    """End a `run` still going as Ctrl-C would (it ends its own children by pid); its children by pid if not."""
    if run.poll() is not None:
        return
    children = child_pids(run.pid)
    run.send_signal(signal.SIGINT)
    try:
        run.wait(timeout=30)
    except subprocess.TimeoutExpired:
        for pid in children:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def _insecure_endpoint(run: subprocess.Popen[bytes]) -> str:
    """The endpoint an `--insecure` run hands its robot processes (read from a child's command line, once one
    is up)."""
    found: list[str] = []

    def look() -> bool:
        for pid in child_pids(run.pid):
            try:
                argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
            except OSError:
                continue
            if "--connect" in argv:
                found.append(argv[argv.index("--connect") + 1])
                return True
        return run.poll() is not None

    assert wait_for(look, 60, every=0.05) and found, "the run started no robot process"
    return found[0]


@pytest.mark.network
@pytest.mark.timeout(240)
@pytest.mark.parametrize("protected", [True, False], ids=["protected", "unprotected"])
def test_a_processes_run_records_an_insiders_invalid_own_inputs_and_nothing_else_only_with_keys(
        tmp_path: Path, protected: bool) -> None:
    """Protected (secure by default): only r01's own invalid inputs reach the ledger. Unprotected (`run
    --insecure`, the insider a plain client): its writes in r02's, r03's and a source's names are recorded as
    theirs too."""
    ledger = tmp_path / "run.mcap"
    manifest = tmp_path / "run.keys" / "manifest.json"
    with open(tmp_path / "run.err", "wb") as err:
        run = subprocess.Popen([sys.executable, "-m", "forestboard", "run", "factory", "--ledger", str(ledger),
                                "--json", "--quiet", "--fleet-size", "1",  # r01 alone holds r01's bundle
                                *([] if protected else ["--insecure"])],
                               stdout=subprocess.PIPE, stderr=err)
    insider = None
    try:
        if protected:
            assert wait_for(lambda: manifest.is_file() or run.poll() is not None, 60, every=0.05)
            bus = keyed_bus(tmp_path / "run.keys" / "r01", "r01", wait=30)  # r01's own bundle: the run's endpoint
        else:
            bus = ZenohBus(zenoh_config(mode="client", connect=[_insecure_endpoint(run)]), wait=30)
        insider = Insider(bus, own_garbage=True)
        if not protected:
            wait_for(lambda: run.poll() is not None, UNPROTECTED_WATCH_S, every=0.2)
            _interrupt(run)
        out, _ = run.communicate(timeout=200)
    finally:
        if insider is not None:
            insider.bus.close()
        _end([run])
    assert insider.epochs or not protected and insider.range_answers, "no attack was made"
    if not protected:
        assert any(_attack_shows(ledger).values()), _attack_shows(ledger)
        return
    assert run.returncode == 0, (tmp_path / "run.err").read_text()[-800:]
    summary = json.loads(out)
    events = [decode_event(bytes(e.payload)) for e in read_ledger(ledger)]
    rejected = [e for e in events if isinstance(e, InputRejected)]
    assert "mutual TLS" in summary["security"]
    assert rejected and {e.source for e in rejected} == {"r01"}, rejected[:5]
    assert {e.channel for e in rejected} == {"feedback", "proposal"}
    assert all(e.reason.startswith("undecodable") for e in rejected)
    assert isinstance(events[-1], MissionEnded)
    assert summary["metrics"]["invalid"] == 0


@pytest.mark.network
@pytest.mark.timeout(180)
def test_insecure_run_says_so_and_makes_no_keys(tmp_path: Path) -> None:
    ledger = tmp_path / "plain.mcap"
    r = subprocess.run([sys.executable, "-m", "forestboard", "run", "factory", "--insecure", "--json", "--quiet",
                        "--ledger", str(ledger)], capture_output=True, text=True, timeout=170)
    assert r.returncode == 0, r.stderr[-800:]
    assert "--insecure" in r.stderr and "no TLS" in r.stderr
    summary = json.loads(r.stdout)
    assert summary["security"].startswith("INSECURE") and summary["head_hash"] == _oracle_head()
    assert not (tmp_path / "plain.keys").exists()
