"""The evaluation harness behind `forestboard bench`: a grid of (scenario, method, seed) jobs, each one mission run
in-process with its own ledger, audited by the independent auditor, and turned into one flat row.

Theory of operation. A job is independent of every other job: it writes `OUT/ledgers/<key>.mcap` and, once the
audit is done, `OUT/rows/<key>.json`. The row file is written last and atomically, so "ledger + row exist" means
the job finished and a re-run of the same command skips it (resume). A job that raises becomes a row with
`status = "failed"` and its one-line error; the grid goes on. The tables and the summary take means over the ok
rows of each (cell, method); which tables appear depends only on which cells the grid holds.

Stress and hazard mode. A job also names the scenario's stress level and hazard mode ("declared" or "sensed",
see peers.convert.declare). Both are left out of the job key, the ledger and row names and the row itself when
they are the defaults (stress 0, declared), so an output folder of an earlier grid still resumes. A cell is named
after its scenario, then `@<stress>` when the stress is not 0, then `:sensed` in sensed mode ("factory",
"factory@0.5", "medium:sensed", "medium@0.5:sensed"); tables, plots and `bench --json` group by cell name."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgspec

from forestboard.errors import UserError
from forestboard.evaluation.noisy_kinds import ledger_kinds
from replay.auditor.metrics import Metrics

NOISY_METHODS: tuple[str, ...] = ("noisy-agent", "noisy-agent-unverified")  # rows that carry per-kind counts
SCALE_ORDER: tuple[str, ...] = ("small", "medium", "large", "xl")
PAPER_BASELINES: tuple[str, ...] = ("ours", "dart-dag", "lip-lp", "greedy", "random", "flat-bb", "global-repair")
ABLATION_SET: tuple[str, ...] = (
    "ours", "static-graph", "flat-bb", "no-verifier", "global-repair", "no-structural-repair", "no-risk-cost",
)
# the paper's row order; methods not listed follow, sorted
METHOD_ORDER: tuple[str, ...] = (
    "ours", "static-graph", "flat-bb", "global-repair", "dart-dag", "lip-lp", "greedy", "random", "no-verifier",
    "no-structural-repair", "no-risk-cost", "noisy-agent", "noisy-agent-unverified",
)
DISPLAY: dict[str, str] = {
    "ours": "Ours", "static-graph": "Static graph", "flat-bb": "Flat-BB var.", "global-repair": "Global-rep. var.",
    "dart-dag": "DART-DAG", "lip-lp": "LiP-LP", "greedy": "Greedy", "random": "Random", "no-verifier": "No verifier",
    "no-structural-repair": "No structural repair", "no-risk-cost": "No risk cost", "noisy-agent": "Noisy agent",
    "noisy-agent-unverified": "Noisy agent, unverified",
    "factory": "Factory", "small": "Small", "medium": "Medium", "large": "Large", "xl": "XL",
}

# metric columns that hold dicts (CSV carries them as compact JSON)
_SKIP_METRICS = ("per_node",)  # noisy rows' "noisy_kinds" is a dict too
_STAT_KEYS = ("t_verify", "t_ect", "t_repair", "t_decide", "t_propose")


def display(name: str) -> str:
    """The paper's label for a method, scenario or cell ("Medium @ 0.5, sensed")."""
    if "-gate-" in name and name.split("-gate-")[0] in DISPLAY:  # a baseline's gate variant
        return f"{DISPLAY[name.split('-gate-')[0]]}, gate {name.split('-gate-')[1]}"
    if name in DISPLAY or ("@" not in name and ":" not in name):
        return DISPLAY.get(name, name)
    scenario, stress, hazards = split_cell(name)
    return DISPLAY.get(scenario, scenario) + (f" @ {stress:g}" if stress else "") + (
        f", {hazards}" if hazards != "declared" else "")


