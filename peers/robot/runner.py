"""A robot peer as a participant on the bus, a fleet of one (peers/robot/fleet.py holds the logic; a fleet
process shares the replica below among its robots): it keeps its own verified replica of the ledger
(peers/follow.py: chain-checked, caught up through the governor's range queryable, and — given the governor's
public key — taking only what a valid governor seal covers), feeds the events to its sans-I/O `RobotPeer`,
answers each epoch on its feedback key, and announces itself with a liveliness token. The same runner drives a
peer in a thread (in-process runs, in-memory bus) or in its own OS process (Zenoh). An EpochStarted that arrives
again (a restarted governor re-announcing its open epoch) is answered again with the stored answer.

The replica is stored compactly (peers/replica.py: the frames received plus one hash per seq), which keeps each
robot's own verified copy while an in-process XL mission's 24 copies share the frame bytes.

Own projection, not an `evolve` fold of the replica. The robot needs a narrow view (its jobs, the others' poses
and work, known obstacles, hard keepouts, node attributes), which `RobotPeer.on_event` keeps in place. Measured on
the XL seed-42 ledger (32,868 events, one core, `bench/bench_peers.py --fold`): chain check and decoding alone
0.12 s; the projection adds 0.05 s (1.1–1.3 s of CPU for 24 peers per mission); an `evolve` fold instead adds
0.17–0.26 s (4–6 s of CPU for 24 peers, four to five times the projection, and a ~4 MB State per robot) — and the
robot would still have to derive its view from that State every epoch. So each peer folds only what it reads;
the governor and replay fold with `evolve`."""

from __future__ import annotations

import time
from collections.abc import Callable

import msgspec

from governor import keyspace as keys, messages
from governor.events import MissionDeclared, decode_event
from ledger import Envelope
from ledger.chain import verify_chain
from ledger.trust import Seal, SealVerifier
from peers.bus import Bus
from peers.errors import PeerError
from peers.replica import DecodedFrames
from peers.robot.fleet import FleetRunner
from peers.robot.robot import RobotPeer
from sim2d.planner import GridCache


def discover_mission(bus: Bus, timeout: float = 30.0, key_expr: str = "fb/*/ledger/range",
                     verifier: SealVerifier | None = None) -> str:
    """The id of the one mission whose governor answers on the bus at `key_expr` (under access control, a range
    key expression the participant may query, e.g. `fb/<scenario>-<seed>-$*/ledger/range`). With the governor's
    public key (`verifier`), only a reply whose first envelope opens the chain and is sealed by that key counts:
    an unsealed or forged reply names no mission."""
    deadline = time.monotonic() + timeout
    req = messages.encode(messages.RangeRequest(start=0, stop=1))
    while time.monotonic() < deadline:
        for raw in bus.query(key_expr, req, timeout=1.0):
            try:
                reply = messages.RANGE_REPLY.decode(raw)
                first = reply.events[0]
                event = decode_event(bytes(first.payload))
            except (msgspec.DecodeError, msgspec.ValidationError, IndexError):
                continue
            if verifier is not None and not _sealed_first(first, reply.seal, verifier):
                continue
            if isinstance(event, MissionDeclared):
                return event.mission
        time.sleep(0.2)
    raise PeerError(f"no governor answered on the bus within {timeout:.0f} s")


def _sealed_first(first: Envelope, seal: Seal | None, verifier: SealVerifier) -> bool:
    """Whether `first` is the ledger's seq 0, chain-valid from genesis, and exactly what `seal` (valid) covers."""
    return (seal is not None and verifier.check(seal) is None and (seal.seq, seal.hash) == (0, first.hash)
            and verify_chain([first]).ok)


class PeerRunner(FleetRunner):
    """One robot on the bus, until the mission ends: a fleet of one (peers/robot/fleet.py)."""

    def __init__(self, bus: Bus, mission: str, robot_id: str, *, log: Callable[[str], None] | None = None,
                 catch_up_timeout: float = 120.0, grids: GridCache | None = None,
                 frames: DecodedFrames | None = None, verifier: SealVerifier | None = None) -> None:
        if not keys.valid_id(robot_id):
            raise PeerError(f"invalid robot id {robot_id!r}")
        super().__init__(bus, mission, [robot_id], log=log, catch_up_timeout=catch_up_timeout, grids=grids,
                         frames=frames, verifier=verifier)
        self.robot_id = robot_id

    @property
    def peer(self) -> RobotPeer | None:
        """The robot's logic, once the declaration was received."""
        return self.peers.get(self.robot_id)
