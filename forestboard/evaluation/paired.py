"""Paired statistics for the paper's claims (forestboard.evaluation.claims): methods run on the same seeds, so a
claim "A beats B" is judged on the per-seed differences d_s = value(A, s) - value(B, s), signed so that d > 0 is
the claimed direction.

- the interval: the mean of d and its 95% percentile interval by a paired bootstrap (BOOT_N resamples of the
  seeds with replacement, numpy's PCG64 seeded with BOOT_SEED, so a page regenerates identically);
- the verdict: *reproduced* when the interval's lower end is above 0, *contradicted* when its upper end is below 0,
  *not distinguishable* when it contains 0 or fewer than MIN_PAIRS seeds are paired;
- a failed run of A (the side the claim is about) is a failure of the claim: that comparison is *contradicted*,
  whatever the other seeds say; a failed run of B leaves its seed out of the pairing (and is listed);
- magnitude beside direction: the paper's difference of means for the same comparison, and ours / paper."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

REPRODUCED, NOT_DISTINGUISHABLE, CONTRADICTED, NOT_IN_GRID = (
    "reproduced", "not distinguishable", "contradicted", "not in this grid")
VERDICTS: tuple[str, ...] = (REPRODUCED, NOT_DISTINGUISHABLE, CONTRADICTED, NOT_IN_GRID)
BOOT_SEED, BOOT_N, MIN_PAIRS = 20260101, 10_000, 5

Row = dict[str, Any]
Value = Callable[[Row], float]


@dataclass(frozen=True)
class Comparison:
    cell: str
    label: str  # "ours − greedy, safe completion"
    n: int
    mean: float | None
    lo: float | None
    hi: float | None
    verdict: str
    paper: float | None
    failed: tuple[int, ...] = ()  # seeds where the claim's side failed
    dropped: tuple[int, ...] = ()  # seeds where the other side failed

    @property
    def ratio(self) -> float | None:
        if self.paper is None or self.mean is None or abs(self.paper) < 1e-12:
            return None
        return self.mean / self.paper

    def text(self) -> str:
        if self.mean is None or self.lo is None or self.hi is None:
            body = "no paired seed"
        else:
            body = f"mean {self.mean:+.3f}, 95% [{self.lo:+.3f}, {self.hi:+.3f}] over {self.n} paired seed(s)"
        paper = "paper —" if self.paper is None else f"paper {self.paper:+.3f}" + (
            f", ours/paper {self.ratio:.2f}" if self.ratio is not None else "")
        extra = (f"; failed runs of the claim's side: seeds {', '.join(map(str, self.failed))}" if self.failed else "")
        extra += f"; other side failed (left out): seeds {', '.join(map(str, self.dropped))}" if self.dropped else ""
        return f"{self.cell}: {self.label}: {body} → {self.verdict} ({paper}){extra}"

    def as_dict(self) -> dict[str, Any]:
        return {"cell": self.cell, "comparison": self.label, "n": self.n, "mean": self.mean, "lo": self.lo,
                "hi": self.hi, "verdict": self.verdict, "paper": self.paper, "ratio": self.ratio,
                "failed_seeds": list(self.failed), "dropped_seeds": list(self.dropped)}


def interval(diffs: Sequence[float]) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean of `diffs` and its 95% paired-bootstrap percentile interval."""
    d = np.asarray(diffs, dtype=float)
    rng = np.random.Generator(np.random.PCG64(BOOT_SEED))
    means = d[rng.integers(0, len(d), size=(BOOT_N, len(d)))].mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(d.mean()), float(lo), float(hi)


def decide(lo: float, hi: float, n: int) -> str:
    if n < MIN_PAIRS:
        return NOT_DISTINGUISHABLE
    if lo > 0:
        return REPRODUCED
    if hi < 0:
        return CONTRADICTED
    return NOT_DISTINGUISHABLE


def compare(cell: str, label: str, subject: Sequence[Row], other: Sequence[Row], value: Value,
            paper: float | None) -> Comparison:
    """The paired comparison of `subject` (the claim's side) against `other` over their shared seeds."""
    a = {int(r["seed"]): r for r in subject}
    b = {int(r["seed"]): r for r in other}
    shared = sorted(set(a) & set(b))
    failed = tuple(s for s in shared if a[s].get("status") != "ok")
    dropped = tuple(s for s in shared if a[s].get("status") == "ok" and b[s].get("status") != "ok")
    diffs = [value(a[s]) - value(b[s]) for s in shared if s not in failed and s not in dropped]
    if not diffs:
        verdict = CONTRADICTED if failed else NOT_DISTINGUISHABLE
        return Comparison(cell, label, 0, None, None, None, verdict, paper, failed, dropped)
    mu, lo, hi = interval(diffs)
    verdict = CONTRADICTED if failed else decide(lo, hi, len(diffs))
    return Comparison(cell, label, len(diffs), mu, lo, hi, verdict, paper, failed, dropped)


def combine(verdicts: Sequence[str]) -> str:
    """A claim's verdict from its comparisons': the worst of them (contradicted, then not distinguishable)."""
    if not verdicts:
        return NOT_IN_GRID
    for v in (CONTRADICTED, NOT_DISTINGUISHABLE):
        if v in verdicts:
            return v
    return REPRODUCED
