"""Seeded fault schedules: what the campaign does to a mission, when, and for how long, drawn from one seed so a
failing run is re-run exactly from its file (FoundationDB's and TigerBeetle's rule: a failure is its seed).

A schedule holds 1–4 faults, which may overlap. Each names its kind, its target (a robot id, "governor" or
"router"), the ledger seq at which it starts — a point in the mission's progress, not a time, so a schedule hits
the same moment of a lockstep mission on a fast machine and on a loaded one — and its duration in seconds (the
leases and grace periods it plays against are wall time):

- kill: SIGKILL. A robot stays dead (it must be lost and its work repaired); the governor is restarted with
  `--resume` after the duration; the router is restarted on the same port after the duration.
- pause: SIGSTOP, then SIGCONT after the duration (robot, governor or router).
- partition: the target's link through its proxy cut (down), then given back (up).
- slow: the target's link given latency and a bandwidth limit for the duration.
- stall: nothing flows on the target's link for the duration; no byte is lost.

The schedule is JSON beside the ledger, never in it: the ledger stays the mission's record."""

from __future__ import annotations

import json
import random
from dataclasses import asdict, dataclass, field
from pathlib import Path

KINDS = ("kill", "pause", "partition", "slow", "stall")
TARGETS_OF = {
    "kill": ("robot", "governor", "router"),
    "pause": ("robot", "governor", "router"),
    "partition": ("robot", "governor"),
    "slow": ("robot", "governor"),
    "stall": ("robot", "governor"),
}


@dataclass(frozen=True)
class Fault:
    """One fault: `kind` done to `target` once the ledger holds `at_seq` events, for `duration_s` seconds."""

    kind: str
    target: str
    at_seq: int
    duration_s: float
    latency_s: float = 0.0  # slow only
    bandwidth: float = 0.0  # slow only, bytes per second

    def describe(self) -> str:
        """One short line, e.g. `pause router @1200 15.0s`."""
        return f"{self.kind} {self.target} @{self.at_seq} {self.duration_s:.1f}s"


@dataclass(frozen=True)
class Schedule:
    """The faults of one mission, and what they were drawn from."""

    scenario: str
    seed: int  # the mission's seed
    schedule_seed: int
    faults: tuple[Fault, ...] = field(default_factory=tuple)

    def total_s(self) -> float:
        """The faults' total time (their durations added)."""
        return sum(f.duration_s for f in self.faults)

    def write(self, path: Path) -> None:
        """Write the schedule as JSON to `path`."""
        path.write_text(json.dumps(asdict(self), indent=1) + "\n")


def read_schedule(path: Path) -> Schedule:
    """The schedule in the JSON file `path` (ValueError when it is not one)."""
    try:
        data = json.loads(path.read_text())
        faults = tuple(Fault(**f) for f in data.pop("faults"))
        schedule = Schedule(**data, faults=faults)
    except (OSError, json.JSONDecodeError, TypeError, KeyError, AttributeError) as err:
        raise ValueError(f"{path}: not a fault schedule ({err})") from None
    bad = [f.kind for f in faults if f.kind not in KINDS]
    if bad:
        raise ValueError(f"{path}: unknown fault kinds {bad}; known: {', '.join(KINDS)}")
    return schedule


def generate_schedule(scenario: str, seed: int, schedule_seed: int, robots: tuple[str, ...],
                      kinds: tuple[str, ...] = KINDS, events: int = 3000) -> Schedule:
    """1–4 faults of `kinds` drawn from `schedule_seed`, each starting between 5% and 75% of `events` (the
    unfaulted mission's ledger length). At most one kill of a robot per schedule, so a schedule never kills the
    whole team."""
    rng = random.Random(f"{scenario}:{seed}:{schedule_seed}")
    faults: list[Fault] = []
    killed_robot = False
    for _ in range(rng.randint(1, 4)):
        kind = rng.choice(kinds)
        role = rng.choice(TARGETS_OF[kind])
        if kind == "kill" and role == "robot":
            if killed_robot:
                role = "governor"
            killed_robot = True
        target = rng.choice(robots) if role == "robot" else role
        at = rng.randint(max(2, events // 20), max(2, events * 3 // 4))
        duration = round(rng.choice((rng.uniform(1.0, 5.0), rng.uniform(5.0, 16.0))), 1)
        slow = kind == "slow"
        faults.append(Fault(kind=kind, target=target, at_seq=at, duration_s=duration,
                            latency_s=round(rng.uniform(0.05, 0.4), 3) if slow else 0.0,
                            bandwidth=float(rng.choice((50_000, 200_000, 1_000_000))) if slow else 0.0))
    faults.sort(key=lambda f: (f.at_seq, f.kind, f.target))
    return Schedule(scenario=scenario, seed=seed, schedule_seed=schedule_seed, faults=tuple(faults))
