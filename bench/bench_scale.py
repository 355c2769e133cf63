"""How the governor's decision time grows with the fleet: the warehouse scenario at several robot counts.

Run: ``.venv/bin/python bench/bench_scale.py [--robots 25,50,100,200] [--peers inproc|processes] [--seed 42]
[--method ours] [--timeout 3600] [--png docs/img/scale.png] [--keep DIR]``.

Each size is one mission (`forestboard run warehouse --robots N --peers P`, through `run_mission` as the CLI
runs it) in a fresh process, so one size's memory never carries into the next. Clock: the decision cycle adds up
clock differences around its own work; `--clock cpu` (default) reads the governor thread's CPU time
(`time.thread_time`, as bench/bench_decision.py does), so a shared machine that preempts the governor does not
inflate the numbers; `--clock wall` is the wall-clock `forestboard run` records. Printed per size:

- epochs (the audit's count, from the run's summary) and candidates evaluated per epoch (the cycle's count, from
  the run sidecar `<ledger>.run.json`);
- decision time per epoch, p50 and p99 over the mission's epochs (the sidecar's `epoch_decision_s`: the governor's
  own work in each epoch's open and close, proposal generation, physics and transport excluded), and the whole
  mission's decision time (the sidecar's `decision_time_s`, the sum of the same times);
- peak resident memory of the process that runs the governor (`ru_maxrss` of the `forestboard run` process from
  `os.wait4`; with `--peers inproc` the robots' threads live in it too) and, with `--peers processes`, of each
  robot process (its `VmHWM`, read from /proc while it runs: median and largest);
- ledger bytes per epoch (the ledger file's size over the epochs).

Then the growth exponent: the least-squares slope of log(p50 decision time per epoch) over log(robots) (and the
same for p99 and for the whole mission), and the plot (log-log, fitted lines, exponents in the legend) written to
`--png`. A size that fails or runs past `--timeout` is reported as such (its process group is ended) and left out
of the fit; the sizes that did finish are still printed and plotted."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import scale_child  # bench/scale_child.py: one size, in the child process

ROOT = Path(__file__).resolve().parent.parent


def percentile(values: list[float], q: float) -> float:
    """The q-th percentile (0..100) by linear interpolation between closest ranks."""
    xs = sorted(values)
    if not xs:
        return math.nan
    pos = (len(xs) - 1) * q / 100.0
    lo, hi = math.floor(pos), math.ceil(pos)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


def slope(xs: list[float], ys: list[float]) -> float:
    """Least-squares slope of log(y) over log(x) (NaN for fewer than two points)."""
    if len(xs) < 2:
        return math.nan
    lx, ly = [math.log(x) for x in xs], [math.log(y) for y in ys]
    mx, my = statistics.fmean(lx), statistics.fmean(ly)
    den = sum((a - mx) ** 2 for a in lx)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly, strict=True)) / den if den else math.nan


def _children(pid: int) -> list[int]:
    """The pids whose parent is `pid` (Linux /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


def _hwm_kb(pid: int) -> int | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _watch_peers(pid: int, peaks: dict[int, int], stop: threading.Event) -> None:
    """Record the peak RSS (VmHWM, kB) of every child of `pid` every half second until `stop`."""
    while not stop.wait(0.5):
        for child in _children(pid):
            kb = _hwm_kb(child)
            if kb is not None:
                peaks[child] = max(peaks.get(child, 0), kb)


def run_size(n: int, args: argparse.Namespace, directory: Path) -> dict[str, Any]:
    """One mission at `n` robots: its numbers, or {"robots": n, "error": ...}."""
    ledger = directory / f"warehouse-n{n}-s{args.seed}-{args.method}-{args.peers}.mcap"
    cmd = [sys.executable, __file__, "--one", str(n), "--seed", str(args.seed), "--method", args.method,
           "--peers", args.peers, "--clock", args.clock, "--ledger", str(ledger)] + (["--profile"] if args.profile else [])
    out_path = directory / f"n{n}.out"
    t0 = time.monotonic()
    with open(out_path, "w") as out, open(directory / f"n{n}.err", "w") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=ROOT, start_new_session=True)
        peaks: dict[int, int] = {}
        stop = threading.Event()
        watcher = threading.Thread(target=_watch_peers, args=(proc.pid, peaks, stop), daemon=True)
        if args.peers == "processes":
            watcher.start()
        timed_out = threading.Event()

        def end() -> None:
            timed_out.set()
            os.killpg(proc.pid, signal.SIGTERM)  # the run and the robot processes it started, nothing else

        timer = threading.Timer(args.timeout, end)
        timer.start()
        try:
            _, status, usage = os.wait4(proc.pid, 0)
        finally:
            timer.cancel()
            stop.set()
    proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.monotonic() - t0
    if proc.returncode != 0:
        why = f"timed out (--timeout {args.timeout:g})" if timed_out.is_set() else f"exit {proc.returncode}"
        tail = (directory / f"n{n}.err").read_text()[-300:].strip().replace("\n", " | ")
        row = {"robots": n, "error": f"{why} after {wall:.0f} s: {tail}"}
        partial = Path(f"{ledger}.partial.json")
        if partial.exists():  # the epochs it did decide, for the report (never for the fit)
            done = json.loads(partial.read_text())
            times = [float(t) for t in done["epoch_decision_s"]]
            row.update(partial_epochs=len(times), partial_p50_ms=1e3 * percentile(times, 50),
                       partial_p99_ms=1e3 * percentile(times, 99), partial_decision_s=float(done["decision_time_s"]),
                       partial_candidates_per_epoch=done["candidates"] / max(1, len(times)),
                       governor_peak_mb=usage.ru_maxrss / 1024.0)
        return row
    summary = json.loads(out_path.read_text())
    side = json.loads(Path(f"{ledger}.run.json").read_text())
    per_epoch = [float(t) for t in side["epoch_decision_s"]]
    epochs = int(summary["metrics"]["epochs"])
    row: dict[str, Any] = {
        "robots": n, "epochs": epochs, "events": summary["events"], "head_hash": summary["head_hash"],
        "candidates_per_epoch": side["stats"]["candidates"] / max(1, len(per_epoch)),
        "p50_ms": 1e3 * percentile(per_epoch, 50), "p99_ms": 1e3 * percentile(per_epoch, 99),
        "decision_s": float(side["decision_time_s"]), "wall_s": wall,
        "governor_peak_mb": usage.ru_maxrss / 1024.0,
        "ledger_bytes_per_epoch": ledger.stat().st_size / max(1, epochs),
        "completion": summary["metrics"]["safe_completion"], "invalid_knowable": summary["metrics"]["invalid_knowable"],
    }
    if peaks:
        mb = [kb / 1024.0 for kb in peaks.values()]
        row.update(peer_processes=len(mb), peer_peak_mb_median=statistics.median(mb), peer_peak_mb_max=max(mb),
                   all_peak_mb=row["governor_peak_mb"] + sum(mb))
    return row


