"""`forestboard bench`: run a grid of missions (scenario × method × seed) in parallel worker processes, audit each
ledger, and write runs.csv, runs.json, the paper's tables (tables.md) and plots (*.png) into one output folder.
`--json` prints the per-cell means and the paper's claims checked over the grid (forestboard.evaluation.claims)."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time
from pathlib import Path

from forestboard.commands.flags import register_robots_flag, robots_flag
from forestboard.errors import UserError
from forestboard.evaluation import aggregate
from forestboard.evaluation import grid as bench
from forestboard.evaluation.cluster import DEFAULT_RETRIES
from forestboard.evaluation.runner import done_rows, prepare_out, run_grid, write_outputs


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    b = sub.add_parser(
        "bench",
        help="run an evaluation grid and write the paper's tables and plots",
        description=(
            "Run every (scenario, method, seed) of the grid as one mission with in-process peers, each a task on a "
            "Dask cluster (an embedded LocalCluster of --jobs workers, or --scheduler ADDRESS) with its own ledger, "
            "audit it, and write OUT/ledgers/, OUT/runs.csv, OUT/runs.json, OUT/tables.md (the paper's Tables 3-6 "
            "for the cells present) and OUT/*.png. Each job's ledger and row land in OUT as it finishes; a job "
            "whose ledger and row already exist in OUT is not run again, so re-running the same command resumes "
            "an interrupted grid. A job that fails is retried --retries times and then recorded as a failed row "
            "with its error; a worker that dies has its job rescheduled; the others go on."
        ),
    )
    b.add_argument("--scenarios", metavar="LIST", help="comma-separated scenarios (default factory)")
    b.add_argument("--methods", metavar="LIST", help="comma-separated methods (default: every registered method)")
    b.add_argument("--seeds", metavar="SEEDS", help="a range 42-71, a list 42,43, or both (default 42)")
    b.add_argument("--stress", metavar="LIST", help="comma-separated stress levels in [0, 1], e.g. 0,0.25,0.5,0.75,1 "
                                                    "(default 0); a cell at stress s != 0 is named <scenario>@<s>")
    b.add_argument("--hazards", metavar="LIST", help="comma-separated hazard modes: declared (the site schedule is "
                                                     "declared with the mission, default) and/or sensed (robots "
                                                     "report hazards; cells named <scenario>:sensed)")
    register_robots_flag(b)
    b.add_argument("--peers", choices=("inproc",), default="inproc",
                   help="robot peers as threads in the job's process, the only choice: every bench job runs its "
                        "peers in-process (`forestboard run --peers processes` runs one mission with processes)")
    b.add_argument("--jobs", type=int, default=None, metavar="N",
                   help="workers of the embedded Dask LocalCluster (default: the CPU count); ignored with --scheduler")
    b.add_argument("--scheduler", metavar="ADDRESS",
                   help="run the grid on an external Dask cluster: its scheduler's address (tcp://host:8786) or a "
                        "scheduler file; workers on other hosts need forestboard installed, not a shared folder "
                        "(each job's ledger and row come back to OUT)")
    b.add_argument("--retries", type=int, default=DEFAULT_RETRIES, metavar="N",
                   help=f"re-run a job that fails up to N times before recording it failed (default {DEFAULT_RETRIES})")
    b.add_argument("--timeout", type=float, default=None, metavar="SECONDS",
                   help="per-job timeout: a job running longer is killed and recorded failed (default: none)")
    b.add_argument("--gate", metavar="LIST",
                   help="the baselines' gate settings: interval (the proposal's whole predicted interval, default), "
                        "instant (the state at the proposal's tick only), none (allocator output unchecked); each "
                        "baseline of the grid runs under each setting, as <baseline>-gate-<setting> beyond interval")
    b.add_argument("--out", default="bench-out", metavar="DIR", help="output folder (default bench-out)")
    b.add_argument("--preset", metavar="NAME", help=f"a named grid: {', '.join(bench.PRESETS)} (replaces "
                                                    "--scenarios/--methods/--seeds/--stress/--hazards; "
                                                    "stress-quick is a factory stress sweep of about two minutes on 2 workers)")
    b.add_argument("--json", action="store_true", help="print a summary as JSON: cell -> method -> means "
                   "(decision_time_s and proposal_time_s among them) and n, and under \"claims\" the paper's "
                   "claims checked over the grid (id, claim, verdict, numbers)")
    b.add_argument("--results", metavar="FILE", help="also write a results page (Markdown) comparing to the paper; "
                                                     "its plots are copied to img/results/ beside FILE")
    b.add_argument("--no-run", action="store_true",
                   help="run nothing: write the outputs from the jobs of the grid already done in OUT (the rest are "
                        "listed as not run)")
    b.add_argument("--quiet", action="store_true", help="no progress lines")
    b.set_defaults(handler=_bench)


def _split(text: str, flag: str) -> list[str]:
    items = [x.strip() for x in text.split(",") if x.strip()]
    if not items:
        raise UserError(f"{flag}: empty list")
    return list(dict.fromkeys(items))


def grid_from_args(args: argparse.Namespace, known_methods: list[str], known_scenarios: tuple[str, ...]) -> list[bench.Job]:
    if args.preset:
        if args.scenarios or args.methods or args.seeds or args.stress or args.hazards or args.robots:
            raise UserError("--preset replaces --scenarios, --methods, --seeds, --stress, --hazards and --robots; "
                            "give one or the other")
        jobs, missing = bench.preset_grid(args.preset, known_methods)
        if missing:
            print(f"bench: preset {args.preset}: methods not registered, left out: {', '.join(missing)}",
                  file=sys.stderr)
        return with_gates(jobs, args.gate)
    scenarios = _split(args.scenarios or "factory", "--scenarios")
    for s in scenarios:
        if s not in known_scenarios:
            raise UserError(f"--scenarios: unknown scenario {s!r} (known: {', '.join(known_scenarios)})")
    methods = _split(args.methods, "--methods") if args.methods else sorted(known_methods, key=bench.method_sort_key)
    from forestboard.app.methods import split_gate

    for m in methods:
        if m not in known_methods and split_gate(m)[1] == "interval":
            raise UserError(f"--methods: unknown method {m!r} (known: {', '.join(sorted(known_methods))})")
    seeds = bench.parse_seeds(args.seeds or "42")
    stresses = bench.parse_stresses(args.stress or "0")
    modes = bench.parse_hazards(args.hazards or "declared")
    robots = [robots_flag(args, s) for s in scenarios][0]  # every scenario of the grid checked: one line for a fixed one
    return with_gates([bench.Job(s, m, seed, x, h, robots) for s in scenarios for m in methods for seed in seeds
                       for x in stresses for h in modes], args.gate)


def with_gates(jobs: list[bench.Job], text: str | None) -> list[bench.Job]:
    """`jobs` with each baseline's job under every gate setting of `text` ('interval,instant,none')."""
    from forestboard.app.methods import BASELINES, GATE_SETTINGS, gate_variant

    settings = _split(text or "interval", "--gate")
    bad = [g for g in settings if g not in GATE_SETTINGS]
    if bad:
        raise UserError(f"--gate: unknown setting {bad[0]!r} (the settings are {', '.join(GATE_SETTINGS)})")
    out = []
    for j in jobs:
        names = [gate_variant(j.method, g) for g in settings] if j.method in BASELINES else [j.method]
        out += [dataclasses.replace(j, method=n) for n in names]
    return bench.order_jobs(set(out))


