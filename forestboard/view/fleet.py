"""The robots of a mission view between its records: interpolated poses with headings, and a status per robot.

Pure functions of a `replay.views.MissionView` (no drawing, no foxglove); forestboard/view/foxglove.py turns them
into messages for the export, the playback server and the live stream.

- Poses: a robot reports once per epoch (10 s of simulated time in the factory). Between two recorded poses of
  the same robot, `pose_samples` places it on the straight segment between them, at every multiple of
  1/`hz` seconds of simulated time (POSE_HZ by default; `hz` 0 gives the recorded poses alone). Nothing is
  placed after a robot's last recorded pose: the view never invents where a robot will be. The heading is the
  direction of motion of the segment; a robot standing still keeps the heading it had (0, along +x, at start).
- Footprint: every robot is a circle of `sim2d.scenario.ROBOT_RADIUS_M` (the world's own body shape).
- Status (`/robots/status`, JSON): at each recorded tick, every robot's reported state, its energy as a
  percentage of its capacity (the declaration's capacity is the energy the view records at tick 0), the node it
  reported, and its queue: the nodes committed to it whose commitment has not ended, in start order."""

from __future__ import annotations

import math
from collections import defaultdict
from typing import Any

from replay.views import MissionView, Pose
from sim2d.scenario import ROBOT_RADIUS_M

POSE_HZ = 5.0  # interpolated poses per second of simulated time
ENERGY_SCHEMA_TITLE = "forestboard.RobotEnergy"
STATUS_SCHEMA_TITLE = "forestboard.FleetStatus"
FOOTPRINT_RADIUS_M = ROBOT_RADIUS_M

Sample = tuple[str, float, float, float]  # (robot, x, y, heading in radians from +x)


def _ns(view: MissionView, tick: int) -> int:
    return int(round(tick * view.tick_s * 1e9))


def pose_samples(view: MissionView, hz: float = POSE_HZ) -> list[tuple[int, list[Sample]]]:
    """(log time ns, the robots placed then) in time order: every recorded pose, and with `hz` > 0 the poses
    interpolated between two recorded poses of a robot at every multiple of 1/hz s. A robot appears at a time
    only between its first and its last recorded pose."""
    at: dict[int, list[Sample]] = defaultdict(list)
    step = int(round(1e9 / hz)) if hz > 0 else 0
    for robot, poses in sorted(view.poses.items()):
        heading = 0.0
        for a, b in zip(poses, poses[1:], strict=False):
            t0, t1 = _ns(view, a.tick), _ns(view, b.tick)
            if t1 <= t0:
                continue
            dx, dy = b.x - a.x, b.y - a.y
            moving = math.hypot(dx, dy) > 1e-9
            if moving:
                heading = math.atan2(dy, dx)
            at[t0].append((robot, a.x, a.y, heading))
            if step:
                for t in range((t0 // step + 1) * step, t1, step):
                    f = (t - t0) / (t1 - t0)
                    at[t].append((robot, a.x + f * dx, a.y + f * dy, heading))
        if poses:
            last = poses[-1]
            at[_ns(view, last.tick)].append((robot, last.x, last.y, heading))
    return [(t, _dedup(at[t])) for t in sorted(at)]


def poses_known_until(view: MissionView) -> int:
    """The log time (ns) of the latest robot report: every pose sample up to it is final (a later report only
    adds samples after it, as long as the robots report together, as they do in lockstep)."""
    return max((_ns(view, ps[-1].tick) for ps in view.poses.values() if ps), default=0)


def _dedup(samples: list[Sample]) -> list[Sample]:
    """One sample per robot (the last one given: two records of a robot at one tick keep the later)."""
    return sorted({s[0]: s for s in samples}.values())


def heading_quaternion(heading: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by `heading` about +z."""
    return (0.0, 0.0, math.sin(heading / 2), math.cos(heading / 2))


def energy_schema(view: MissionView) -> dict[str, Any]:
    """The JSON schema of `/energy`: the tick, the simulated time, and one number per robot."""
    props: dict[str, Any] = {
        "tick": {"type": "integer", "description": "simulation tick"},
        "time_s": {"type": "number", "description": "simulated time in seconds"},
    }
    for r in view.robots:
        props[r] = {"type": "number", "description": f"energy left on robot {r} (scenario energy unit)"}
    return {"title": ENERGY_SCHEMA_TITLE, "type": "object", "properties": props,
            "required": ["tick", "time_s", *view.robots]}


def status_schema() -> dict[str, Any]:
    """The JSON schema of `/robots/status`: one entry per robot, for a fleet panel (Foxglove's Table or Raw
    Messages panel)."""
    robot = {"type": "object", "required": ["id", "state", "energy_pct", "node", "queue"], "properties": {
        "id": {"type": "string", "description": "robot id"},
        "state": {"type": "string", "description": "the state the robot reported (idle, moving, working, ...)"},
        "energy": {"type": "number", "description": "energy left (scenario energy unit)"},
        "energy_pct": {"type": "number", "description": "energy left, percent of the robot's capacity"},
        "node": {"type": ["string", "null"], "description": "the node the robot reported working on"},
        "queue": {"type": "array", "items": {"type": "string"},
                  "description": "nodes committed to the robot and not ended, in start order"},
    }}
    return {"title": STATUS_SCHEMA_TITLE, "type": "object", "required": ["tick", "time_s", "robots"],
            "properties": {"tick": {"type": "integer", "description": "simulation tick"},
                           "time_s": {"type": "number", "description": "simulated time in seconds"},
                           "robots": {"type": "array", "items": robot}}}


def status_records(view: MissionView) -> list[tuple[int, dict[str, Any]]]:
    """(log time ns, fleet status) at every tick some robot reported, each robot at its latest report."""
    at: dict[int, dict[str, Pose]] = defaultdict(dict)
    for robot, poses in view.poses.items():
        for p in poses:
            at[p.tick][robot] = p
    capacity = {r: ps[0].energy if ps and ps[0].tick == 0 else 0.0 for r, ps in view.poses.items()}
    theirs: dict[str, list[Any]] = defaultdict(list)
    for cm in sorted(view.commitments, key=lambda c: (c.start, c.node)):
        for r in cm.robots:
            theirs[r].append(cm)
    out, latest = [], {}
    order = {r: k for k, r in enumerate(view.robots)}
    for tick in sorted(at):
        latest.update(at[tick])
        robots = [_robot_status(r, p, capacity.get(r, 0.0), theirs[r], tick)
                  for r, p in sorted(latest.items(), key=lambda rp: (order.get(rp[0], len(order)), rp[0]))]
        out.append((_ns(view, tick), {"tick": tick, "time_s": view.seconds(tick), "robots": robots}))
    return out


def _robot_status(robot: str, pose: Pose, capacity: float, commitments: list[Any], tick: int) -> dict[str, Any]:
    queue = [cm.node for cm in commitments if cm.tick <= tick and (cm.ended is None or tick < cm.ended)]
    return {"id": robot, "state": str(pose.status), "energy": pose.energy,
            "energy_pct": round(100.0 * pose.energy / capacity, 1) if capacity > 0 else 0.0,
            "node": pose.node, "queue": queue}
