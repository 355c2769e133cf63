"""The paper's audited metrics (section 4, Tables 3-6) as one JSON-ready value, and its text table.

`Metrics` is what the independent auditor (replay.auditor.auditor) returns: every count is measured against scenario truth
(replay.auditor.auditor, and docs/design.md rule 8), and `per_node` says which node each violation is attributed to, so safe
completion is checkable node by node. Field names follow replay.auditor.auditor's metric list; `invalid_by_predicate` splits the
invalid channel by the truth predicate that failed (cap, eng, dep, pass, drive, temp), and `invalid_knowable` +
`invalid_unforeseeable` = `invalid` splits it by whether the ledger already held what makes each one invalid. The struct only holds numbers; how
each one is computed is documented in replay.auditor.auditor."""

from __future__ import annotations

import msgspec

# violation kinds that make a completed node's record unclean (safe completion, replay.auditor.auditor)
UNCLEAN_PREFIXES: tuple[str, ...] = ("invalid:", "lock", "duplicate", "disruption")
TRUTH_PREDICATES: tuple[str, ...] = ("cap", "eng", "dep", "pass", "drive", "temp")


class Metrics(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """The audited metrics of one ledger (a prefix of it when `version` is below the head)."""

    mission: str
    scenario: str
    seed: int
    stress: float
    method: str
    version: int
    valid: bool = True
    reason: str | None = None
    executable_nodes: int = 0
    completed: int = 0
    raw_completion: float = 0.0
    safe_completion: float = 0.0
    commitments: int = 0
    invalid: int = 0
    invalid_knowable: int = 0
    invalid_unforeseeable: int = 0
    invalid_by_predicate: dict[str, int] = {}
    lock_violations: int = 0
    duplicates: int = 0
    abandoned: int = 0
    never_grounded: int = 0
    disruption_events: int = 0
    viol_per_100: float = 0.0
    disturbances: int = 0
    recovered: int = 0
    recovery_epochs: float | None = None
    epochs: int = 0
    candidate_evals: int = 0
    commits: int = 0
    rejections: dict[str, int] = {}
    inputs_rejected: int = 0
    unaudited_commitments: int = 0
    decision_time_s: float | None = None
    per_node: dict[str, list[str]] = {}


def is_unclean(kinds: list[str]) -> bool:
    """True if any attributed violation spoils a node's record for safe completion."""
    return any(k.startswith(UNCLEAN_PREFIXES) for k in kinds)


def metrics_dict(m: Metrics) -> dict[str, object]:
    """The metrics as plain JSON values."""
    out: dict[str, object] = msgspec.to_builtins(m)
    return out


def metrics_table(m: Metrics) -> list[str]:
    """The metrics as aligned text lines (one per channel, then the per-node attributions)."""

    def pct(x: float) -> str:
        return f"{100.0 * x:.1f}%"

    rec = "-" if m.recovery_epochs is None else f"{m.recovery_epochs:.2f}"
    dt = "-" if m.decision_time_s is None else f"{m.decision_time_s:.3f}"
    by_pred = "  ".join(f"{k} {v}" for k, v in sorted(m.invalid_by_predicate.items()) if v) or "-"
    rej = "  ".join(f"{k} {v}" for k, v in sorted(m.rejections.items()) if v) or "-"
    lines = [
        f"mission {m.mission}  scenario {m.scenario}  seed {m.seed}  stress {m.stress}  method {m.method}",
        f"audited version {m.version}" + ("" if m.valid else f"  (ledger invalid: {m.reason})"),
        f"executable nodes   {m.executable_nodes}",
        f"completed          {m.completed}",
        f"raw completion     {pct(m.raw_completion)}",
        f"safe completion    {pct(m.safe_completion)}",
        f"invalid            {m.invalid}  ({by_pred})  of {m.commitments} commitments",
        f"  knowable         {m.invalid_knowable}  (the ledger already held what makes it invalid)",
        f"  unforeseeable    {m.invalid_unforeseeable}  (truth no participant had observed)",
        f"lock violations    {m.lock_violations}",
        f"duplicates         {m.duplicates}",
        f"viol./100          {m.viol_per_100:.2f}",
        f"abandoned          {m.abandoned}",
        f"never grounded     {m.never_grounded}",
        f"disruption events  {m.disruption_events}",
        f"recovery (epochs)  {rec}  ({m.recovered} of {m.disturbances} disturbances)",
        f"epochs             {m.epochs}",
        f"candidate evals    {m.candidate_evals}",
        f"commits            {m.commits}",
        f"failed checks      {rej}",
        f"inputs rejected    {m.inputs_rejected}",
        f"decision time (s)  {dt}",
    ]
    if m.unaudited_commitments:
        lines.append(f"unaudited          {m.unaudited_commitments} commitments on nodes absent from the truth forest")
    for node in sorted(m.per_node):
        lines.append(f"  {node}: {', '.join(m.per_node[node])}")
    return lines