def _command(args: argparse.Namespace, out: str | None = None) -> str:
    """The command line that regenerates this grid (`out` stands in for the --out folder when given)."""
    parts = ["forestboard", "bench"]
    if args.preset:
        parts += ["--preset", args.preset]
    for flag in ("scenarios", "methods", "seeds", "stress", "hazards", "gate", "robots"):
        if getattr(args, flag):
            parts += [f"--{flag}", getattr(args, flag)]
    if args.jobs and not args.scheduler:
        parts += ["--jobs", str(args.jobs)]
    if args.scheduler:
        parts += ["--scheduler", "<address>"]
    parts += ["--out", out or args.out]
    if args.results:
        parts += ["--results", _relative(args.results)]
    if args.no_run:
        parts.append("--no-run")
    return " ".join(parts)


def _relative(path: str) -> str:
    """`path` as a relative path when it is under the working folder, else a placeholder (no machine paths)."""
    p = Path(path)
    if not p.is_absolute():
        return path
    try:
        return str(p.relative_to(Path.cwd()))
    except ValueError:
        return "<file>"


def _bench(args: argparse.Namespace) -> int:
    from forestboard.app.methods import METHODS
    from sim2d import NAMES

    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, not {args.jobs}")
    if args.retries < 0:
        raise UserError(f"--retries must be 0 or more, not {args.retries}")
    if args.timeout is not None and not args.timeout > 0:
        raise UserError(f"--timeout must be a positive number of seconds, not {args.timeout:g}")
    jobs = grid_from_args(args, list(METHODS), tuple(NAMES))
    if not jobs:
        raise UserError("the grid is empty")
    out = Path(args.out)
    prepare_out(out)
    if args.results:
        results = Path(args.results)
        if results.parent and not results.parent.exists():
            raise UserError(f"--results {results}: folder {results.parent} does not exist")
    workers = args.jobs or os.cpu_count() or 1
    if args.scheduler:
        workers = 0  # the external cluster's (the results page says so)
    t0 = time.monotonic()
    if args.no_run:
        rows, not_run = done_rows(jobs, out)
        if not rows:
            raise UserError(f"--no-run: no job of the grid is done in {out}")
        if not_run:
            print(f"bench: --no-run: {len(not_run)} of {len(jobs)} jobs of the grid are not done and left out",
                  file=sys.stderr)
    else:
        rows, not_run = run_grid(jobs, out, max(workers, 1), quiet=args.quiet, scheduler=args.scheduler,
                                 retries=args.retries, timeout=args.timeout), []
    pngs = write_outputs(rows, out)
    if args.results:
        from forestboard.evaluation.results import write_results_page

        write_results_page(Path(args.results), rows, pngs, command=_command(args, out="<dir>"), workers=workers, not_run=not_run,
                           wall_s=time.monotonic() - t0)
    failed = sum(1 for r in rows if r.get("status") != "ok")
    if args.json:
        from forestboard.evaluation.claims import claims

        print(json.dumps({**aggregate.summary(rows), "claims": claims(rows)}, indent=1))
    elif not args.quiet:
        print(f"bench: {len(rows) - failed} ok, {failed} failed; wrote {out}/runs.csv, runs.json, tables.md and "
              f"{len(pngs)} plot(s)", file=sys.stderr)
    return 1 if failed else 0
