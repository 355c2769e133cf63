"""Methods are configurations, not forks (docs/design.md rule 9): a method names its proposal sources, its gate, its
repair policy, its forest mode and its blackboard mode. `ours` is the paper's full method: robot bids + full Ω +
bounded repair + evolving forest + governed blackboard.

The other rows of the evaluation (paper §4, Table "Baseline capability protocol", Tables 3–5):

- baselines `dart-dag`, `lip-lp`, `greedy`, `random`: their allocator (peers.sources.allocators) is the only proposal
  source (their policy takes no robot's bid as a candidate), the shared coarse gate (governor.gates.coarse) replaces
  Ω, and there is no ECT repair and no structural repair (repair "none": a lost or failed robot's active work goes
  back to the frontier through the cycle's local release). Each computes its own candidates (docs/design.md rule 14);
  DART-DAG and LiP-LP get the gate with its coarse dependency check, Greedy and Random ("Dep: N") the gate without
  it (governor.gates.coarse.coarse_gate_no_dep). They receive the same initial forest and feedback
  stream, so delayed grounding and the governor's survey branches still refresh the forest for them.
- same information: the declared site schedule (the hazard windows of `MissionDeclared.constraints`, declared in
  "declared" hazard mode) is mission specification every method receives. The baselines' planner
  (peers.sources.planning.BlockedOnlyPlanner) plans around the declared windows open at the planned start, and the coarse
  gate's passability check refuses a claimed path through a declared window open at any tick of the proposal's
  interval. What the baselines lack is the temporary-constraint ledger: sensed hazards admitted as keepouts,
  protective holds over the nodes under a hazard, and admission of reported constraints. In "sensed" hazard mode
  nothing is declared, so every method learns of a hazard only from the robots' reports.
- ablations of ours, one part swapped each: `static-graph` (forest "static": no delayed-grounding refresh, no
  surveys), `flat-bb` (blackboard "flat": no ownership or lock records anything checks — the frontier
  keeps committed work that has not started open to bids and ignores locks, the gate (governor.gates.flat) sees no locks,
  traces or taken nodes, no proposal or verification is recorded, and a second assignment of committed or running
  work is written beside the first, not refused: every robot written onto a node drives and executes, the node
  completes on the first completion and the others' work is wasted; the auditor counts each such write as a
  duplicate — governor.derive.flatboard, governor.fold.board_delta), `global-repair` (repair scope = every non-frozen node, and peers.sources.replanner
  re-optimises the not-started commitments in it), `no-verifier`
  (every proposal passes; evolve still refuses what cannot be applied), `no-structural-repair` (repair "none"),
  `no-risk-cost` (β = 0 in the declaration, so robots, repairer and Ω all price μ only).
- `noisy-agent`: ours plus an unreliable language-model-like proposer (peers.sources.noisy) whose wrong proposals Ω must
  reject; `noisy-agent-unverified` is the same method with the gate removed (every proposal accepted), so the
  two together show what Ω stops.

How coarse is the coarse gate: each baseline also runs under a gate setting (`GATE_SETTINGS`), named
`<baseline>-gate-<setting>`: `interval` is the registered baseline itself (windows and locks judged over the
proposal's whole predicted interval), `-gate-instant` judges them at the proposal's tick only
(governor.gates.coarse.coarse_gate_instant), `-gate-none` commits the allocator's output unchecked (accept_all;
evolve still refuses what the forest cannot apply). The variants are not registered (a grid of "every method"
stays what it was); `method()` builds them by name, so `run --method greedy-gate-instant` and a bench grid with
`--gate instant` both work."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from governor.cycle import DecisionCycle, Gate, Policy, ProposalSource, RepairSource
from governor.gates.coarse import (
    accept_all, coarse_gate, coarse_gate_instant, coarse_gate_no_dep, coarse_gate_no_dep_instant,
)
from governor.gates.flat import flat_gate
from governor.model import BlackboardMode
from governor.verify import verify
from peers.sources.allocators import DartDag, Greedy, LipLp, RandomAllocator
from peers.sources.noisy import NoisyAgent
from peers.sources.repairer import ScopedRepairer
from peers.sources.replanner import GlobalReplanner


@dataclass(frozen=True)
class Method:
    name: str
    description: str
    policy: Policy
    gate: Gate
    beta: float = 1.0
    allocators: Callable[[int], list[ProposalSource]] = field(default=lambda seed: [])
    repairer: Callable[[], RepairSource | None] = field(default=lambda: ScopedRepairer())

    def cycle(self, seed: int, clock: Any = None) -> DecisionCycle:
        kwargs = {} if clock is None else {"clock": clock}
        return DecisionCycle(self.policy, self.gate, allocators=self.allocators(seed), repairer=self.repairer(),
                             **kwargs)


def _baseline(name: str, description: str, make: Callable[[int], ProposalSource], *, gate: Gate = coarse_gate
              ) -> Method:
    policy = Policy(name=name, gate="coarse", repair="none", robot_bids=False)
    return Method(name=name, description=description, policy=policy, gate=gate, allocators=lambda seed: [make(seed)], repairer=lambda: None)


def _ablation(name: str, description: str, *, gate: Gate = verify, beta: float = 1.0, **policy: Any) -> Method:
    return Method(name=name, description=description, policy=Policy(name=name, **policy), gate=gate, beta=beta)


_ALL: tuple[Method, ...] = (
    Method(
        name="ours",
        description="robot bids + full verifier Ω + bounded repair + evolving forest + governed blackboard",
        policy=Policy(name="ours"),
        gate=verify,
    ),
    _baseline("dart-dag", "DART-LLM dependency-ordered dispatch + coarse gate, no repair", lambda seed: DartDag()),
    _baseline("lip-lp", "LiP-LLM assignment LP over the DAG frontier + coarse gate, no repair", lambda seed: LipLp()),
    _baseline("greedy", "globally cheapest (node, robot) pairs over all open work + coarse gate without dependency "
              "check, no repair", lambda seed: Greedy(), gate=coarse_gate_no_dep),
    _baseline("random", "seeded random capable robot per open node + coarse gate without dependency check, no "
              "repair", RandomAllocator, gate=coarse_gate_no_dep),
    _ablation("static-graph", "ours with a static forest: no delayed-grounding refresh, no surveys",
              forest="static"),
    _ablation("flat-bb", "ours on a flat blackboard: no ownership or lock records, no proposal/verification "
                         "records; a second assignment of active work is written, not refused", gate=flat_gate,
              blackboard=BlackboardMode.FLAT),
    Method(name="global-repair", description="ours with global repair: every non-frozen node in scope, not-started "
           "commitments re-optimised", policy=Policy(name="global-repair", repair="global"), gate=verify,
           repairer=lambda: GlobalReplanner()),
    Method(name="no-verifier", description="ours with a gate that accepts every proposal",
           policy=Policy(name="no-verifier", gate="none"), gate=accept_all),
    _ablation("no-structural-repair", "ours without structural repair (local release only)", repair="none"),
    _ablation("no-risk-cost", "ours with β = 0: no risk term in any travel cost", beta=0.0),
    Method(
        name="noisy-agent",
        description="ours + an unreliable language-model-like proposer (half its proposals plausible but wrong)",
        policy=Policy(name="noisy-agent"),
        gate=verify,
        allocators=lambda seed: [NoisyAgent(seed)],
    ),
    Method(
        name="noisy-agent-unverified",
        description="noisy-agent with the gate removed: the same proposals, every one accepted (no Ω)",
        policy=Policy(name="noisy-agent-unverified", gate="none"),
        gate=accept_all,
        allocators=lambda seed: [NoisyAgent(seed)],
    ),
)

METHODS: dict[str, Method] = {m.name: m for m in _ALL}


BASELINES: tuple[str, ...] = ("dart-dag", "lip-lp", "greedy", "random")
GATE_SETTINGS: tuple[str, ...] = ("interval", "instant", "none")
_GATE_MARK = "-gate-"


def gate_variant(name: str, setting: str) -> str:
    """The method name of baseline `name` under gate `setting` (`interval` is the baseline itself)."""
    return name if setting == "interval" else f"{name}{_GATE_MARK}{setting}"


def split_gate(name: str) -> tuple[str, str]:
    """(baseline, gate setting) of a method name; (name, "interval") for any name that is not a gate variant."""
    head, mark, setting = name.rpartition(_GATE_MARK)
    if mark and head in BASELINES and setting in GATE_SETTINGS[1:]:
        return head, setting
    return name, "interval"


def _variant(name: str) -> Method | None:
    head, setting = split_gate(name)
    if setting == "interval":
        return None
    base = METHODS[head]
    if setting == "none":
        gate: Gate = accept_all
    else:
        gate = coarse_gate_instant if base.gate is coarse_gate else coarse_gate_no_dep_instant
    policy = Policy(name=name, gate="none" if setting == "none" else "coarse", repair="none", robot_bids=False)
    return Method(name=name, description=f"{base.description}; gate setting {setting}", policy=policy, gate=gate,
                  allocators=base.allocators, repairer=base.repairer)


def method(name: str) -> Method:
    """The method called `name`, a registered one or a baseline's gate variant (KeyError lists the known ones)."""
    found = METHODS.get(name) or _variant(name)
    if found is None:
        raise KeyError(f"unknown method {name!r}; known: {', '.join(sorted(METHODS))}, and "
                       f"<baseline>{_GATE_MARK}instant|none for a baseline in {', '.join(BASELINES)}")
    return found