def method_sort_key(name: str) -> tuple[int, str]:
    return (METHOD_ORDER.index(name), "") if name in METHOD_ORDER else (len(METHOD_ORDER), name)


def cell_name(scenario: str, stress: float = 0.0, hazards: str = "declared") -> str:
    """'medium', 'factory@0.5', 'medium:sensed', 'medium@0.5:sensed'."""
    return scenario + (f"@{stress:g}" if stress else "") + (f":{hazards}" if hazards != "declared" else "")


def split_cell(cell: str) -> tuple[str, float, str]:
    """(scenario, stress, hazards) of a cell name."""
    rest, _, hazards = cell.partition(":")
    scenario, _, stress = rest.partition("@")
    return scenario, float(stress) if stress else 0.0, hazards or "declared"


def row_cell(row: dict[str, Any]) -> str:
    """The cell a row belongs to (rows of the defaults carry neither stress nor hazards)."""
    return cell_name(row["scenario"], float(row.get("stress") or 0.0), row.get("hazards") or "declared")


def scenario_sort_key(name: str) -> tuple[int, str, float, str]:
    """Scenarios in the paper's order; a cell after its scenario, by stress, declared before sensed."""
    order = ("factory",) + SCALE_ORDER
    scenario, stress, hazards = split_cell(name)
    return ((order.index(scenario), "") if scenario in order else (len(order), scenario)) + (stress, hazards)


@dataclass(frozen=True, order=True)
class Job:
    scenario: str
    method: str
    seed: int
    stress: float = 0.0
    hazards: str = "declared"
    robots: int | None = None  # the robot count of a sized scenario (None: its default, or a fixed fleet)

    @property
    def key(self) -> str:
        tail = (f"-n{self.robots}" if self.robots is not None else "") + (f"-x{self.stress:g}" if self.stress else "") \
            + (f"-{self.hazards}" if self.hazards != "declared" else "")
        return f"{self.scenario}-s{self.seed}-{self.method}{tail}"

    @property
    def cell(self) -> str:
        return cell_name(self.scenario, self.stress, self.hazards)

    def row(self) -> dict[str, Any]:
        """The row's identifying columns (stress and hazards only when not the defaults)."""
        out: dict[str, Any] = {"scenario": self.scenario, "seed": self.seed, "method": self.method}
        if self.stress:
            out["stress"] = self.stress
        if self.hazards != "declared":
            out["hazards"] = self.hazards
        if self.robots is not None:
            out["robots"] = self.robots
        return out


def parse_stresses(text: str) -> list[float]:
    """'0,0.25,0.5' as a sorted list of distinct stress levels in [0, 1]."""
    out: set[float] = set()
    for part in text.split(","):
        try:
            x = float(part.strip())
        except ValueError:
            raise UserError(f"--stress: {part.strip()!r} is not a number") from None
        if not 0.0 <= x <= 1.0:
            raise UserError(f"--stress: {part.strip()} is not in [0, 1]")
        out.add(x)
    return sorted(out)


def parse_hazards(text: str) -> list[str]:
    """'declared,sensed' as a list of distinct hazard modes."""
    modes = list(dict.fromkeys(x.strip() for x in text.split(",") if x.strip()))
    bad = [m for m in modes if m not in ("declared", "sensed")]
    if bad or not modes:
        raise UserError(f"--hazards: {', '.join(map(repr, bad)) or 'empty list'}; the modes are declared, sensed")
    return modes


def parse_seeds(text: str) -> list[int]:
    """'42-71', '42,43' or a mix ('42-44,50') as a sorted list of distinct non-negative seeds."""
    seeds: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        try:
            if "-" in part:
                lo_s, hi_s = part.split("-", 1)
                lo, hi = int(lo_s), int(hi_s)
                if lo > hi:
                    raise UserError(f"--seeds: range {part!r} runs backwards (write {hi}-{lo})")
                seeds.update(range(lo, hi + 1))
            else:
                seeds.add(int(part))
        except ValueError:
            raise UserError(f"--seeds: {part!r} is not a seed or a range like 42-71") from None
    if any(s < 0 for s in seeds):
        raise UserError("--seeds: seeds are non-negative integers")
    return sorted(seeds)