def plot(rows: list[dict[str, Any]], path: Path, fits: dict[str, float], peers: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    xs = [float(r["robots"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for key, label, style in (("p50_ms", "p50 per epoch", "o-"), ("p99_ms", "p99 per epoch", "s-")):
        ys = [float(r[key]) for r in rows]
        ax.plot(xs, ys, style, label=f"{label} (exponent {fits[key]:.2f})")
        if len(xs) >= 2 and not math.isnan(fits[key]):
            k = fits[key]
            c = math.exp(statistics.fmean(math.log(y) - k * math.log(x) for x, y in zip(xs, ys, strict=True)))
            ax.plot(xs, [c * x ** k for x in xs], ":", color=ax.lines[-1].get_color(), linewidth=1)
    ax.axhline(50, color="grey", linewidth=0.8, linestyle="--")
    ax.axhline(200, color="grey", linewidth=0.8, linestyle="-.")
    ax.text(xs[0], 50, " target p50 50 ms", va="bottom", fontsize=8, color="grey")
    ax.text(xs[0], 200, " target p99 200 ms", va="bottom", fontsize=8, color="grey")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(xs, [str(int(x)) for x in xs])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.set_xlabel("robots (warehouse scenario)")
    ax.set_ylabel("governor decision time per epoch (ms)")
    ax.set_title(f"decision time per epoch vs fleet size ({peers} peers)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu",
                    help="decision clock: the governor thread's CPU time (default) or wall-clock")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)  # a child: one size
    ap.add_argument("--ledger", help=argparse.SUPPRESS)
    ap.add_argument("--profile", action="store_true",
                    help="profile the governor thread of each size (cProfile: slower; the profile goes to the "
                         "size's .err file in --keep DIR) and print where its decision time goes")
    ap.add_argument("--robots", default="25,50,100,200", help="comma-separated robot counts (default 25,50,100,200)")
    ap.add_argument("--peers", choices=("inproc", "processes"), default="inproc")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--method", default="ours")
    ap.add_argument("--timeout", type=float, default=3600.0, help="seconds allowed per size (default 3600)")
    ap.add_argument("--png", default=str(ROOT / "docs" / "img" / "scale.png"), help="the plot to write")
    ap.add_argument("--json", metavar="FILE", help="also write the rows as JSON to FILE")
    ap.add_argument("--keep", metavar="DIR", help="keep the ledgers in DIR (default: a temporary folder)")
    ap.add_argument("--window", type=int, metavar="K",
                    help="with --merge: also every size over its first K epochs only, from the sidecars in the "
                         "--keep folders (comma-separated), and the exponent over those")
    ap.add_argument("--merge", metavar="A.json,B.json",
                    help="run nothing: report and plot the rows of earlier --json files together (sizes run apart, "
                         "e.g. at the same time; they must share the clock and the peers)")
    args = ap.parse_args()
    if args.one is not None:
        return scale_child.one(args)
    if args.merge:
        return merge(args, ap)
    try:
        sizes = sorted({int(x) for x in args.robots.split(",") if x.strip()})
    except ValueError:
        ap.error(f"--robots: not a list of integers: {args.robots!r}")
    if not sizes:
        ap.error("--robots: empty list")
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory(prefix="bench-scale-") as tmp:
        directory = Path(args.keep) if args.keep else Path(tmp)
        directory.mkdir(parents=True, exist_ok=True)
        taken = [p.name for p in directory.glob("warehouse-n*.mcap")]
        if args.keep and taken:
            ap.error(f"--keep {args.keep}: holds ledgers already ({taken[0]}...); choose an empty folder")
        for n in sizes:
            print(f"bench_scale: warehouse --robots {n} --peers {args.peers} ...", file=sys.stderr, flush=True)
            rows.append(run_size(n, args, directory))
            _print_row(rows[-1])
    return report(rows, args.clock, args.peers, args)


def merge(args: argparse.Namespace, ap: argparse.ArgumentParser) -> int:
    """`--merge`: the rows of earlier runs reported together."""
    rows: list[dict[str, Any]] = []
    kinds = set()
    for name in (x for x in args.merge.split(",") if x.strip()):
        try:
            saved = json.loads(Path(name).read_text())
        except (OSError, ValueError) as err:
            ap.error(f"--merge: {name}: {err}")
        kinds.add((saved.get("clock", args.clock), saved.get("peers", args.peers)))  # older files: the flags
        rows += saved["rows"]
    if len(kinds) != 1:
        ap.error(f"--merge: the files differ in clock or peers: {sorted(map(str, kinds))}")
    clock, peers = kinds.pop()
    best: dict[int, dict[str, Any]] = {}  # per size: a finished row, else the failure that got furthest
    for r in rows:
        n, have = int(r["robots"]), best.get(int(r["robots"]))
        if have is None or ("error" in have and ("error" not in r or r.get("partial_epochs", 0) > have.get(
                "partial_epochs", 0))):
            best[n] = r
    rows = [best[n] for n in sorted(best)]
    for r in rows:
        _print_row(r)
    if args.window:
        window(rows, args)
    return report(rows, str(clock), str(peers), args)


def window(rows: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """`--window K`: every size over its first K epochs only (a size that ran past --timeout reports only the
    epochs it did, which are the mission's lighter first ones; this compares like with like), from the sidecars
    (`<ledger>.run.json`, or the partial record) found in the --keep folders; the exponent over the sizes that
    reach K epochs."""
    found: dict[int, list[float]] = {}
    for folder in (Path(x) for x in (args.keep or "").split(",") if x.strip()):
        for r in rows:
            base = folder / f"warehouse-n{r['robots']}-s{args.seed}-{args.method}-{args.peers}.mcap"
            for side in (Path(f"{base}.run.json"), Path(f"{base}.partial.json")):
                if side.exists() and int(r["robots"]) not in found:
                    found[int(r["robots"])] = [float(t) for t in json.loads(side.read_text())["epoch_decision_s"]]
    k = args.window
    sizes = sorted(n for n, times in found.items() if len(times) >= k)
    print(f"first {k} epochs of each mission:")
    p50, p99 = [], []
    for n in sizes:
        p50.append(1e3 * percentile(found[n][:k], 50))
        p99.append(1e3 * percentile(found[n][:k], 99))
        print(f"{n:>4} robots: decision/epoch p50 {p50[-1]:8.2f} ms  p99 {p99[-1]:8.2f} ms")
    short = sorted(set(found) - set(sizes))
    if short:
        print(f"  (fewer than {k} epochs: {', '.join(map(str, short))} robots; not shown)")
    xs = [float(n) for n in sizes]
    print(f"growth exponent over the first {k} epochs ({', '.join(map(str, sizes))} robots): p50 {slope(xs, p50):.2f}, "
          f"p99 {slope(xs, p99):.2f}")


def report(rows: list[dict[str, Any]], clock: str, peers: str, args: argparse.Namespace) -> int:
    """The growth exponents, the JSON file and the plot of the finished rows."""
    done = [r for r in rows if "error" not in r]
    fits = {k: slope([float(r["robots"]) for r in done], [float(r[k]) for r in done])
            for k in ("p50_ms", "p99_ms", "decision_s")}
    print(f"clock: {clock}, peers: {peers}")
    print(f"growth exponent (log-log least squares over {', '.join(str(r['robots']) for r in done)} robots): "
          f"p50 per epoch {fits['p50_ms']:.2f}, p99 per epoch {fits['p99_ms']:.2f}, "
          f"whole mission {fits['decision_s']:.2f}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "exponents": fits, "clock": clock, "peers": peers},
                                              indent=1) + "\n")
    if done:
        plot(done, Path(args.png), fits, peers)
        print(f"plot written to {args.png}")
    return 0 if len(done) == len(rows) else 1


def _print_row(r: dict[str, Any]) -> None:
    if "error" in r:
        print(f"{r['robots']:>4} robots: did not finish: {r['error']}")
        if "partial_epochs" in r:
            print(f"      its first {r['partial_epochs']} epochs: candidates/epoch {r['partial_candidates_per_epoch']:.1f}  "
                  f"decision/epoch p50 {r['partial_p50_ms']:.2f} ms  p99 {r['partial_p99_ms']:.2f} ms  "
                  f"decision so far {r['partial_decision_s']:.2f} s  peak {r['governor_peak_mb']:.0f} MB (partial: "
                  f"not in the fit)")
        return
    line = (f"{r['robots']:>4} robots: epochs {r['epochs']:>5}  candidates/epoch {r['candidates_per_epoch']:7.1f}  "
            f"decision/epoch p50 {r['p50_ms']:8.2f} ms  p99 {r['p99_ms']:8.2f} ms  mission {r['decision_s']:8.2f} s  "
            f"governor peak {r['governor_peak_mb']:7.0f} MB  ledger {r['ledger_bytes_per_epoch'] / 1024:7.1f} kB/epoch  "
            f"completion {r['completion']:.3f}  knowable invalid {r['invalid_knowable']}  wall {r['wall_s']:.0f} s")
    if "peer_processes" in r:
        line += (f"  {r['peer_processes']} peer processes: peak median {r['peer_peak_mb_median']:.0f} MB, max "
                 f"{r['peer_peak_mb_max']:.0f} MB, all {r['all_peak_mb']:.0f} MB")
    print(line, flush=True)


if __name__ == "__main__":
    sys.exit(main())
