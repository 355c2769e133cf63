"""Methods are configurations, not forks (DESIGN rule 9): a method names its proposal sources, its gate, its
repair policy, its forest mode and its blackboard mode. `ours` is the paper's full method: robot bids + full Ω +
bounded repair + evolving forest + governed blackboard."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from governor.cycle import DecisionCycle, Gate, Policy, ProposalSource, RepairSource
from governor.verify import verify
from peers.repairer import ScopedRepairer


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    policy: Policy
    gate: Gate
    robot_bids: bool = True
    beta: float = 1.0
    allocators: Callable[[int], list[ProposalSource]] = field(default=lambda seed: [])
    repairer: Callable[[], RepairSource | None] = field(default=lambda: ScopedRepairer())

    def cycle(self, seed: int, clock: Any = None) -> DecisionCycle:
        kwargs = {} if clock is None else {"clock": clock}
        return DecisionCycle(self.policy, self.gate, allocators=self.allocators(seed), repairer=self.repairer(),
                             **kwargs)


METHODS: dict[str, Method] = {
    "ours": Method(
        name="ours",
        description="robot bids + full verifier Ω + bounded repair + evolving forest + governed blackboard",
        policy=Policy(name="ours"),
        gate=verify,
    ),
}


def method(name: str) -> Method:
    """The method called `name` (KeyError lists the known ones)."""
    try:
        return METHODS[name]
    except KeyError:
        raise KeyError(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}") from None
