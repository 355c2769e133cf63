"""The governor's own proposal source: bounded diagnostic branches for work nobody can ground yet.

An ungrounded executable node whose predecessors are all done cannot become ready until something observes its
site, and no bid can be made for it. So, each epoch of an evolving forest, the decision cycle asks this source for
at most `Policy.surveys_per_epoch` DIAGNOSE proposals: each inserts one survey node (`diag.<node>.<k>`) near the
node's expected site; the robot that drives there senses the site and its observation grounds the node. A survey
that ends without grounding it, or that nobody could take for SURVEY_STALE_EPOCHS, is followed by the next point
of a deterministic search pattern (the hint, then rings of 8 points), at most SURVEY_ATTEMPTS points per node.

Survey and scout nodes (`scout.` nodes are inserted by robots' own DIAGNOSE bids for unknown ground) are
diagnostic: an untaken one is not mission work, so `is_diagnostic` (governor.state.counts, where every count is
defined) keeps them out of "is the mission done"."""

from __future__ import annotations

import math

from governor.model import (
    Anchor,
    Attributes,
    Contract,
    Node,
    NodeSpec,
    NodeState,
    Trigger,
    cell_at,
)
from governor.proposals import ForestDelta, NodeChange, Proposal, ProposalKind
from governor.state.forest import preds_done
from governor.state.state import State

SURVEY_RING_M = 4.0  # spacing of the search pattern around a site hint
SURVEY_ATTEMPTS = 25
SURVEY_STALE_EPOCHS = 10  # a survey nobody could take for this long is abandoned for the next search point


def survey_point(hint: tuple[float, float], k: int) -> tuple[float, float]:
    """The k-th point of the search pattern: the hint itself, then rings of 8 points every SURVEY_RING_M metres."""
    if k == 0:
        return hint
    ring, slot = (k - 1) // 8 + 1, (k - 1) % 8
    angle = slot * math.pi / 4 + (ring % 2) * math.pi / 8
    return (hint[0] + ring * SURVEY_RING_M * math.cos(angle), hint[1] + ring * SURVEY_RING_M * math.sin(angle))


class SurveySource:
    """The survey proposal source of an evolving forest: at most `per_epoch` DIAGNOSE proposals per epoch."""

    name = "governor"

    def __init__(self, per_epoch: int) -> None:
        self.per_epoch = per_epoch

    def propose(self, state: State, frontier: tuple[str, ...]) -> list[Proposal]:
        """Survey proposals for ungrounded work (the frontier plays no part: such work is never on it)."""
        return survey_proposals(state, self.per_epoch)


def survey_proposals(s: State, limit: int) -> list[Proposal]:
    """Up to `limit` surveys, one per ungrounded executable node whose predecessors are all done (in id order)."""
    if limit <= 0:
        return []
    out: list[Proposal] = []
    open_ = NodeState.OPEN
    waiting = sorted(n for n, v in s.forest.nodes.items() if v.attrs is None and v.state is open_ and v.executable)
    for nid in waiting:
        node = s.forest.nodes[nid]
        if node.contract.site_hint is None or node.parent is None or not preds_done(s.forest.nodes, node):
            continue
        p = _survey(s, node)
        if p is not None:
            out.append(p)
            if len(out) >= limit:
                break
    return out


def _survey(s: State, node: Node) -> Proposal | None:
    """The next survey of `node`: none while the last one is pending, else the next search point not blocked."""
    assert node.parent is not None and node.contract.site_hint is not None
    nid, prefix = node.id, f"diag.{node.id}."
    tried = sorted((c for c in s.forest.nodes[node.parent].children if c.startswith(prefix)),
                   key=lambda c: int(c[len(prefix):]))
    last = s.forest.nodes[tried[-1]] if tried else None
    changes: tuple[NodeChange, ...] = ()
    if last is not None and last.state is not NodeState.COMPLETED:
        anchor = last.contract.anchor
        stale = last.state is NodeState.READY and anchor is not None and (
            s.clock.tick - anchor.earliest >= SURVEY_STALE_EPOCHS * s.mission.params.epoch_ticks)
        if not stale:
            return None
        changes = (NodeChange(node=last.id, trigger=Trigger.ABANDON),)  # nobody could reach it: move on
    k = int(tried[-1][len(prefix):]) + 1 if tried else 0
    found = _search_point(s, node.contract.site_hint, k)
    if found is None:
        return None
    k, point = found
    diag = f"{prefix}{k}"
    spec = NodeSpec(id=diag, parent=node.parent, tree=node.tree, executable=True,
                    contract=Contract(summary=f"diagnostic survey of {nid}", anchor=Anchor(earliest=s.clock.tick)),
                    attrs=Attributes(x=point[0], y=point[1], caps=(), work=1.0, energy=0.0))
    scope = {diag, nid, node.parent} | {c.node for c in changes}
    return Proposal(id=f"survey-{diag}", kind=ProposalKind.DIAGNOSE, source="governor", version=s.version,
                    scope=tuple(sorted(scope)), delta_f=ForestDelta(changes=changes, insert=(spec,)),
                    cost=0.0, rationale=f"observe the site of ungrounded {nid}")


def _search_point(s: State, hint: tuple[float, float], k: int) -> tuple[int, tuple[float, float]] | None:
    """The first search point from the k-th on, clamped to the map, whose cell is not known blocked."""
    world = s.belief.world
    while k < SURVEY_ATTEMPTS:
        x, y = survey_point(hint, k)
        if world is not None:
            x = min(max(x, 0.0), world.mu_e.width * world.mu_e.cell_m - 1e-6)
            y = min(max(y, 0.0), world.mu_e.height * world.mu_e.cell_m - 1e-6)
            cell = cell_at(world.mu_e.width, world.mu_e.height, world.mu_e.cell_m, x, y)
            if cell in s.belief.blocked:
                k += 1
                continue
        return k, (x, y)
    return None
