"""Scheduled disturbances, drawn from the scenario seed.

Why: Table 2 varies disturbance pressure per scenario ("no scheduled fault", "scheduled faults", "frequent
faults"). A fault schedule is data (integer ticks) fixed at generation time, so a live run, a replay and an auditor
see the same disturbances. Path blocks are placed on the straight line between a robot start and a task site, where
planned paths actually go; hazards are rectangles with a lifetime, which is what becomes a scene-temporary
constraint once a robot reports it.

A fault is named on a command line (`forestboard fork --fault / --without-fault`) as `TARGET:KIND@TICK[/ARG]`
(`r05:breakdown@3100/400`, `r09:energy_anomaly@2706/0.2`, `s7.structure.05:task_failure@2720`) or by its id in
the schedule (`f03`); `describe` writes a fault the same way. `revised` is the one rule for a schedule with faults
taken out and put in; the robots' worlds (`Truth.reschedule`) and the auditor apply it alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import msgspec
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


# -- a fault named on a command line, and a schedule revised from a tick on ---------------------------------------

CHANGEABLE: tuple[FaultKind, ...] = ("breakdown", "energy_anomaly", "task_failure")
DEFAULT_ANOMALY = 0.15  # the share of its capacity an added energy anomaly takes when the spec names none


class FaultSpecError(ValueError):
    """A fault spec that does not parse, or names no fault (or several) of a schedule."""


class FaultSpec(msgspec.Struct, frozen=True, kw_only=True):
    """`TARGET:KIND@TICK[/ARG]` (or a schedule id such as `f07`), parsed: see `parse_spec`."""

    text: str
    id: str | None = None
    target: str | None = None
    kind: str | None = None
    tick: int | None = None
    arg: float | None = None


def parse_spec(text: str) -> FaultSpec:
    """A fault spec: `r05:breakdown@400` (r05 breaks down at tick 400 for good), `r05:breakdown@400/120` (for 120
    ticks), `r05:energy_anomaly@400/0.2` (loses 0.2 of its capacity), `t012:task_failure@400` (the first execution
    of t012 finishing at or after tick 400 fails), or a schedule id `f07`; `@TICK` may be left out when the spec
    names a fault of the seeded schedule (then it must match one fault). FaultSpecError with the reason otherwise."""
    s = text.strip()
    if s and ":" not in s and "@" not in s:
        return FaultSpec(text=text, id=s)
    head, _, tail = s.partition("@")
    target, colon, kind = head.partition(":")
    if not colon or not target or kind not in KINDS:
        raise FaultSpecError(f"fault spec {text!r}: expected TARGET:KIND@TICK[/ARG] with KIND one of "
                             f"{', '.join(KINDS)} (e.g. r05:breakdown@400), or a fault id such as f07")
    tick: int | None = None
    arg: float | None = None
    if tail:
        when, slash, extra = tail.partition("/")
        try:
            tick = int(when)
            arg = float(extra) if slash else None
        except ValueError:
            raise FaultSpecError(f"fault spec {text!r}: the tick after @ must be an integer and the value after "
                                 f"/ a number") from None
        if tick < 0 or (arg is not None and not arg > 0):
            raise FaultSpecError(f"fault spec {text!r}: the tick must be >= 0 and the value after / positive")
    return FaultSpec(text=text, target=target, kind=kind, tick=tick, arg=arg)


def matching(faults: tuple[Fault, ...], spec: FaultSpec, from_tick: int) -> Fault:
    """The one fault of `faults` that `spec` names (ticks before `from_tick` excluded when no tick is given)."""
    if spec.id is not None:
        found = [f for f in faults if f.id == spec.id]
    else:
        found = [f for f in faults if f.kind == spec.kind and spec.target in (f.robot, f.task)
                 and (f.tick == spec.tick if spec.tick is not None else f.tick >= from_tick)]
    if len(found) != 1:
        listed = ", ".join(describe(f) for f in faults if f.kind in CHANGEABLE) or "none"
        what = "no fault" if not found else f"{len(found)} faults"
        raise FaultSpecError(f"fault spec {spec.text!r} names {what} of the seeded schedule (its robot and task "
                             f"faults: {listed})")
    return found[0]


def added_fault(spec: FaultSpec, fid: str) -> Fault:
    """The fault `spec` adds to a schedule, with id `fid` (FaultSpecError for a spec that cannot be added)."""
    if spec.kind not in CHANGEABLE or spec.tick is None or spec.target is None:
        raise FaultSpecError(f"fault spec {spec.text!r}: a fault added is TARGET:KIND@TICK[/ARG] with KIND one of "
                             f"{', '.join(CHANGEABLE)}")
    if spec.kind == "breakdown":
        return Fault(id=fid, kind="breakdown", tick=spec.tick, robot=spec.target,
                     lifetime=None if spec.arg is None else int(spec.arg))
    if spec.kind == "energy_anomaly":
        return Fault(id=fid, kind="energy_anomaly", tick=spec.tick, robot=spec.target,
                     magnitude=DEFAULT_ANOMALY if spec.arg is None else float(spec.arg))
    return Fault(id=fid, kind="task_failure", tick=spec.tick, task=spec.target)


def describe(f: Fault) -> str:
    """A fault in the spec language, with its id: `f07 r05:breakdown@400/120`."""
    arg = f"/{f.lifetime}" if f.kind == "breakdown" and f.lifetime is not None else (
        f"/{f.magnitude:g}" if f.kind == "energy_anomaly" else "")
    return f"{f.id} {f.robot or f.task or 'site'}:{f.kind}@{f.tick}{arg}"


def revised(faults: tuple[Fault, ...], removed: Iterable[str], added: Iterable[Mapping[str, Any]]) -> tuple[Fault, ...]:
    """The schedule without the faults whose ids are `removed`, with the faults `added` (Fault fields), sorted by
    (tick, id) as `schedule` sorts them."""
    gone = set(removed)
    out = [f for f in faults if f.id not in gone] + [msgspec.convert(dict(a), Fault) for a in added]
    return tuple(sorted(out, key=lambda f: (f.tick, f.id)))
