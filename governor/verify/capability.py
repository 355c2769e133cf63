"""Ω_cap, capability (appendix table): a committed node's owners are exactly the coalition; every owner of a task
update exists, is available (neither lost nor broken), is a member of the coalition and a candidate allowed by
ζ(v); together the owners cover κ_v and are at least the team size; owners are set only on committed work and never
stripped from active work."""

from __future__ import annotations

from governor.model import UNAVAILABLE
from governor.verify.context import Ctx



def check(c: Ctx) -> str | None:
    """Ω_cap: each assigned coalition exists, is available, covers κ_v, is large enough and allowed by ζ(v)."""
    p, s = c.p, c.s
    coalition = tuple(p.coalition)
    members = set(coalition)
    if len(members) != len(coalition):
        return "coalition lists a robot twice"
    if c.dup_tasks:
        return f"task update for {c.dup_tasks[0]} repeats"
    for nid in c.commits:
        u = c.tasks.get(nid)
        if not coalition:
            return f"empty coalition for {nid}"
        if u is None or not u.owner:
            return f"no owners recorded for committed node {nid}"
        if set(u.owner) != members or len(u.owner) != len(coalition):
            return f"owners of {nid} {list(u.owner)} differ from the coalition {list(coalition)}"
    for u in p.delta_b.tasks:
        node = s.forest.nodes.get(u.node)
        if node is None or not node.executable:
            return f"task update for {'unknown' if node is None else 'composite'} node {u.node}"
        if not u.owner:
            if c.active_after(u.node):
                return f"task update strips the owners of active node {u.node}"
            continue
        if not c.active_after(u.node):
            return f"owners set on {u.node}, which is not committed"
        if node.attrs is None:
            return f"{u.node} is not grounded"
        if len(set(u.owner)) != len(u.owner):
            return f"owners of {u.node} repeat a robot"
        caps: set[str] = set()
        for rid in u.owner:
            robot = s.board.robots.get(rid)
            if robot is None:
                return f"unknown robot {rid}"
            if robot.status in UNAVAILABLE:
                return f"robot {rid} is {robot.status}"
            if rid not in members:
                return f"owner {rid} of {u.node} is not in the coalition"
            cand = node.contract.candidates
            if cand and rid not in cand:
                return f"robot {rid} is not a candidate for {u.node}"
            caps.update(robot.caps)
        if len(u.owner) < node.attrs.team:
            return f"{u.node} needs a team of {node.attrs.team}, coalition has {len(u.owner)}"
        missing = sorted(set(node.attrs.caps) - caps)
        if missing:
            return f"coalition for {u.node} lacks {', '.join(missing)}"
    return None
