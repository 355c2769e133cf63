"""`forestboard chaos`: a fault campaign — K missions of SCENARIO as real processes in the router layout with
keys, each under its own seeded fault schedule (forestboard.app.chaos), each judged afterwards by the independent
checker. One line per schedule, then a summary; exit 0 when every property held, 1 when one did not.

Files, in --out DIR: `keys/` (made once), `unfaulted.mcap` (the in-process run the lockstep property compares
with), and per schedule `schedule-I/` holding `schedule.json`, `ledger.mcap` and each process's stderr. `--replay
DIR/schedule-I/schedule.json` runs exactly that schedule again."""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from forestboard.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from forestboard.app.chaos.schedule import KINDS

    p = sub.add_parser(
        "chaos",
        help="run missions under seeded fault schedules and check them (a fault campaign)",
        description=(
            "Run --schedules missions of SCENARIO (router layout, keys, every participant behind its own TCP "
            "proxy on loopback), each under a fault schedule drawn from --campaign-seed + its index: kills, "
            "pauses, link cuts, slow and stalled links of robots, the governor and the router, each starting "
            "at a ledger seq between 5% and 75% of the unfaulted mission's length. Each run is "
            "judged from its ledger, its schedule and the exit codes alone. Exit 0 when no property was "
            "violated, 1 otherwise, 2 for bad input."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO", nargs="?", help="scenario name (not with --replay)")
    p.add_argument("--seed", type=int, default=42, help="the missions' scenario seed (default 42)")
    p.add_argument("--campaign-seed", type=int, default=0, metavar="S",
                   help="schedule I is drawn from S + I (default 0)")
    p.add_argument("--schedules", type=int, default=3, metavar="K", help="how many schedules (default 3)")
    p.add_argument("--faults", default=",".join(KINDS), metavar="A,B,...",
                   help=f"the fault kinds to draw from (default {','.join(KINDS)})")
    p.add_argument("--out", default="chaos-out", metavar="DIR", help="where the runs' files go (default chaos-out)")
    p.add_argument("--replay", metavar="FILE", help="run the schedule in FILE (a schedule.json) again")
    p.add_argument("--shrink", action="store_true",
                   help="when a schedule fails, run it again with faults removed one at a time and report the "
                        "smallest schedule that still fails (its file beside the others)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of lines")
    p.set_defaults(handler=_chaos)


def _schedules(args: argparse.Namespace, robots: tuple[str, ...]) -> Callable[[int], list[Any]]:
    """The schedules to run, checked now (UserError), made from the unfaulted run's ledger length later."""
    from forestboard.app.chaos.schedule import KINDS, generate_schedule, read_schedule

    if args.replay:
        try:
            replayed = [read_schedule(Path(args.replay))]
        except ValueError as err:
            raise UserError(str(err)) from None
        return lambda _events: replayed
    kinds = tuple(k for k in args.faults.split(",") if k)
    unknown = sorted(set(kinds) - set(KINDS))
    if unknown or not kinds:
        raise UserError(f"--faults: unknown kinds {unknown}; known: {', '.join(KINDS)}")
    if args.schedules < 1:
        raise UserError(f"--schedules must be at least 1, not {args.schedules}")
    return lambda events: [generate_schedule(args.scenario, args.seed, args.campaign_seed + i, robots, kinds,
                                             events) for i in range(args.schedules)]


def _target(args: argparse.Namespace) -> tuple[str, int]:
    if args.replay:
        data = json.loads(Path(args.replay).read_text()) if Path(args.replay).is_file() else None
        if not isinstance(data, dict) or "scenario" not in data:
            raise UserError(f"--replay {args.replay}: not a schedule file")
        return str(data["scenario"]), int(data["seed"])
    if not args.scenario:
        raise UserError("name a SCENARIO (or --replay FILE)")
    return args.scenario, args.seed


def _chaos(args: argparse.Namespace) -> int:
    from forestboard.app.chaos.campaign import make_keys, run_schedule
    from forestboard.app.chaos.checker import PROPERTIES, check, ledger_hashes
    from forestboard.app.mission import scenario_or_error
    from forestboard.app.session import run_mission

    scenario, seed = _target(args)
    robots = tuple(sorted(r.id for r in scenario_or_error(scenario, seed, 0.0).robots))
    make_schedules = _schedules(args, robots)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    keys = out / "keys"
    if not (keys / "manifest.json").is_file():
        make_keys(keys, scenario, seed)
    base = out / "unfaulted.mcap"
    base.unlink(missing_ok=True)
    t0 = time.monotonic()
    run_mission(scenario, seed, "ours", ledger=base)
    unfaulted = ledger_hashes(base)
    schedules = make_schedules(len(unfaulted))
    rows: list[dict[str, Any]] = []

    def judge(sch: Any, where: Path) -> tuple[Any, Any]:
        outcome = run_schedule(sch, keys, where, robots, bound_s=120.0 + sch.total_s())
        return outcome, check(sch, sch.schedule_seed, outcome, keys, unfaulted)

    for sch in schedules:
        outcome, verdict = judge(sch, out / f"schedule-{sch.schedule_seed}")
        rows.append(_row(sch, outcome, verdict))
        if verdict.violations and args.shrink:
            rows[-1]["shrunk"] = [f.describe() for f in _shrink(sch, judge, out).faults]
        if not args.json:
            print(_line(rows[-1]), flush=True)
    summary = _summary(rows, PROPERTIES, time.monotonic() - t0)
    if args.json:
        print(json.dumps({"schedules": rows, "summary": summary}))
    else:
        for line in _summary_lines(summary):
            print(line)
    return 0 if not summary["violations"] else 1


def _shrink(sch: Any, judge: Any, out: Path) -> Any:
    """The smallest schedule that still fails, by removing one fault at a time (delta debugging, one step)."""
    import dataclasses

    tries = 0
    while len(sch.faults) > 1:
        for i in range(len(sch.faults)):
            tries += 1
            smaller = dataclasses.replace(sch, faults=sch.faults[:i] + sch.faults[i + 1:])
            _outcome, verdict = judge(smaller, out / f"schedule-{sch.schedule_seed}-shrink-{tries}")
            if verdict.violations:
                sch = smaller
                break
        else:
            break
    return sch


def _row(sch: Any, outcome: Any, verdict: Any) -> dict[str, Any]:
    m = verdict.metrics
    return {"schedule": sch.schedule_seed, "faults": [f.describe() for f in sch.faults],
            "kinds": [f.kind for f in sch.faults], "applied": outcome.faults_applied,
            "completed": m.get("completed"),
            "executable": m.get("executable_nodes"), "lost": verdict.lost, "hung": outcome.hung,
            "wall_s": round(outcome.wall_s, 1), "robots_exit_s": outcome.robots_exit_s,
            "violations": [v.line() for v in verdict.violations],
            "failed_properties": sorted({v.prop for v in verdict.violations})}


def _line(r: dict[str, Any]) -> str:
    verdict = "ok" if not r["violations"] else f"{len(r['violations'])} violation(s): " + "; ".join(r["violations"])
    lost = ",".join(r["lost"]) or "-"
    if "shrunk" in r:
        verdict += f"  (smallest failing: {'; '.join(r['shrunk'])})"
    return (f"schedule {r['schedule']:3d}  completed {r['completed']}/{r['executable']}  lost {lost:8s}  "
            f"wall {r['wall_s']:6.1f} s  faults {r['applied']}/{len(r['faults'])} applied  "
            f"[{'; '.join(r['faults'])}]  {verdict}")


def _summary(rows: list[dict[str, Any]], properties: tuple[str, ...], wall: float) -> dict[str, Any]:
    kinds = Counter(k for r in rows for k in r["kinds"])
    applied = sum(r["applied"] for r in rows)
    failed = Counter(p for r in rows for p in r["failed_properties"])
    return {"schedules": len(rows), "faults_by_kind": dict(sorted(kinds.items())), "faults_applied": applied,
            "properties_held": {p: len(rows) - failed.get(p, 0) for p in properties},
            "violations": sum(len(r["violations"]) for r in rows), "wall_s": round(wall, 1)}


def _summary_lines(s: dict[str, Any]) -> list[str]:
    held = "  ".join(f"{p} {n}/{s['schedules']}" for p, n in s["properties_held"].items())
    kinds = ", ".join(f"{k} {n}" for k, n in s["faults_by_kind"].items())
    return [f"schedules   {s['schedules']} in {s['wall_s']} s",
            f"faults      {kinds} ({s['faults_applied']} applied before their mission ended)", f"held        {held}",
            f"violations  {s['violations']}"]
