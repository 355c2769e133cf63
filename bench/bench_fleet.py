"""Fleets per process: resident memory per robot and mission wall-clock of `run --peers processes` with the
robots one per process (`--fleet-size 1`) against fleets (`--fleet-size K`, and the default: one fleet per core),
side by side in one run.

Run: ``.venv/bin/python bench/bench_fleet.py [--scenario factory] [--seed 42] [--sizes 1,12,default]
[--repeat 3]``.

Each run is the real CLI (`forestboard run SCENARIO --fleet-size K --json --quiet`, secure by default: keys,
mutual TLS, access control, signed ledger) in a fresh process; the sizes alternate within each repeat so that
machine load hits them alike. While a run goes, a sampler reads every 0.1 s, for each of its `forestboard peer`
children, `VmHWM` (peak resident set, /proc/PID/status) and `Pss` (proportional set size, /proc/PID/smaps_rollup:
pages shared between processes, such as the interpreter's libraries, counted once in all); a process's figure is
the largest value sampled before it exited. Per robot = the sum over the peer processes / the number of robots.
Wall-clock is the whole command's (interpreter start-up, keys, joining, every epoch, the audit). Printed: per
size, the medians over the repeats, the fixed and per-robot parts of a peer process's peak RSS (the line through
the smallest and the largest robots per process), and whether every run wrote the same ledger head (lockstep: it
must)."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from sim2d import generate


def _children(pid: int) -> list[int]:
    out: list[int] = []
    task_dir = Path(f"/proc/{pid}/task")
    for task in task_dir.iterdir() if task_dir.exists() else ():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            continue
    return out


def _kb(text: str, field: str) -> int | None:
    for line in text.splitlines():
        if line.startswith(field + ":"):
            return int(line.split()[1])
    return None


class Sampler:
    """The peak VmHWM and Pss (kB) of every `forestboard peer` child of process `pid`, sampled until stopped."""

    def __init__(self, pid: int, every: float = 0.1) -> None:
        self.pid, self.every = pid, every
        self.hwm: dict[int, int] = {}
        self.pss: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            for c in _children(self.pid):
                try:
                    if b" peer " not in Path(f"/proc/{c}/cmdline").read_bytes().replace(b"\0", b" "):
                        continue
                    hwm = _kb(Path(f"/proc/{c}/status").read_text(), "VmHWM")
                    pss = _kb(Path(f"/proc/{c}/smaps_rollup").read_text(), "Pss")
                except OSError:
                    continue
                if hwm is not None:
                    self.hwm[c] = max(self.hwm.get(c, 0), hwm)
                if pss is not None:
                    self.pss[c] = max(self.pss.get(c, 0), pss)
            self._stop.wait(self.every)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()


def run_once(scenario: str, seed: int, size: str, directory: Path, k: int) -> dict[str, object]:
    ledger = directory / f"{scenario}-k{size}-{k}.mcap"
    fleet = [] if size == "default" else ["--fleet-size", size]
    t0 = time.monotonic()
    proc = subprocess.Popen([sys.executable, "-m", "forestboard", "run", scenario, "--seed", str(seed), *fleet,
                             "--ledger", str(ledger), "--json", "--quiet"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    sampler = Sampler(proc.pid)
    out, err = proc.communicate(timeout=3600)
    wall = time.monotonic() - t0
    sampler.stop()
    if proc.returncode != 0:
        raise SystemExit(f"run --fleet-size {size} failed ({proc.returncode}): {err[-2000:]}")
    summary = json.loads(out.strip().splitlines()[-1])
    n = len(generate(scenario, seed).robots)
    return {"size": size, "fleet_size": summary["fleet_size"], "processes": len(sampler.hwm), "wall_s": wall,
            "hwm_mb_per_robot": sum(sampler.hwm.values()) / 1024 / n,
            "pss_mb_per_robot": sum(sampler.pss.values()) / 1024 / n,
            "hwm_mb_per_process": sum(sampler.hwm.values()) / 1024 / max(1, len(sampler.hwm)),
            "head_hash": summary["head_hash"], "events": summary["events"]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="factory")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--sizes", default="1,12,default", help="fleet sizes to compare, comma-separated; "
                                                          "'default' is one fleet per core")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sizes = [s.strip() for s in args.sizes.split(",") if s.strip()]
    rows: dict[str, list[dict[str, object]]] = {s: [] for s in sizes}
    with tempfile.TemporaryDirectory(prefix="fb-bench-fleet-") as tmp:
        for k in range(args.repeat):
            for s in sizes:
                r = run_once(args.scenario, args.seed, s, Path(tmp), k)
                rows[s].append(r)
                print(f"  run {k + 1} --fleet-size {s:>7}: {r['processes']} peer processes, wall {r['wall_s']:.1f} s, "
                      f"peak RSS {r['hwm_mb_per_robot']:.0f} MB/robot, PSS {r['pss_mb_per_robot']:.0f} MB/robot",
                      file=sys.stderr, flush=True)
    print(f"{args.scenario} seed {args.seed}, {args.repeat} alternating runs per size, medians:")
    print(f"{'fleet size':>12} {'peer procs':>10} {'wall s':>8} {'RSS MB/robot':>13} {'PSS MB/robot':>13} "
          f"{'RSS MB/proc':>12}")
    med: dict[str, dict[str, float]] = {}
    for s in sizes:
        rs = rows[s]
        med[s] = {f: statistics.median(float(r[f]) for r in rs)  # type: ignore[arg-type]
                  for f in ("wall_s", "hwm_mb_per_robot", "pss_mb_per_robot", "hwm_mb_per_process")}
        label = f"{s} ({rs[0]['fleet_size']})" if s == "default" else s
        print(f"{label:>12} {rs[0]['processes']:>10} {med[s]['wall_s']:>8.1f} {med[s]['hwm_mb_per_robot']:>13.1f} "
              f"{med[s]['pss_mb_per_robot']:>13.1f} {med[s]['hwm_mb_per_process']:>12.1f}")
    base = sizes[0]
    for s in sizes[1:]:
        print(f"--fleet-size {s} vs {base}: wall x{med[s]['wall_s'] / med[base]['wall_s']:.2f}, "
              f"RSS per robot x{med[s]['hwm_mb_per_robot'] / med[base]['hwm_mb_per_robot']:.2f}, "
              f"PSS per robot x{med[s]['pss_mb_per_robot'] / med[base]['pss_mb_per_robot']:.2f}")
    n = len(generate(args.scenario, args.seed).robots)
    per_proc = sorted({(n / float(str(rows[s][0]["processes"])), med[s]["hwm_mb_per_process"]) for s in sizes})
    if len(per_proc) > 1 and per_proc[-1][0] > per_proc[0][0]:
        (k0, m0), (k1, m1) = per_proc[0], per_proc[-1]
        slope = (m1 - m0) / (k1 - k0)
        print(f"a peer process: ~{m0 - slope * k0:.0f} MB fixed + ~{slope:.1f} MB per robot it hosts (peak RSS, "
              f"line through {k0:g} and {k1:g} robots per process)")
    heads = {str(r["head_hash"]) for rs in rows.values() for r in rs}
    print(f"head hashes: {'all equal' if len(heads) == 1 else 'DIFFER: ' + ', '.join(sorted(heads))}")


if __name__ == "__main__":
    main()
