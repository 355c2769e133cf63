"""`forestboard agent`: run an agent as a declared proposal source of a live mission (its backends:
forestboard.app.agents; its process: forestboard.app.processes)."""

from __future__ import annotations

import argparse

from forestboard.commands.flags import INSECURE_HELP, TIMING_HELP, security_choice
from forestboard.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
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
                   help="Zenoh endpoint (default: the one in the bundle's config with --keys, else tcp/127.0.0.1:7447)")
    p.add_argument("--client", action="store_true", help="connect in client mode (through a router)")
    p.add_argument("--keys", metavar="BUNDLE", help="the source's bundle DIR/SOURCE/ (forestboard keys DIR): "
                   "join over mutual TLS as the source's own identity and take only envelopes the governor sealed")
    p.add_argument("--insecure", action="store_true", help=INSECURE_HELP)
    p.add_argument("--mission", metavar="M", help="mission id (default: the one mission on the bus)")
    p.add_argument("--timeout", type=float, metavar="S", help="give up after S seconds (exit 1)")
    p.add_argument("--timing-out", metavar="FILE", help=TIMING_HELP.format(what="the time the agent spent answering"))
    p.set_defaults(handler=_agent)


def _agent(args: argparse.Namespace) -> int:
    from forestboard.app.agents import backend_of
    from forestboard.app.processes import serve_agent
    from governor import keyspace

    security_choice(args, "agent", "envelopes applied without the governor's seal")
    if not keyspace.valid_id(args.source):
        raise UserError(f"--source {args.source!r} is not a participant id")
    backend = backend_of(args.backend, seed=args.seed, share=args.share, url=args.url, model=args.model,
                         request_timeout=args.request_timeout, structured=not args.no_structured)
    return serve_agent(args.source, backend, keys=args.keys, connect=args.connect, client=args.client,
                       mission=args.mission, timeout=args.timeout, timing_out=args.timing_out)
