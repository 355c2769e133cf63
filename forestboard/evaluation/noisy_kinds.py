"""What the verifier stops: the noisy agent's proposals counted per kind of mistake, from a ledger alone.

The noisy agent (peers.sources.noisy) names each proposal `noisy-e<epoch>-<k>-<kind>-...`, where `kind` is "ok" for a
reasonable proposal or one of `WRONG_KINDS` for a plausible-but-wrong one, each aimed at one predicate of Ω
(`EXPECTED_PREDICATE`). Reading only the recorded events, per kind: `proposed` (ProposalReceived), `rejected` (a
failed VerificationRecorded whose failed predicates include the kind's target predicate), `refused` (any failed
verdict) and `committed` (Committed). With the gate removed (`noisy-agent-unverified`) every verdict passes, so
`committed` there is what the same mistakes do when nothing stops them; the auditor's invalid and lock counts of
that run are their effect on the mission.

`forestboard bench` stores the counts in each noisy row (`noisy_kinds`) and the results page prints them summed over
the seeds of each scenario, beside both methods' audited invalid commitments, lock violations and safe completion.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from forestboard.evaluation.grid import NOISY_METHODS, display, mean
from governor.events import Committed, Event, ProposalReceived, VerificationRecorded
from peers.sources.noisy import EXPECTED_PREDICATE, NoisyAgent, WRONG_KINDS

KINDS: tuple[str, ...] = ("ok",) + WRONG_KINDS
COUNTS: tuple[str, ...] = ("proposed", "rejected", "refused", "committed")


def kind_of(pid: str) -> str | None:
    """The kind a noisy proposal id carries, or None for an id that is not the noisy agent's."""
    parts = pid.split("-")
    if len(parts) < 4 or parts[0] != NoisyAgent.name or parts[3] not in KINDS:
        return None
    return parts[3]


def noisy_kinds(events: Iterable[Event]) -> dict[str, dict[str, int]]:
    """{kind: {proposed, rejected, refused, committed}} over the events of one ledger (every kind present)."""
    out = {k: dict.fromkeys(COUNTS, 0) for k in KINDS}
    for e in events:
        if isinstance(e, ProposalReceived) and e.proposal.source == NoisyAgent.name:
            kind = kind_of(e.proposal.id)
            if kind is not None:
                out[kind]["proposed"] += 1
        elif isinstance(e, VerificationRecorded) and e.source == NoisyAgent.name and not e.verdict.ok:
            kind = kind_of(e.verdict.proposal)
            if kind is not None:
                out[kind]["refused"] += 1
                if EXPECTED_PREDICATE.get(kind) in e.verdict.failed():
                    out[kind]["rejected"] += 1
        elif isinstance(e, Committed) and e.source == NoisyAgent.name:
            kind = kind_of(e.proposal)
            if kind is not None:
                out[kind]["committed"] += 1
    return out


def ledger_kinds(path: str) -> dict[str, dict[str, int]]:
    """`noisy_kinds` of the ledger file at `path` (its verified prefix)."""
    from governor.fold.ledger_fold import decode_envelope
    from ledger import MCAPStore

    with MCAPStore.open(path, "r") as store:
        return noisy_kinds(decode_envelope(env) for env in store.read())


def _summed(rows: Sequence[dict[str, Any]]) -> dict[str, dict[str, int]]:
    out = {k: dict.fromkeys(COUNTS, 0) for k in KINDS}
    for r in rows:
        for kind, counts in (r.get("noisy_kinds") or {}).items():
            if kind in out:
                for c in COUNTS:
                    out[kind][c] += int(counts.get(c, 0))
    return out


def _audited(rows: Sequence[dict[str, Any]]) -> str:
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