Block = tuple[Sequence[str], Sequence[str], Sequence[int], Sequence[float], Sequence[str]]
STRESS_LEVELS: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0)
BOTH_MODES: tuple[str, ...] = ("declared", "sensed")


def _paper_blocks(known: set[str]) -> list[Block]:
    """The paper preset, the paper's 30 seeds (42-71) on Medium and Large, 5 on the factory as its Table 3:
    - Table 3: factory x every method x 5 seeds;
    - Table 4 in both hazard modes: Medium and Large x PAPER_BASELINES x 30 seeds, declared and sensed;
    - Table 5: the ablations on Medium and on Large x 30 seeds, declared;
    - Table 6 / task scale: ours on Small x 30 seeds and XL seed 42 (Medium and Large are above);
    - the stress sweep (Fig. 3(c-d)): factory x PAPER_BASELINES x stress 0, 0.25, 0.5, 0.75, 1 x 5 seeds, declared,
      and ours and greedy over the same sweep in sensed mode;
    - what the verifier stops: noisy-agent and noisy-agent-unverified on Medium and Large x 30 seeds;
    - how coarse the coarse gate is: each baseline under the gate settings instant and none (forestboard.app.methods)
      on Medium and Large x 30 seeds, declared.
    1,966 jobs; at the per-run costs measured on a 2-core machine (mean job wall-clock: Medium 8.7 s, Large 39.5 s,
    factory 1.5 s) about 11 hours of job time, some 6 hours on 2 workers: a grid for a cluster (`bench --scheduler`,
    its wall-clock divides by the worker count). A grid stopped early
    keeps every method of a cell at about the same seed count (see order_jobs)."""
    from forestboard.app.methods import BASELINES, GATE_SETTINGS, gate_variant

    s5, s30 = range(42, 47), range(42, 72)
    declared = ("declared",)
    variants = [gate_variant(b, g) for b in BASELINES if b in known for g in GATE_SETTINGS[1:]]
    known.update(variants)
    return [
        (("factory",), sorted(known - set(variants), key=method_sort_key), s5, (0.0,), declared),
        (("medium", "large"), PAPER_BASELINES, s30, (0.0,), BOTH_MODES),
        (("medium", "large"), ABLATION_SET, s30, (0.0,), declared),
        (("small",), ("ours",), s30, (0.0,), declared),
        (("xl",), ("ours",), (42,), (0.0,), declared),
        (("factory",), PAPER_BASELINES, s5, STRESS_LEVELS, declared),
        (("factory",), ("ours", "greedy"), s5, STRESS_LEVELS, ("sensed",)),
        (("medium", "large"), NOISY_METHODS, s30, (0.0,), declared),
        (("medium", "large"), variants, s30, (0.0,), declared),
    ]


def preset_grid(name: str, known_methods: Iterable[str]) -> tuple[list[Job], list[str]]:
    """The jobs of preset `name` restricted to the registered methods, and the methods it wanted but lacks."""
    known = set(known_methods)
    blocks: list[Block]
    if name == "paper":
        blocks = _paper_blocks(known)
    elif name == "ci":
        others = [m for m in ("greedy", "dart-dag", "random", "lip-lp", "flat-bb") if m in known][:2]
        blocks = [(("factory", "small"), ["ours", *others], (42, 43), (0.0,), ("declared",))]
    elif name == "stress-quick":  # 60 factory jobs, about a minute on 2 workers
        blocks = [(("factory",), ("ours", "greedy"), (42, 43, 44), STRESS_LEVELS, BOTH_MODES)]
    else:
        raise UserError(f"--preset: unknown preset {name!r} (known: {', '.join(PRESETS)})")
    jobs: set[Job] = set()
    missing: set[str] = set()
    for scenarios, methods, seeds, stresses, modes in blocks:
        for m in methods:
            if m not in known:
                missing.add(m)
                continue
            jobs.update(Job(s, m, seed, x, h) for s in scenarios for seed in seeds for x in stresses for h in modes)
    return order_jobs(jobs), sorted(missing, key=method_sort_key)


