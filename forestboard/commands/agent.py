"""`forestboard agent`: run an agent as a declared proposal source of a live mission (peers/sources/agent.py).

The mission must declare the source (`governor --sources NAME` or `run --agent`), so lockstep waits for its
answer every epoch. `--backend scripted` is the deterministic planner (seeded; by default with the mission's
seed); `--backend openai` talks to any OpenAI-compatible chat-completions endpoint at `--url` with `--model`
(the key from OPENAI_API_KEY, if the endpoint needs one). Whatever the model answers, and whether it answers at
all, is recorded on the ledger; replay never asks it again."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from forestboard.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from forestboard.commands.run import TIMING_HELP

    p = sub.add_parser(
        "agent",
        help="join a mission as a declared proposal source backed by a model (or the scripted agent)",
        description=(
            "Join the mission on the bus as declared proposal source NAME: keep a verified replica, hand the "
            "backend a view of the mission state every epoch, publish the proposals it returns, with what it "
            "said (recorded on the ledger). Exit 0 when the mission ends, 1 on --timeout, 2 for bad input."
        ),
    )
    p.add_argument("--source", required=True, metavar="NAME", help="the declared source id")
    p.add_argument("--backend", choices=("scripted", "openai"), default="scripted",
                   help="scripted: a deterministic seeded agent (tests, demos); openai: any OpenAI-compatible "
                        "chat-completions endpoint (--url, --model); default scripted")
    p.add_argument("--url", metavar="URL", help="chat-completions base URL, e.g. http://127.0.0.1:8000/v1 (openai)")
    p.add_argument("--model", default="default", metavar="M", help="model name sent to the endpoint (openai)")
    p.add_argument("--request-timeout", type=float, default=60.0, metavar="S",
                   help="seconds one model request may take; a slower one is that epoch's 'timeout' (openai)")
    p.add_argument("--no-structured", action="store_true", help="do not ask for structured output (openai)")
    p.add_argument("--seed", type=int, metavar="N", help="scripted agent's seed (default: the mission's)")
    p.add_argument("--share", type=float, default=0.3, metavar="P",
                   help="scripted agent's share of plausibly wrong proposals (default 0.3)")
    p.add_argument("--connect", default=None, metavar="EP",
                   help="Zenoh endpoint (default: the one in DIR's config with --keys, else tcp/127.0.0.1:7447)")
    p.add_argument("--client", action="store_true", help="connect in client mode (through a router)")
    p.add_argument("--keys", metavar="DIR", help="key directory (forestboard keys): join over mutual TLS as the "
                   "source's own identity and take only envelopes the governor sealed")
    p.add_argument("--mission", metavar="M", help="mission id (default: the one mission on the bus)")
    p.add_argument("--timeout", type=float, metavar="S", help="give up after S seconds (exit 1)")
    p.add_argument("--timing-out", metavar="FILE", help=TIMING_HELP.format(what="the time the agent spent answering"))
    p.set_defaults(handler=_agent)


def backend_of(args: argparse.Namespace) -> Any:
    """The backend the flags name (UserError for a bad combination)."""
    from peers.sources.agent_backends import OpenAIBackend, ScriptedBackend

    if args.backend == "scripted":
        if not 0.0 <= args.share <= 1.0:
            raise UserError(f"--share must be within [0, 1], not {args.share}")
        return ScriptedBackend(args.seed, share=args.share)
    if not args.url:
        raise UserError("--backend openai needs --url (the endpoint's base URL, e.g. http://127.0.0.1:8000/v1)")
    if args.request_timeout <= 0:
        raise UserError(f"--request-timeout must be positive, not {args.request_timeout}")
    try:
        return OpenAIBackend(args.url, args.model, timeout=args.request_timeout, structured=not args.no_structured)
    except ImportError:
        raise UserError("--backend openai needs the openai package: pip install 'forestboard[agent]'") from None


def _agent(args: argparse.Namespace) -> int:
    from governor import keyspace as keys
    from peers.sources.agent import AgentClient
    from forestboard.commands.run import join_bus, timing_path, write_timing
    from peers.errors import PeerError
    from peers.robot.runner import discover_mission

    if not keys.valid_id(args.source):
        raise UserError(f"--source {args.source!r} is not a participant id")
    backend = backend_of(args)
    timing = timing_path(args.timing_out)
    bus, mission, expr, verifier = join_bus(args.source, keys=args.keys, connect=args.connect, client=args.client,
                                            timeout=args.timeout, mission=args.mission)
    try:
        mission = mission or discover_mission(bus, key_expr=expr, verifier=verifier)
        client = AgentClient(bus, mission, args.source, backend, verifier=verifier,
                             log=lambda m: print(f"agent {args.source}: {m}", file=sys.stderr))
        code = client.run(args.timeout)
        write_timing(timing, args.source, client.t_propose)
        return code
    except PeerError as err:
        raise UserError(str(err)) from None
    finally:
        bus.close()
