"""The flags more than one command takes: the mission's stress and hazard mode (`run`, `governor`: both
recorded in the mission declaration), the robot count of a sized scenario (`--robots`: `run`, `scenario`, `keys`,
`governor`, `bench`; recorded in the declaration too), the proposal-time file of a participant process (`peer`, `agent`), and
the choice every networked participant (`router`, `governor`, `peer`, `agent`) must make explicitly: a key
directory (mutual TLS, access control, seals) or `--insecure` (plain TCP). Giving neither is a refusal to start, so
nothing runs unauthenticated by omission; `--insecure` says so on stderr each time."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from forestboard.app.mission import robots_error
from forestboard.errors import UserError
from governor.events import HAZARD_MODES
from sim2d import DEFAULT_ROBOTS, NAMES, ROBOTS_RANGE, SIZED, Sim2dError, robot_count

if TYPE_CHECKING:
    from forestboard.app.agents import AgentSpec

TIMING_HELP = ("when the mission ends, write {what} to FILE as JSON ({{\"participant\": ID, \"proposal_time_s\": "
               "S}}; wall-clock never enters the ledger, so `run` collects it this way; FILE's folder must exist)")


def register_mission_flags(r: argparse.ArgumentParser) -> None:
    """--stress and --hazards, shared by `run` and `governor` (both recorded in the mission declaration)."""
    r.add_argument("--stress", default="0", metavar="X",
                   help="the scenario's stress level in [0, 1]: more disturbances and contention (default 0)")
    r.add_argument("--hazards", default="declared", metavar="MODE",
                   help="declared or sensed. declared: the site's hazard schedule is declared with the mission (default); sensed: it is "
                        "not, and a hazard is known only once a robot reports it")


def mission_flags(args: argparse.Namespace) -> tuple[float, str]:
    """--stress and --hazards checked: (a number in [0, 1], a hazard mode); UserError (one line) otherwise."""
    try:
        stress = float(args.stress)
    except ValueError:
        raise UserError(f"--stress must be a number in [0, 1], not {args.stress!r}") from None
    if not 0.0 <= stress <= 1.0:  # NaN fails too
        raise UserError(f"--stress must be a number in [0, 1], not {args.stress}")
    if args.hazards not in HAZARD_MODES:
        raise UserError(f"--hazards must be one of {', '.join(HAZARD_MODES)}, not {args.hazards!r}")
    return stress, args.hazards


def register_robots_flag(r: argparse.ArgumentParser) -> None:
    """--robots N, shared by `run`, `scenario`, `keys`, `governor` and `bench`: the robot count of a sized
    scenario (the warehouse); refused for a scenario of fixed size."""
    lo, hi = ROBOTS_RANGE
    r.add_argument("--robots", metavar="N", default=None,
                   help=f"robot count of a sized scenario ({', '.join(SIZED)}: {lo} to {hi}, default "
                        f"{DEFAULT_ROBOTS}); the other scenarios have a fixed fleet and refuse it")


def robots_flag(args: argparse.Namespace, scenario: str) -> int | None:
    """--robots checked for `scenario`: an integer in range for a sized scenario (None: its default), None for
    a fixed-size one; UserError (one line) for a bad value or a count given to a scenario of fixed size."""
    text = getattr(args, "robots", None)
    if text is None:
        return None
    try:
        n = int(text)
    except ValueError:
        raise UserError(f"--robots must be an integer, not {text!r}") from None
    if scenario in NAMES:
        try:
            robot_count(scenario, n)
        except Sim2dError:
            raise UserError(robots_error(scenario, n)) from None
    return n


INSECURE_HELP = ("plain TCP: no TLS, no access control, no signatures; without --keys DIR or --insecure the "
                 "command refuses to start")


def security_choice(args: argparse.Namespace, command: str, without: str) -> None:
    """--keys DIR or an explicit --insecure, one of them (UserError, one line naming both, otherwise); --insecure
    is said on stderr with `without`, what the participant then goes without."""
    if args.keys and args.insecure:
        raise UserError("--keys and --insecure exclude each other")
    if not args.keys and not args.insecure:
        raise UserError("give --keys DIR (mutual TLS, access control, signed ledger) or --insecure (plain TCP, "
                        "no authentication)")
    if args.insecure:
        print(f"forestboard {command}: --insecure: plain TCP, no TLS, no access control, {without}",
              file=sys.stderr)


AGENT_GROUP = ("add an agent to the mission as a declared proposal source (lockstep waits for its answer every "
               "epoch; what it said is recorded on the ledger)")


def register_agent_flags(r: argparse.ArgumentParser, what: str = AGENT_GROUP) -> None:
    """--agent, --agent-url, --agent-model, --agent-source (`run`, `fork`), under the group text `what`."""
    a = r.add_argument_group("agent", what)
    a.add_argument("--agent", choices=("scripted", "openai"), metavar="BACKEND",
                   help="scripted (deterministic, seeded with the mission's seed) or openai (any OpenAI-compatible "
                        "chat-completions endpoint at --agent-url)")
    a.add_argument("--agent-url", metavar="URL", help="chat-completions base URL, e.g. http://127.0.0.1:8000/v1")
    a.add_argument("--agent-model", default="default", metavar="M", help="model name sent to the endpoint")
    a.add_argument("--agent-source", default="agent", metavar="NAME", help="the agent's source id (default agent)")


def agent_spec(args: argparse.Namespace) -> AgentSpec | None:
    """The agent --agent adds to the run (None without one); UserError for flags that need another."""
    from forestboard.app.agents import AgentSpec

    if args.agent is None:
        if args.agent_url is not None or args.agent_source != "agent" or args.agent_model != "default":
            raise UserError("--agent-url, --agent-model and --agent-source need --agent scripted|openai")
        return None
    if args.agent == "scripted" and args.agent_url is not None:
        raise UserError("--agent-url is for --agent openai")
    return AgentSpec(backend=args.agent, source=args.agent_source, url=args.agent_url, model=args.agent_model)
