"""The verifier Ω of §3.4 (Eq. 9 of the paper, eq:proposal_verification, and the appendix table of
verification predicates): Ω = Ω_dep ∧ Ω_cap ∧ Ω_eng ∧ Ω_temp ∧ Ω_res ∧ Ω_bd.

Why it is shaped like this. A proposal spells out exactly what a commit would write (ΔF, ΔB) and what its
proposer claims about travel (path, energy, ticks). Ω judges that claim against the blackboard's *beliefs*
(Assumption 1: completed/running states current, energies lower bounds, locks complete, beliefs not optimistic),
so Proposition 1 follows: if every predicate holds on (F_t, B_t), the atomic commit leaves the invariant I intact.
Ω never searches (docs/design.md rule 11): an assignment costs O(|proposal| + path length + depth of its node) — the items
it names, their ancestors, the members' traces and the locks of the named resources; only structural edits (new
precedence edges, inserted nodes) walk the ancestors or subtree they touch. The ECT is not consulted: its hard edges
come from the same sources Ω reads directly (forest precedence and flow preconditions, verified-hard
order/sync/mutex/keepout constraints), and a repair's hard closure is already its `scope`. Anything per-state
(produced outputs, the constraint index, belief cost fields) is shared through the caller's
`governor.derive.cache.Derived`, keyed by the identity of the dict it is derived from, which copy-on-write `evolve`
replaces on every write.

Ω is total: `verify` returns a Verdict with one Check per predicate in PREDICATES order for any input, and a
malformed proposal (unknown names, NaN, cycles, duplicates, wrong kinds) fails the predicate it offends with a
reason. An exception inside one predicate is caught and becomes that predicate's failure, never an escape.

Layout: one module per predicate (`dep`, `cap`, `eng`, `temp`, `res`, `bd`, each a `check(ctx)` returning the
reason it fails or None), the shared `context` (the proposal read once, the simulated ΔF, the cached per-state
values), and this module, which runs them in PREDICATES order."""

from __future__ import annotations

from collections.abc import Callable, Iterable

from governor.derive.cache import Derived
from governor.proposals import PREDICATES, Check, Proposal, Verdict
from governor.state.state import State
from governor.verify import boundary as bd, capability as cap, dependency as dep, energy as eng, resources as res, temporal as temp
from governor.verify.context import Ctx

_PREDICATE_FNS: tuple[tuple[str, Callable[[Ctx], str | None]], ...] = (
    ("dep", dep.check),
    ("cap", cap.check),
    ("eng", eng.check),
    ("temp", temp.check),
    ("res", res.check),
    ("bd", bd.check),
)
assert tuple(name for name, _ in _PREDICATE_FNS) == PREDICATES
_OK = {name: Check(predicate=name, ok=True) for name in PREDICATES}
_ALL_OK = tuple(_OK[name] for name in PREDICATES)
_NO_REASONS: list[str | None] = [None] * len(PREDICATES)


def _malformed(exc: BaseException) -> str:
    text = f"malformed proposal: {type(exc).__name__}: {exc}"
    return text if len(text) <= 200 else text[:197] + "..."


def verify(
    proposal: Proposal, state: State, *, beta: float | None = None, cache: Derived | None = None
) -> Verdict:
    """Ω(p, F_t, B_t): one Check per predicate in PREDICATES order; never raises. `cache` shares per-state values
    (beliefs, constraint index, produced outputs) between calls; None computes them afresh."""
    try:
        pid = proposal.id if isinstance(proposal.id, str) else repr(proposal.id)
    except Exception:  # noqa: BLE001 - Ω is total
        pid = "?"
    try:
        if beta is None:
            beta = state.mission.params.beta
        ctx = Ctx(proposal, state, float(beta), cache)
    except Exception as exc:  # noqa: BLE001 - Ω is total
        setup = _malformed(exc)
        return Verdict(proposal=pid, ok=False,
                       checks=tuple(Check(predicate=name, ok=False, reason=setup or "failed") for name in PREDICATES))
    reasons: list[str | None] = []
    for _, fn in _PREDICATE_FNS:
        try:
            reasons.append(fn(ctx))
        except Exception as exc:  # noqa: BLE001 - a malformed proposal fails the predicate it broke
            reasons.append(_malformed(exc))
    if reasons == _NO_REASONS:
        return Verdict(proposal=pid, ok=True, checks=_ALL_OK)
    checks = tuple(
        _OK[name] if reason is None else Check(predicate=name, ok=False, reason=reason or "failed")
        for name, reason in zip(PREDICATES, reasons)
    )
    return Verdict(proposal=pid, ok=False, checks=checks)


def verify_all(
    proposals: Iterable[Proposal], state: State, *, beta: float | None = None, cache: Derived | None = None
) -> list[Verdict]:
    """Ω for each proposal against the same state, in order, sharing one cache (a fresh one when None)."""
    shared = Derived() if cache is None else cache
    return [verify(p, state, beta=beta, cache=shared) for p in proposals]
