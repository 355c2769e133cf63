"""Scheduled disturbances, drawn from the scenario seed.

Why: Table 2 varies disturbance pressure per scenario ("no scheduled fault", "scheduled faults", "frequent
faults"). A fault schedule is data (integer ticks) fixed at generation time, so a live run, a replay and an auditor
see the same disturbances. Path blocks are placed on the straight line between a robot start and a task site, where
planned paths actually go; hazards are rectangles with a lifetime, which is what becomes a scene-temporary
constraint once a robot reports it.
"""

from __future__ import annotations

import numpy as np

from sim2d.scenario import Fault, FaultKind, Point, Rect

KINDS: tuple[FaultKind, ...] = ("breakdown", "energy_anomaly", "task_failure", "path_block", "hazard")


def schedule(
    rng: np.random.Generator,
    *,
    n: int,
    mix: tuple[float, float, float, float, float],
    horizon: int,
    robot_ids: tuple[str, ...],
    task_ids: tuple[str, ...],
    starts: tuple[Point, ...],
    sites: tuple[Point, ...],
    size_m: tuple[float, float],
    block_m: float,
    hazard_m: float,
) -> tuple[Fault, ...]:
    """`n` faults whose kinds follow `mix` (weights in KINDS order), sorted by (tick, id)."""
    if n <= 0:
        return ()
    weights = np.asarray(mix, dtype=np.float64)
    kinds = rng.choice(len(KINDS), size=n, p=weights / weights.sum())
    ticks = np.sort(rng.integers(horizon // 20, horizon, size=n))
    w, h = size_m
    out: list[Fault] = []
    for i, (k, tick) in enumerate(zip(kinds.tolist(), ticks.tolist(), strict=True)):
        kind = KINDS[int(k)]
        fid = f"f{i + 1:02d}"
        if kind == "breakdown":
            lifetime = None if rng.random() < 0.25 else int(rng.integers(horizon // 40, horizon // 8))
            out.append(Fault(id=fid, kind=kind, tick=int(tick), robot=str(rng.choice(robot_ids)), lifetime=lifetime))
        elif kind == "energy_anomaly":
            out.append(
                Fault(
                    id=fid,
                    kind=kind,
                    tick=int(tick),
                    robot=str(rng.choice(robot_ids)),
                    magnitude=float(np.round(rng.uniform(0.08, 0.25), 3)),
                )
            )
        elif kind == "task_failure":
            out.append(Fault(id=fid, kind=kind, tick=int(tick), task=str(rng.choice(task_ids))))
        else:
            a = starts[int(rng.integers(len(starts)))]
            b = sites[int(rng.integers(len(sites)))]
            f = rng.uniform(0.35, 0.65)
            cx, cy = a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])
            half = (block_m if kind == "path_block" else hazard_m) / 2.0
            rect = Rect(
                x0=float(np.round(max(0.0, cx - half), 2)),
                y0=float(np.round(max(0.0, cy - half), 2)),
                x1=float(np.round(min(w, cx + half), 2)),
                y1=float(np.round(min(h, cy + half), 2)),
            )
            lifetime = int(rng.integers(horizon // 20, horizon // 5)) if kind == "hazard" else None
            out.append(Fault(id=fid, kind=kind, tick=int(tick), rect=rect, lifetime=lifetime))
    return tuple(out)
