"""The robot peers and the agent of one `run_mission`: threads over an in-memory bus, or child processes (each
`forestboard peer` / `forestboard agent`, each handed its own key bundle in a secure run; the robots in fleets
of `fleet_size` per process, see forestboard.app.fleets, or one process per robot with a fleet size of 1) ended by their pid
when the run ends or fails, after which the run's private keys are removed. It also gathers the proposal time
they spent (in-process from the runners, from the children through `--timing-out` files)."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

from forestboard.app.agents import AgentSpec
from forestboard.app.fleets import default_fleet_size, fleets_of
from forestboard.app.keydir import remove_private_keys
from forestboard.errors import UserError
from peers.bus.memory import MemoryNetwork
from peers.replica import DecodedFrames
from peers.robot.runner import PeerRunner
from peers.sources.agent import AgentClient
from sim2d.planner import GridCache


class Launch:
    """The robot peers and the agent of one run: threads over an in-memory bus, or child processes ended by
    their pid when the run ends or fails."""

    def __init__(self, peers: str, agent: AgentSpec | None, fleet_size: int | None = None,
                 robots: list[str] | None = None, backend: Any = None) -> None:
        self.peers, self.agent = peers, agent
        self.fleet_size = fleet_size  # robots per process (None: one process per core)
        self.groups: dict[str, list[str]] = {}  # process name (a robot id, or a fleet's) -> its robots
        self.backend = backend  # an in-process agent's backend in place of the spec's own (a fork's replayed one)
        self.threads: list[threading.Thread] = []
        self.runners: list[Any] = []  # the in-process robot runners and agent client (their proposal time)
        self.children: list[subprocess.Popen[bytes]] = []
        self.child_args: list[str] = []
        self.bus: Any = None
        self.processes = 1
        self.security = "in-process (no network)"
        self.log = tempfile.TemporaryFile()  # the children's stderr: a file, never an unread pipe that fills up
        self.timing = tempfile.TemporaryDirectory(prefix="fb-timing-")  # robot processes' bid time (--timing-out)
        self.keys: Path | None = None  # a secure run's key directory: each child gets its bundle, keys go at close
        if peers == "processes" and robots:
            self.plan(robots)

    def plan(self, robots: list[str]) -> None:
        """Group the robots into processes: fleets of `fleet_size` (by default one fleet per core), or one
        process per robot, named by the robot, with a fleet size of 1."""
        size = self.fleet_size if self.fleet_size is not None else default_fleet_size(len(robots))
        self.fleet_size = size
        self.groups = {r: [r] for r in sorted(robots)} if size == 1 else fleets_of(robots, size)
        if self.agent is not None and self.agent.source in self.groups:
            raise UserError(f"--agent-source {self.agent.source!r} is the name of one of the run's fleets")

    @property
    def fleets(self) -> dict[str, list[str]]:
        """The fleets of a processes run (none when each robot runs alone): what the run's keys are made for."""
        return {} if self.fleet_size == 1 else dict(self.groups)

    def threads_over_memory(self, decl: Any) -> tuple[Any, None]:
        net = MemoryNetwork()
        bus = net.bus()  # the governor's, made first
        grids, frames = GridCache(size=4), DecodedFrames()
        self.runners = [PeerRunner(net.bus(), decl.mission, r.id, grids=grids, frames=frames) for r in decl.robots]
        if self.agent is not None:
            backend = self.backend if self.backend is not None else self.agent.backend_object()
            self.runners.append(AgentClient(net.bus(), decl.mission, self.agent.source, backend))
        runs = [r.run for r in self.runners]
        self.threads = [threading.Thread(target=run, name=f"run-{k}", daemon=True) for k, run in enumerate(runs)]
        return bus, None

    def proposal_time(self, governor_side: float, robot_bids: bool) -> float | None:
        """Seconds spent generating proposals: the governor-side sources, plus the robots' bid planning when
        the method uses their bids, plus an agent's answers; None when a part ran in another process."""
        if self.peers == "processes":
            names = (list(self.groups) if robot_bids else []) + ([self.agent.source] if self.agent is not None else [])
            others = self._timings(names)
            return None if others is None else governor_side + others
        total = governor_side
        for r in self.runners:
            if isinstance(r, PeerRunner):
                total += r.peer.t_bids if robot_bids and r.peer is not None else 0.0
            else:
                total += r.t_propose
        return total

    def _timings(self, names: list[str]) -> float | None:
        """The proposal seconds the child processes `names` wrote (--timing-out), summed; None when one of them
        left no readable file."""
        total = 0.0
        for name in names:
            try:
                total += float(json.loads((Path(self.timing.name) / f"{name}.json").read_text())["proposal_time_s"])
            except (OSError, ValueError, KeyError, TypeError):
                return None
        return total

    def _timing_args(self, name: str) -> list[str]:
        return ["--timing-out", str(Path(self.timing.name) / f"{name}.json")]

    def start(self, decl: Any) -> None:
        for t in self.threads:
            t.start()
        if self.peers != "processes":
            return
        if not self.groups:
            self.plan([r.id for r in decl.robots])
        cmds = [(name, ["peer", "--robot", name] if self.fleet_size == 1 else ["peer", "--robots", ",".join(ids)])
                for name, ids in self.groups.items()]
        if self.agent is not None:
            cmds.append((self.agent.source, ["agent", *self.agent.cli_args()]))
        for name, cmd in cmds:
            bundle = [] if self.keys is None else ["--keys", str(self.keys / name)]
            self.children.append(subprocess.Popen(
                [sys.executable, "-m", "forestboard", *cmd, *self._timing_args(name), "--mission", decl.mission,
                 *self.child_args, *bundle], stdout=subprocess.DEVNULL, stderr=self.log))
        self.processes += len(self.children)

    def wait(self) -> None:
        for t in self.threads:
            t.join(timeout=30)
        for c in self.children:
            try:
                c.wait(timeout=30)
            except subprocess.TimeoutExpired:
                c.kill()

    def close(self) -> None:
        for c in self.children:
            if c.poll() is None:
                c.kill()
                c.wait(timeout=10)
        self.log.close()
        self.timing.cleanup()
        if self.bus is not None:
            self.bus.close()
        if self.keys is not None and self.keys.is_dir():
            remove_private_keys(self.keys)
