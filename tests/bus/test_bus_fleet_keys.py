"""A fleet's certificate writes for exactly its robots. `forestboard keys --fleet` gives a fleet one bundle (its
own id) whose access rules name each robot of its set, and its robots no bundle of their own; on the governor's
own listening session (the `run --peers processes` layout) the fleet's puts and tokens for its robots arrive and
those for any other robot do not. The control: the same writes from a fleet whose set includes those robots
arrive, so it is the set in the rules that stops them."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from bus_support import Collector, free_endpoint, wait_for

from ledger.trust import KeyDir
from peers.bus.zenoh import keyed_bus

M = "factory-42-ours"


def _keys(directory: Path, *fleets: str) -> Path:
    done = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(directory), "factory", "--method", "ours",
                           *[a for f in fleets for a in ("--fleet", f)]], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return directory


def _writes(keydir: Path, fleet: str) -> tuple[list[str], list[str]]:
    """(input keys, liveliness keys) the governor receives when fleet `fleet` writes feedback for r01..r06 and
    holds the tokens of r01 and r05."""
    ep = free_endpoint().replace("tcp/", "tls/")
    gov = keyed_bus(keydir / "governor", "governor", mode="peer", listen=[ep], connect=[])
    buses = [gov]
    try:
        inputs, alive = Collector(), Collector()
        gov.subscribe(f"fb/{M}/in/*/*", inputs)
        gov.watch_alive(f"fb/{M}/alive/*", lambda k, a: alive(k, b"+" if a else b"-"))
        flt = keyed_bus(keydir / fleet, fleet, connect=[ep], wait=10)
        buses.append(flt)
        flt.declare_alive(f"fb/{M}/alive/r05")
        flt.declare_alive(f"fb/{M}/alive/r01")
        assert wait_for(lambda: (flt.publish(f"fb/{M}/in/r01/feedback", b"own"), len(inputs) > 0)[1], 10)
        for n in range(2, 7):
            flt.publish(f"fb/{M}/in/r{n:02d}/feedback", b"x")
        flt.publish(f"fb/{M}/in/r01/proposal", b"last")  # same session, same link: arrives after the others
        assert wait_for(lambda: any(p == b"last" for _, p in inputs.snapshot()), 10)
        assert wait_for(lambda: f"fb/{M}/alive/r01" in {k for k, _ in alive.snapshot()}, 10)
        return sorted({k for k, _ in inputs.snapshot()}), sorted({k for k, _ in alive.snapshot()})
    finally:
        for b in reversed(buses):
            b.close()


@pytest.mark.network
@pytest.mark.timeout(90)
def test_a_fleet_writes_for_its_robots_only(tmp_path: Path) -> None:
    keydir = _keys(tmp_path / "k", "r01-r03")
    manifest = json.loads((keydir / "manifest.json").read_text())
    assert manifest["fleets"] == {"fleet1": ["r01", "r02", "r03"]} and manifest["participants"]["fleet1"] == "fleet"
    assert not any(KeyDir(keydir).bundle(r).path.exists() for r in ("r01", "r02", "r03"))  # no bundle of their own
    assert KeyDir(keydir).bundle("r04").config("r04").is_file()
    inputs, alive = _writes(keydir, "fleet1")
    assert inputs == [f"fb/{M}/in/r01/feedback", f"fb/{M}/in/r01/proposal", f"fb/{M}/in/r02/feedback",
                      f"fb/{M}/in/r03/feedback"]
    assert alive == [f"fb/{M}/alive/r01"]


@pytest.mark.network
@pytest.mark.timeout(90)
def test_control_the_same_writes_from_a_fleet_holding_those_robots_arrive(tmp_path: Path) -> None:
    keydir = _keys(tmp_path / "k", "r01-r06")
    inputs, alive = _writes(keydir, "fleet1")
    assert inputs == [f"fb/{M}/in/r01/feedback", f"fb/{M}/in/r01/proposal"] + [
        f"fb/{M}/in/r{n:02d}/feedback" for n in range(2, 7)]
    assert alive == [f"fb/{M}/alive/r01", f"fb/{M}/alive/r05"]


def test_keys_refuse_bad_fleets_in_one_line(tmp_path: Path) -> None:
    for fleets, why in ((["r01-r03", "r03-r04"], "already in fleet fleet1"), (["r01-r99"], "not part of the scenario"),
                        (["governor=r01"], "already a participant"), (["a=r01", "a=r02"], "given twice")):
        done = subprocess.run([sys.executable, "-m", "forestboard", "keys", str(tmp_path / "x"), "factory",
                               *[a for f in fleets for a in ("--fleet", f)]], capture_output=True, text=True,
                              timeout=60)
        assert done.returncode == 2 and done.stderr.count("\n") == 1 and why in done.stderr, (fleets, done.stderr)
