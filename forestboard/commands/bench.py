"""`forestboard bench`: run a grid of missions (scenario × method × seed) in parallel worker processes, audit each
ledger, and write runs.csv, runs.json, the paper's tables (tables.md) and plots (*.png) into one output folder.
`--json` prints the per-cell means and the paper's claims checked over the grid (forestboard.evaluation.claims)."""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import json
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from forestboard.evaluation import grid as bench
from forestboard.errors import UserError
from forestboard.runtime import tune_gc


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    b = sub.add_parser(
        "bench",
        help="run an evaluation grid and write the paper's tables and plots",
        description=(
            "Run every (scenario, method, seed) of the grid as one mission with in-process peers, each in a worker "
            "process with its own ledger under OUT/ledgers/, audit it, and write OUT/runs.csv, OUT/runs.json, "
            "OUT/tables.md (the paper's Tables 3-6 for the cells present) and OUT/*.png. A job whose ledger and row "
            "already exist in OUT is not run again, so re-running the same command resumes an interrupted grid. "
            "A job that fails is recorded as a failed row with its error; the others go on."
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
    b.add_argument("--peers", choices=("inproc", "processes"), default="inproc",
                   help="robot peers as threads in the job's process (default); processes is not supported by bench")
    b.add_argument("--jobs", type=int, default=None, metavar="N", help="worker processes (default: the CPU count)")
    b.add_argument("--out", default="bench-out", metavar="DIR", help="output folder (default bench-out)")
    b.add_argument("--preset", metavar="NAME", help=f"a named grid: {', '.join(bench.PRESETS)} (replaces "
                                                    "--scenarios/--methods/--seeds/--stress/--hazards; "
                                                    "stress-quick is a one-minute factory stress sweep)")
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
        if args.scenarios or args.methods or args.seeds or args.stress or args.hazards:
            raise UserError("--preset replaces --scenarios, --methods, --seeds, --stress and --hazards; give one or "
                            "the other")
        jobs, missing = bench.preset_grid(args.preset, known_methods)
        if missing:
            print(f"bench: preset {args.preset}: methods not registered, left out: {', '.join(missing)}",
                  file=sys.stderr)
        return jobs
    scenarios = _split(args.scenarios or "factory", "--scenarios")
    for s in scenarios:
        if s not in known_scenarios:
            raise UserError(f"--scenarios: unknown scenario {s!r} (known: {', '.join(known_scenarios)})")
    methods = _split(args.methods, "--methods") if args.methods else sorted(known_methods, key=bench.method_sort_key)
    for m in methods:
        if m not in known_methods:
            raise UserError(f"--methods: unknown method {m!r} (known: {', '.join(sorted(known_methods))})")
    seeds = bench.parse_seeds(args.seeds or "42")
    stresses = bench.parse_stresses(args.stress or "0")
    modes = bench.parse_hazards(args.hazards or "declared")
    return bench.order_jobs(bench.Job(s, m, seed, x, h) for s in scenarios for m in methods for seed in seeds
                            for x in stresses for h in modes)


def _prepare_out(out: Path) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "ledgers").mkdir(exist_ok=True)
        (out / "rows").mkdir(exist_ok=True)
        probe = out / ".bench-write-probe"
        probe.write_text("")
        probe.unlink()
    except OSError as err:
        raise UserError(f"--out {out}: not writable ({err.strerror or err})") from None


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else f"{s // 60}:{s % 60:02d}"


def _row_brief(r: dict[str, Any]) -> str:
    head = f"{bench.row_cell(r)} s{r['seed']} {r['method']}"
    if r.get("status") != "ok":
        return f"{head}: FAILED {r.get('error', '')}"
    dt, pt = r.get("decision_time_s") or 0.0, r.get("proposal_time_s") or 0.0
    return (f"{head}: raw {r.get('raw_completion', 0):.3f} safe {r.get('safe_completion', 0):.3f} "
            f"inv {r.get('invalid', 0)} lock {r.get('lock_violations', 0)} dup {r.get('duplicates', 0)} "
            f"decide {dt:.2f}s propose {pt:.2f}s wall {r.get('wall_s', 0):.1f}s")


def run_grid(jobs: list[bench.Job], out: Path, workers: int, quiet: bool = False) -> list[dict[str, Any]]:
    """Run the jobs not already done in `out`; return one row per job, in grid order."""
    rows: dict[bench.Job, dict[str, Any]] = {}
    todo: list[bench.Job] = []
    for j in jobs:
        done = bench.load_done_row(out, j)
        if done is not None:
            rows[j] = done
        else:
            todo.append(j)
    total = len(jobs)
    if rows:
        print(f"bench: {len(rows)} of {total} jobs already done in {out}, skipping them (resume)", file=sys.stderr)
    t0 = time.monotonic()
    finished = 0
    attempts: dict[bench.Job, int] = {}
    ctx = multiprocessing.get_context("spawn")
    pending = list(todo)
    while pending:
        with cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(pending))), mp_context=ctx,
                                    initializer=tune_gc) as pool, _workers_end_with(pool):
            futures = {pool.submit(bench.run_job, j, str(out)): j for j in pending}
            pending = []
            broken = False
            for fut in cf.as_completed(futures):
                j = futures[fut]
                try:
                    row = fut.result()
                except cf.process.BrokenProcessPool:
                    broken = True
                    attempts[j] = attempts.get(j, 0) + 1
                    if attempts[j] >= 2:
                        row = {**j.row(), "status": "failed", "error": "worker process died while running this job"}
                        bench.write_row(out, j, row)
                    else:
                        pending.append(j)
                        continue
                except Exception as err:  # noqa: BLE001
                    row = {**j.row(), "status": "failed",
                           "error": f"{type(err).__name__}: {' '.join(str(err).split())}"[:300]}
                    bench.write_row(out, j, row)
                rows[j] = row
                finished += 1
                if not quiet:
                    el = time.monotonic() - t0
                    eta = el / finished * (len(todo) - finished)
                    print(f"[{len(rows):4d}/{total}] {_fmt_s(el)} elapsed, ETA {_fmt_s(eta)}  {_row_brief(row)}",
                          file=sys.stderr, flush=True)
            if broken and not quiet:
                print(f"bench: a worker process died; re-running {len(pending)} unfinished job(s)", file=sys.stderr)
    if todo and not quiet:
        print(f"bench: ran {len(todo)} job(s) in {_fmt_s(time.monotonic() - t0)} with {workers} worker(s)",
              file=sys.stderr)
    return [rows[j] for j in jobs]


