"""The benchmark assignment cost of the appendix: B(C, v) = Σ_{r∈C} E_trav^(r→v) + γ τ_v^C, τ_v^C = W_v / Σ_{r∈C} P_r.

E_trav is recomputed from the blackboard's beliefs along each member's claimed path (governor.beliefs), so a
proposal source, a baseline allocator and the verifier all price a claim the same way; the claimed numbers are
not trusted here. τ_v^C is in seconds; `exec_ticks` turns it into whole ticks for intervals."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

from governor.beliefs import path_cost, to_ticks
from governor.events import Params
from governor.proposals import TravelClaim
from governor.state import State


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


def assignment_cost(
    state: State, node: str, coalition: Sequence[str], claims: Sequence[TravelClaim], params: Params
) -> float:
    """B(C, v) for coalition C at node v with the members' claimed paths priced on beliefs (ValueError if unknown)."""
    n = state.nodes.get(node)
    if n is None or n.attrs is None:
        raise ValueError(f"node {node!r} is unknown or not grounded")
    by_robot = {c.robot: c for c in claims}
    total_e = 0.0
    powers: list[float] = []
    for rid in coalition:
        robot = state.robots.get(rid)
        if robot is None:
            raise ValueError(f"unknown robot {rid!r}")
        claim = by_robot.get(rid)
        if claim is None:
            raise ValueError(f"no travel claim for robot {rid!r}")
        energy, _ = path_cost(state, robot, claim.path, params.beta)
        total_e += energy
        powers.append(robot.power)
    return total_e + params.gamma * exec_seconds(n.attrs.work, powers)
