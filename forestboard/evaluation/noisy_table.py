"""The results page's section on what the verifier stops: the noisy agent's per-kind counts
(forestboard.evaluation.noisy_kinds) summed over the seeds of each scenario, beside both noisy methods'
audited invalid commitments, lock violations and safe completion."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from forestboard.evaluation.aggregate import mean
from forestboard.evaluation.grid import NOISY_METHODS, display
from forestboard.evaluation.noisy_kinds import COUNTS, KINDS
from peers.sources.noisy import EXPECTED_PREDICATE


def _summed(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, int]]:
    """The per-kind counts of `rows`, summed."""
    out = {k: dict.fromkeys(COUNTS, 0) for k in KINDS}
    for r in rows:
        for kind, counts in (r.get("noisy_kinds") or {}).items():
            if kind in out:
                for c in COUNTS:
                    out[kind][c] += int(counts.get(c, 0))
    return out


def _audited(rows: Sequence[dict[str, Any]]) -> str:
    """The audited means of `rows` as table cells: invalid, lock violations, safe completion."""
    def m(col: str, fmt: str) -> str:
        v = mean([float(r[col]) for r in rows if r.get(col) is not None])
        return "—" if v is None else format(v, fmt)

    return f"{m('invalid', '.1f')} | {m('lock_violations', '.1f')} | {m('safe_completion', '.3f')}"


def noisy_table(grid: dict[str, dict[str, list[dict[str, Any]]]]) -> list[str]:
    """The results page's section for every scenario where the grid ran a noisy method (empty if none)."""
    lines: list[str] = []
    for scenario, methods in grid.items():
        verified, unverified = methods.get(NOISY_METHODS[0], []), methods.get(NOISY_METHODS[1], [])
        if not verified and not unverified:
            continue
        v, u = _summed(verified), _summed(unverified)
        lines += [f"### What the verifier stops — {display(scenario)} ({len(verified)} / {len(unverified)} seeds)", "",
                  "Counts summed over the seeds. *Rejected* = refused by the predicate the mistake aims at; "
                  "*committed (no gate)* = the same agent's proposals of that kind committed by "
                  "`noisy-agent-unverified`.", "",
                  "| Kind | Target | Proposed | Rejected by target | Refused (any) | Committed | "
                  "Proposed (no gate) | Committed (no gate) |",
                  "|---|---|--:|--:|--:|--:|--:|--:|"]
        for kind in KINDS:
            target = EXPECTED_PREDICATE.get(kind, "—")
            a, b = v[kind], u[kind]
            lines.append(f"| {kind} | {target} | {a['proposed']} | {a['rejected']} | {a['refused']} | "
                         f"{a['committed']} | {b['proposed']} | {b['committed']} |")
        lines += ["", "| Method | Seeds | Invalid | Lock viol. | Safe compl. |", "|---|--:|--:|--:|--:|"]
        for name, rows in zip(NOISY_METHODS, (verified, unverified), strict=True):
            if rows:
                lines.append(f"| {name} | {len(rows)} | {_audited(rows)} |")
        lines.append("")
    return lines