@contextlib.contextmanager
def _workers_end_with(pool: cf.ProcessPoolExecutor) -> Iterator[None]:
    """Ctrl-C or SIGTERM ends the grid at once: the workers are terminated (not left running jobs nobody will
    collect), and the jobs they were running are re-run by the next invocation (their partial ledgers are cleared)."""
    previous = signal.getsignal(signal.SIGTERM)
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        yield
    except KeyboardInterrupt:
        for proc in list(getattr(pool, "_processes", {}).values()):  # the executor has no public way to kill
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, previous)


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


def write_outputs(rows: list[dict[str, Any]], out: Path) -> list[Path]:
    from forestboard.evaluation import plots
    from forestboard.evaluation.tables import tables_markdown

    bench.write_csv(out / "runs.csv", rows)
    bench.write_json(out / "runs.json", rows)
    (out / "tables.md").write_text(tables_markdown(rows))
    return plots.write_plots(rows, out)


def _command(args: argparse.Namespace, out: str | None = None) -> str:
    """The command line that regenerates this grid (`out` stands in for the --out folder when given)."""
    parts = ["forestboard", "bench"]
    if args.preset:
        parts += ["--preset", args.preset]
    for flag in ("scenarios", "methods", "seeds", "stress", "hazards"):
        if getattr(args, flag):
            parts += [f"--{flag}", getattr(args, flag)]
    if args.jobs:
        parts += ["--jobs", str(args.jobs)]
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

    if args.peers != "inproc":
        raise UserError("--peers processes is not supported by bench (each job runs its peers in-process)")
    if args.jobs is not None and args.jobs < 1:
        raise UserError(f"--jobs must be at least 1, not {args.jobs}")
    jobs = grid_from_args(args, list(METHODS), tuple(NAMES))
    if not jobs:
        raise UserError("the grid is empty")
    out = Path(args.out)
    _prepare_out(out)
    if args.results:
        results = Path(args.results)
        if results.parent and not results.parent.exists():
            raise UserError(f"--results {results}: folder {results.parent} does not exist")
    workers = args.jobs or os.cpu_count() or 1
    t0 = time.monotonic()
    if args.no_run:
        done = {j: bench.load_done_row(out, j) for j in jobs}
        rows = [r for r in done.values() if r is not None]
        not_run = [j for j, r in done.items() if r is None]
        if not rows:
            raise UserError(f"--no-run: no job of the grid is done in {out}")
        if not_run:
            print(f"bench: --no-run: {len(not_run)} of {len(jobs)} jobs of the grid are not done and left out",
                  file=sys.stderr)
    else:
        rows, not_run = run_grid(jobs, out, workers, quiet=args.quiet), []
    pngs = write_outputs(rows, out)
    if args.results:
        from forestboard.evaluation.results import write_results_page

        write_results_page(Path(args.results), rows, pngs, command=_command(args, out="<dir>"), workers=workers, not_run=not_run,
                           wall_s=time.monotonic() - t0)
    failed = sum(1 for r in rows if r.get("status") != "ok")
    if args.json:
        from forestboard.evaluation.claims import claims

        print(json.dumps({**bench.summary(rows), "claims": claims(rows)}, indent=1))
    elif not args.quiet:
        print(f"bench: {len(rows) - failed} ok, {failed} failed; wrote {out}/runs.csv, runs.json, tables.md and "
              f"{len(pngs)} plot(s)", file=sys.stderr)
    return 1 if failed else 0
