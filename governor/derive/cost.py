"""Pricing, the one home of what a commitment costs and when it runs (appendix, the benchmark assignment cost):
B(C, v) = Σ_{r∈C} E_trav^(r→v) + γ τ_v^C with τ_v^C = W_v / Σ_{r∈C} P_r, the claimed execution energy
e_v^(r) = max(η_E^r e_v, e_v), and the predicted interval [a, a + max_r Δt_trav^r + ⌈τ_v^C⌉ + 1) that a proposal
reserves, a = max(now, the node's anchor). Ticks are always `to_ticks`: ⌈seconds / tick_s⌉ with a 1e-9 tolerance.

Two readers, two strictnesses. The verifier (`exec_seconds`, `exec_ticks`, `assignment_cost`) recomputes E_trav
from the blackboard's beliefs along each member's claimed path and refuses a coalition without positive finite
power (a ValueError its predicate turns into a reason), so the claimed numbers are not trusted here. The proposal
sources (robots, baseline allocators, the repairer and replanner, the noisy proposer) price their own plans with
`bid_seconds`, `bid_price` and `quote`: a coalition without positive power takes τ = +∞, and each source says
through `quote(unpowered_ticks=...)` what that means for it. The global replanner rounds γ W_v / P_r as
(γ W_v) / P_r where the others take γ (W_v / P_r); `weight_work_first` keeps its order (equal when γ = 1). Sources sum powers and energies in coalition order;
the verifier uses math.fsum — the same value for the one- and two-robot coalitions every source proposes."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import NamedTuple

from governor.derive.beliefs import travel
from governor.derive.cache import Derived
from governor.events import Params
from governor.model import Anchor
from governor.proposals import TravelClaim
from governor.state.state import RobotRecord, State

__all__ = [
    "COST_DIGITS", "MARGIN_TICKS", "Quote", "Unpriceable", "assignment_cost", "bid_price", "bid_seconds",
    "exec_energy", "exec_seconds", "exec_ticks", "path_cost", "quote", "start_tick", "to_ticks",
]

COST_DIGITS = 6  # a proposal carries B(C, v) rounded to micro-units, so its bytes do not depend on the last ulp
MARGIN_TICKS = 1  # one tick of slack after the work, so back-to-back intervals never touch
_EPS_TICKS = 1e-9


class Unpriceable(ValueError):
    """The coalition has no positive power, so τ_v^C and the interval end are infinite."""


class Quote(NamedTuple):
    """A source's predicted interval [start, end) and its price B(C, v) rounded to COST_DIGITS."""

    start: int
    end: int
    cost: float


def to_ticks(seconds: float, tick_s: float) -> int:
    """⌈seconds / tick_s⌉ (ValueError if not finite or negative)."""
    if not (math.isfinite(seconds) and seconds >= 0 and math.isfinite(tick_s) and tick_s > 0):
        raise ValueError(f"{seconds} s at {tick_s} s per tick is not a duration")
    return max(0, math.ceil(seconds / tick_s - _EPS_TICKS))


def path_cost(
    state: State, robot: RobotRecord, path: Sequence[int], beta: float, cache: Derived | None = None
) -> tuple[float, int]:
    """(E_trav, Δt_trav in ticks) of `robot` driving `path` on the belief map; passability is path_ok's question
    (ValueError only if the path is off the map or not 8-connected)."""
    reason, e, t = travel(state, path, beta, cache)
    if reason is not None and math.isnan(e):
        raise ValueError(reason)
    tick_s = state.mission.params.tick_s
    return robot.eta_e * e, to_ticks(robot.eta_t * t, tick_s)


def exec_seconds(work: float, powers: Iterable[float]) -> float:
    """τ_v^C = W_v / Σ P_r in seconds (ValueError if the coalition has no positive finite power)."""
    total = math.fsum(powers)
    if not (math.isfinite(work) and work >= 0):
        raise ValueError(f"work {work} is not a finite non-negative amount")
    if work == 0:
        return 0.0
    if not (math.isfinite(total) and total > 0):
        raise ValueError(f"coalition power {total} is not positive")
    return work / total


def exec_ticks(work: float, powers: Iterable[float], tick_s: float) -> int:
    """τ_v^C in whole ticks, ⌈W_v / Σ P_r / tick_s⌉."""
    return to_ticks(exec_seconds(work, powers), tick_s)


def exec_energy(eta_e: float, base: float) -> float:
    """The execution energy a robot claims: e_v^(r) = η_E·e_v, never below the declared e_v (the verifier charges
    max(claim, θ_v.e), so a claim under it would be refused as optimistic)."""
    return max(eta_e * base, base)


def bid_seconds(work: float, powers: Iterable[float]) -> float:
    """τ_v^C as a source prices it: W_v / Σ P_r seconds, +∞ when the coalition has no positive power."""
    total = sum(powers)
    return work / total if total > 0 else math.inf


def bid_price(energies: Iterable[float], work: float, powers: Sequence[float], gamma: float, *,
              weight_work_first: bool = False) -> float:
    """B(C, v) = Σ E_trav + γ τ_v^C, unrounded (a source compares these before it proposes one); with
    `weight_work_first` the time term is rounded as (γ W_v) / Σ P_r (the global replanner's order)."""
    if weight_work_first:
        return sum(energies) + gamma * work / sum(powers)
    return sum(energies) + gamma * bid_seconds(work, powers)


def start_tick(now: int, anchor: Anchor | None) -> int:
    """The first tick a commitment made at `now` may start: now, or the node's anchor if that is later."""
    return max(now, anchor.earliest if anchor is not None else 0)


def quote(now: int, anchor: Anchor | None, work: float, powers: Sequence[float], claims: Sequence[TravelClaim],
          params: Params, *, unpowered_ticks: int | None = None, weight_work_first: bool = False) -> Quote:
    """The interval and price of coalition `powers` with travel `claims` (Unpriceable if τ is infinite and the
    source gives no `unpowered_ticks` to stand for it; `weight_work_first` as in `bid_price`)."""
    seconds = bid_seconds(work, powers)
    if math.isfinite(seconds):
        work_ticks = to_ticks(seconds, params.tick_s)
    elif unpowered_ticks is not None:
        work_ticks = unpowered_ticks
    else:
        raise Unpriceable(f"coalition power {sum(powers)} is not positive")
    start = start_tick(now, anchor)
    end = start + max((c.ticks for c in claims), default=0) + work_ticks + MARGIN_TICKS
    price = bid_price([c.energy for c in claims], work, powers, params.gamma, weight_work_first=weight_work_first)
    return Quote(start=start, end=end, cost=round(price, COST_DIGITS))


def assignment_cost(
    state: State, node: str, coalition: Sequence[str], claims: Sequence[TravelClaim], params: Params
) -> float:
    """B(C, v) for coalition C at node v with the members' claimed paths priced on beliefs (ValueError if unknown)."""
    n = state.forest.nodes.get(node)
    if n is None or n.attrs is None:
        raise ValueError(f"node {node!r} is unknown or not grounded")
    by_robot = {c.robot: c for c in claims}
    total_e = 0.0
    powers: list[float] = []
    for rid in coalition:
        robot = state.board.robots.get(rid)
        if robot is None:
            raise ValueError(f"unknown robot {rid!r}")
        claim = by_robot.get(rid)
        if claim is None:
            raise ValueError(f"no travel claim for robot {rid!r}")
        energy, _ = path_cost(state, robot, claim.path, params.beta)
        total_e += energy
        powers.append(robot.power)
    return total_e + params.gamma * exec_seconds(n.attrs.work, powers)