PRESETS: tuple[str, ...] = ("paper", "ci", "stress-quick")


def order_jobs(jobs: Iterable[Job]) -> list[Job]:
    """Small scenarios first (quick feedback), then seed by seed across the methods, so a grid stopped early
    leaves every method of a scenario with about the same number of seeds."""
    return sorted(jobs, key=lambda j: (scenario_sort_key(j.cell), j.seed, method_sort_key(j.method)))


# ----------------------------------------------------------------------------------------------------- one job


def ledger_path(out: Path, job: Job) -> Path:
    return out / "ledgers" / f"{job.key}.mcap"


def row_path(out: Path, job: Job) -> Path:
    return out / "rows" / f"{job.key}.json"


def load_done_row(out: Path, job: Job) -> dict[str, Any] | None:
    """The finished row of `job` in `out` (ledger + ok row present), or None."""
    rp, lp = row_path(out, job), ledger_path(out, job)
    if not (rp.exists() and lp.exists()):
        return None
    try:
        row: dict[str, Any] = json.loads(rp.read_text())
    except (OSError, ValueError):
        return None
    return row if row.get("status") == "ok" else None


def clear_job(out: Path, job: Job) -> None:
    """Remove what an earlier attempt of `job` left in `out`."""
    lp = ledger_path(out, job)
    for p in (lp, Path(f"{lp}.run.json"), row_path(out, job)):
        if p.exists():
            p.unlink()


def metrics_row(m: Metrics) -> dict[str, Any]:
    d = msgspec.to_builtins(m)
    return {k: v for k, v in d.items() if k not in _SKIP_METRICS}


def run_job(job: Job, out_dir: str) -> dict[str, Any]:
    """Run one mission of the grid (in a worker process) and write its row; never raises. The mission stack is
    imported here, in the worker that runs the job."""
    from forestboard.app.session import run_mission

    out = Path(out_dir)
    clear_job(out, job)
    row = job.row()
    t0 = time.monotonic()
    try:
        ledger_path(out, job).parent.mkdir(parents=True, exist_ok=True)
        result = run_mission(job.scenario, job.seed, job.method, peers="inproc", ledger=ledger_path(out, job),
                             stress=job.stress, hazards=job.hazards, robots=job.robots)
        row["status"], row["error"] = "ok", ""
        for k, v in metrics_row(result.metrics).items():
            row.setdefault(k, v)
        for k, v in result.stats.items():
            row[k if k not in row else f"stats_{k}"] = v
        row["proposal_time_s"] = result.proposal_time_s
        row.update(events=result.events, head_hash=result.head_hash, state_digest=result.state_digest)
        if job.method in NOISY_METHODS:
            row["noisy_kinds"] = ledger_kinds(str(ledger_path(out, job)))
    except BaseException as err:  # noqa: BLE001 - a failed job is a row, never a lost grid
        if isinstance(err, KeyboardInterrupt):
            raise
        msg = " ".join(str(err).split()) or type(err).__name__
        row["status"], row["error"] = "failed", f"{type(err).__name__}: {msg}"[:300]
    row["wall_s"] = round(time.monotonic() - t0, 3)
    write_row(out, job, row)
    return row


def write_row(out: Path, job: Job, row: dict[str, Any]) -> None:
    rp = row_path(out, job)
    rp.parent.mkdir(parents=True, exist_ok=True)
    tmp = rp.with_suffix(".tmp")
    tmp.write_text(json.dumps(row, sort_keys=True))
    os.replace(tmp, rp)
