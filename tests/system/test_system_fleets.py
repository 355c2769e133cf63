"""Fleets as real processes over Zenoh. `run --peers processes` with robots grouped into fleets (`--fleet-size`)
writes the very ledger of the in-process run and of one process per robot (secure by default: each fleet
joins with its own fleet certificate); a robot of a fleet process that dies in a fault drill
(`peer --fault ROBOT:SEQ`) is the only robot found lost, while the others of its process answer on; a fleet's
keys cannot report for another fleet's robots in a whole mission (with its `--insecure` control); and `peer` says
in one line what it cannot run."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import msgspec
import pytest
from system_support import child_pids, events, forestboard, mission_processes, read_ledger, wait_for

from forestboard.app.session import run_mission
from governor import keyspace as keys
from governor.events import EpochStarted, FeedbackRecorded, InputRejected, MissionEnded, RobotLost, decode_event
from ledger import decode_batch
from peers.bus.zenoh import ZenohBus, keyed_bus, zenoh_config
from peers.convert import mission_id


@pytest.mark.network
@pytest.mark.timeout(400)
def test_fleets_of_any_size_write_the_in_process_ledger(tmp_path: Path) -> None:
    inproc = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "inproc.mcap")
    for size, processes in ((1, 1 + 6), (4, 1 + 2), (None, None)):
        run = run_mission("small", 42, "ours", peers="processes", ledger=tmp_path / f"p{size}.mcap", fleet_size=size)
        assert (run.events, run.head_hash, run.state_digest) == (inproc.events, inproc.head_hash,
                                                                 inproc.state_digest), size
        assert run.security.startswith("mutual TLS") and run.fleet_size is not None
        assert processes is None or run.processes == processes
        assert run.proposal_time_s is not None  # every fleet left its robots' bid time


@pytest.mark.network
@pytest.mark.timeout(300)
def test_a_robot_of_a_fleet_process_dies_alone(tmp_path: Path) -> None:
    reference = run_mission("small", 42, "ours", peers="inproc", ledger=tmp_path / "ref.mcap")
    with mission_processes("small", 42, tmp_path / "drill") as m:
        m.start_governor()
        assert m.wait_listening()
        victim, at = "r02", reference.events // 3
        fleets = {"a": ("r01-r03", ["--fault", f"{victim}:{at}"]), "b": ("r04-r06", [])}
        for name, (robots, extra) in fleets.items():
            with open(m.logs / f"peer-{name}.err", "wb") as err:
                m.peers[name] = subprocess.Popen(
                    [sys.executable, "-m", "forestboard", "peer", "--robots", robots, "--insecure", "--connect",
                     m.endpoint, "--mission", m.mission, "--timeout", "200", *extra],
                    stdout=subprocess.DEVNULL, stderr=err)
        assert m.governor is not None
        assert wait_for(lambda: m.governor.poll() is not None, 240, every=0.1), "the mission never ended"
        assert m.governor.returncode == 0, m.governor_log()[-1500:]
        for name, p in m.peers.items():
            assert wait_for(lambda p=p: p.poll() is not None, 30, every=0.1), f"fleet {name} never exited"
            assert p.returncode == 0, m.peer_log(name)[-800:]
        evs = events(read_ledger(m.ledger))
    lost = [(i, e.robot) for i, e in enumerate(evs) if isinstance(e, RobotLost)]
    assert [r for _, r in lost] == [victim]
    answered_after = {e.robot for e in evs[lost[0][0]:] if isinstance(e, FeedbackRecorded)}
    assert answered_after == {"r01", "r03", "r04", "r05", "r06"}  # r01 and r03 share the victim's process
    assert isinstance(evs[-1], MissionEnded)
    assert "fault drill: robot r02 stopped" in m.peer_log("a")


@pytest.mark.timeout(120)
def test_peer_says_in_one_line_what_it_cannot_run(tmp_path: Path) -> None:
    keys = tmp_path / "k"
    made = forestboard("keys", str(keys), "small", "--fleet", "r01-r03")
    assert made.returncode == 0, made.stderr
    cases = [
        (["--robots", "r03-r01", "--insecure"], "runs backwards"),
        (["--robots", "r01-r02", "--insecure", "--fault", "r05:10"], "ROBOT one of the robots run here"),
        (["--robots", "r01-r02", "--insecure", "--fault", "r01:x"], "positive integer"),
        (["--robots", "r02-r04", "--keys", str(keys / "fleet1")], "'r04' is not in fleet fleet1's key set"),
        (["--robots", "r04-r05", "--keys", str(keys / "r04")], "a robot's bundle runs that one robot"),
        (["--robots", "r01-r02", "--keys", str(keys)], "holds no fleet's identity"),
        (["--keys", str(keys / "r04")], "holds no fleet's identity"),
        (["--insecure"], "--robot ID or --robots SET"),
    ]
    for args, why in cases:
        done = forestboard("peer", *args, "--timeout", "1")
        lines = [x for x in done.stderr.splitlines() if "--insecure: plain TCP" not in x]  # the insecure notice
        assert done.returncode == 2 and len(lines) == 1 and why in lines[0], (args, done.stderr)
    done = forestboard("run", "small", "--peers", "inproc", "--fleet-size", "2", "--ledger", str(tmp_path / "x.mcap"))
    assert done.returncode == 2 and "--fleet-size is for --peers processes" in done.stderr
    done = forestboard("run", "small", "--fleet-size", "0", "--ledger", str(tmp_path / "y.mcap"))
    assert done.returncode == 2 and "at least 1" in done.stderr
    done = forestboard("run", "small", "--fleet-size", "3", "--agent", "scripted", "--agent-source", "fleet2",
                       "--ledger", str(tmp_path / "z.mcap"))
    assert done.returncode == 2 and "one of the run's fleets" in done.stderr and not (tmp_path / "z.mcap").exists()


GARBAGE = b"\x00\xff{not json" + bytes(range(64))
OUTSIDE = tuple(f"r{n:02d}" for n in range(7, 13))  # fleet2's robots: outside fleet1's set


class OutsideWriter:
    """On each of the first epochs it sees open, writes garbage as every robot of `OUTSIDE` would report."""

    def __init__(self, bus: Any, mission: str) -> None:
        self.bus, self.mission, self.epochs = bus, mission, 0
        bus.subscribe(keys.ledger_key(mission), self._on_ledger)

    def _on_ledger(self, _key: str, payload: bytes) -> None:
        try:
            batch = decode_batch(payload)
        except (msgspec.DecodeError, msgspec.ValidationError):
            return
        for env in batch.events:
            event = decode_event(bytes(env.payload))
            if isinstance(event, EpochStarted) and 1 <= event.epoch <= 6:
                self.epochs += 1
                for rid in OUTSIDE:
                    self.bus.publish(keys.inbound_key(self.mission, rid, "feedback"), GARBAGE)


def _connect_of(run: subprocess.Popen[bytes]) -> str:
    """The endpoint a run hands its peer processes (from a child's command line, once one is up)."""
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

    assert wait_for(look, 60, every=0.05) and found, "no peer process came up"
    return found[0]


@pytest.mark.network
@pytest.mark.timeout(300)
@pytest.mark.parametrize("protected", [True, False], ids=["protected", "unprotected"])
def test_a_fleets_keys_cannot_report_for_another_fleets_robots(tmp_path: Path, protected: bool) -> None:
    """Protected (the default, two fleets of 6 with their own certificates): an insider holding fleet1's bundle
    writes garbage as r07..r12 (fleet2's robots) every epoch, and the ledger is the unattacked one. Unprotected
    (`--insecure`, the insider a plain client): the same writes are recorded as those robots' rejected inputs."""
    reference = run_mission("factory", 42, "ours", peers="inproc", ledger=tmp_path / "ref.mcap")
    ledger, manifest = tmp_path / "run.mcap", tmp_path / "run.keys" / "manifest.json"
    run = subprocess.Popen([sys.executable, "-m", "forestboard", "run", "factory", "--fleet-size", "6", "--ledger",
                            str(ledger), "--json", "--quiet", *([] if protected else ["--insecure"])],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    bus = None
    try:
        if protected:
            assert wait_for(lambda: manifest.is_file() or run.poll() is not None, 60, every=0.05)
            assert json.loads(manifest.read_text())["fleets"]["fleet1"] == [f"r{n:02d}" for n in range(1, 7)]
            bus = keyed_bus(tmp_path / "run.keys" / "fleet1", "fleet1", wait=30)
        else:
            bus = ZenohBus(zenoh_config(mode="client", connect=[_connect_of(run)]), wait=30)
        writer = OutsideWriter(bus, mission_id("factory", 42, "ours"))
        out, err = run.communicate(timeout=240)
    finally:
        if bus is not None:
            bus.close()
        if run.poll() is None:
            run.kill()
            run.wait(timeout=30)
    assert run.returncode == 0, err.decode()[-1500:]
    assert writer.epochs >= 1, "no attack was made"
    rejected = [e for e in events(read_ledger(ledger)) if isinstance(e, InputRejected)]
    got = json.loads(out)
    if protected:
        assert not rejected and got["head_hash"] == reference.head_hash
    else:
        assert rejected and {e.source for e in rejected} <= set(OUTSIDE) and got["head_hash"] != reference.head_hash
