"""The participant processes besides the governor: a robot peer (`forestboard peer`), an agent as a declared
source (`forestboard agent`), and a Zenoh router for multi-host missions (`forestboard router`).

A peer or an agent joins the bus (`joining.join_bus`), finds its mission unless told it, catches up through
the governor's range queryable and takes part until the mission ends; every wait (connecting, finding the
mission, catching up, taking part) shares one `timeout`; each leaves its proposal time in its `timing_out`
file when the mission ends. A router only relays: it runs until interrupted."""

from __future__ import annotations

import sys
import time

from forestboard.app.joining import check_endpoint, join_bus, timing_path, write_json, write_timing
from forestboard.app.keydir import keyed_bus_or_error, read_manifest
from forestboard.app.waiting import saying, unchanged
from forestboard.errors import UserError
from peers.bus.zenoh import run_router
from peers.errors import BusUnavailable, ConfigError
from peers.errors import PeerError
from peers.robot.runner import PeerRunner, discover_mission
from peers.sources.agent import AgentClient, Backend

ROUTER_EP = "tcp/0.0.0.0:7447"


def run_peer(robot: str, *, keys: str | None, connect: str | None, client: bool, mission: str | None,
             timeout: float | None, timing_out: str | None, head_out: str | None = None) -> int:
    """Run robot `robot` as a peer of its mission; the exit code (UserError for what fails before it takes
    part)."""
    deadline = None if timeout is None else time.monotonic() + timeout
    timing = timing_path(timing_out)
    head_path = timing_path(head_out, "--head-out")
    where = connect or ("the endpoint in the bundle's config" if keys else "tcp/127.0.0.1:7447")
    with saying(lambda s: f"peer {robot}: waiting for the governor or router at {where}: {s:.0f} s"):
        bus, mission, expr, verifier = join_bus(robot, keys=keys, connect=connect, client=client,
                                                timeout=timeout, mission=mission)

    def left(default: float) -> float:  # what is left of the timeout (every wait shares it)
        return default if deadline is None else max(0.0, deadline - time.monotonic())

    try:
        with saying(lambda s: f"peer {robot}: looking for a mission's governor on {expr}: {s:.0f} s"):
            mission = mission or discover_mission(bus, timeout=left(30.0), key_expr=expr, verifier=verifier)
        runner = PeerRunner(bus, mission, robot, verifier=verifier, catch_up_timeout=left(120.0),
                            log=lambda m: print(f"peer {robot}: {m}", file=sys.stderr))
        with saying(unchanged(lambda: runner.head, lambda s: f"peer {robot}: mission {mission}: no ledger event for "
                              f"{s:.0f} s (replica at {runner.head[0]} events): waiting for the governor")):
            code = runner.run(None if deadline is None else left(0.0))
        if runner.peer is not None:
            write_timing(timing, robot, runner.peer.t_bids)
        write_json(head_path, {"participant": robot, "count": runner.head[0], "hash": runner.head[1]})
        return code
    except PeerError as err:
        raise UserError(str(err)) from None
    finally:
        bus.close()


def serve_agent(source: str, backend: Backend, *, keys: str | None, connect: str | None,
                client: bool, mission: str | None, timeout: float | None, timing_out: str | None) -> int:
    """Join the mission as declared source `source` and answer with `backend` until it ends; the exit code."""
    timing = timing_path(timing_out)
    bus, mission, expr, verifier = join_bus(source, keys=keys, connect=connect, client=client,
                                            timeout=timeout, mission=mission)
    try:
        mission = mission or discover_mission(bus, key_expr=expr, verifier=verifier)
        agent = AgentClient(bus, mission, source, backend, verifier=verifier,
                            log=lambda m: print(f"agent {source}: {m}", file=sys.stderr))
        code = agent.run(timeout)
        write_timing(timing, source, agent.t_propose)
        return code
    except PeerError as err:
        raise UserError(str(err)) from None
    finally:
        bus.close()


def serve_router(listen: str | None, keys: str | None) -> int:
    """Run a Zenoh router on `listen` (mutual TLS and access control with a key directory) until
    interrupted."""
    check_endpoint(listen, "--listen")
    if keys:
        read_manifest(keys)
        bus = keyed_bus_or_error(keys, "router", mode="router", listen=[listen] if listen else None)
        where = listen or read_manifest(keys).get("endpoint", "its configured endpoint")
    else:
        try:
            bus = run_router([listen or ROUTER_EP])
        except (BusUnavailable, ConfigError) as err:
            raise UserError(str(err)) from None
        where = listen or ROUTER_EP
    mode = "mutual TLS, access control on" if keys else "plain TCP, no access control"
    print(f"router listening on {where} ({mode}; Ctrl-C to stop)", file=sys.stderr)
    try:
        while True:
            time.sleep(3600)
    finally:
        bus.close()
