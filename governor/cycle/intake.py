"""Intake: every identity, staleness and ownership check on what peers send, each made once, at the one moment
it can be made.

On arrival (the governor service calls these as bytes come off the bus, before the lockstep barrier counts an
answer): the key names the sender, so a bid or proposal claiming another source is spoofed (`forged_bids`,
`proposal_refusal`, `answer_proposals`), and a report, proposal or declared source's answer for another epoch than
the open one is stale (`stale_report`, `proposal_refusal`, `answer_refusal`), and an agent's answer whose view is
not the one the governor rebuilds from its own State at the epoch's opening is a `view-mismatch` (`view_refusal`):
what the ledger says the agent was shown is checked, never the agent's word. Such refusals are recorded first in the epoch, and a refused report is no answer.

On recording (the decision cycle, in canonical order, robot id): a report is refused as a whole when its feedback
names another robot, comes from an unknown or lost robot, is about another epoch than the report, or carries
non-finite or malformed numbers (`refusal`); a refused report applies nothing, and its bids go with it. An accepted
report is recorded as its FeedbackRecorded event, then turned into the node transitions it implies — only for
nodes the reporter owns (on a governed blackboard) and only when the transition table allows them; a START of work
that is already running is a repeat, not an error. What the robot observed follows: a site observation grounds
(or expands) an ungrounded node through the verified NodeGrounded event, a hazard goes to the constraint
lifecycle. Every refusal is an InputRejected record with its reason, never a silent drop.

`record_report` and `record_lost` return the nodes they disturb: failed work, and the active work of a robot that
reports itself broken or is found lost."""

from __future__ import annotations

import math

import msgspec

from governor.cycle.constraints import admit_hazard
from governor.derive.agent_view import agent_view, view_digest
from governor.cycle.epoch import Epoch
from governor.cycle.owners import OwnerIndex
from governor.cycle.policy import ForestMode, Policy
from governor.events import (
    OUTCOME_CAP,
    RESPONSE_CAP,
    AgentAnswered,
    FeedbackRecorded,
    NodeGrounded,
    HazardSeen,
    NodeTransitioned,
    RobotLost,
    SiteSeen,
    TerrainMeasured,
)
from governor.messages import AgentSaid, ProposalMessage, Report, SourceAnswer
from governor.proposals import Proposal
from governor.state.belief import terrain_problem
from governor.model import TRANSITIONS, BlackboardMode, NodeState, RobotStatus, Trigger
from governor.state.state import State


def stale_report(report: Report, epoch: int) -> str | None:
    """On arrival: why a report is not for the open epoch, or None."""
    if report.epoch == epoch:
        return None
    return f"stale: report for epoch {report.epoch}, open epoch is {epoch}"


def forged_bids(peer: str, report: Report) -> tuple[Report, str | None]:
    """On arrival: the report without bids in another source's name, and why any were dropped."""
    spoofed = sorted({b.source for b in report.bids if b.source != peer})
    if not spoofed:
        return report, None
    kept = msgspec.structs.replace(report, bids=tuple(b for b in report.bids if b.source == peer))
    return kept, f"spoofed: bids claim source {', '.join(map(repr, spoofed))}"


def proposal_refusal(peer: str, msg: ProposalMessage, epoch: int) -> str | None:
    """On arrival: why a proposal from `peer` is refused (another source's name, another epoch), or None."""
    if msg.proposal.source != peer:
        return f"spoofed: proposal claims source {msg.proposal.source!r}"
    if msg.epoch != epoch:
        return f"stale: proposal for epoch {msg.epoch}, open epoch is {epoch}"
    return None


def answer_refusal(source: str, answer: SourceAnswer, epoch: int) -> str | None:
    """On arrival: why a declared source's answer as a whole is not for the open epoch, or None."""
    if answer.epoch == epoch:
        return None
    return f"stale: answer for epoch {answer.epoch}, open epoch is {epoch}"


def answer_proposals(source: str, answer: SourceAnswer) -> tuple[list[Proposal], list[str]]:
    """On arrival: the proposals of an answer for the open epoch that the source may make, and why each other was
    refused (a proposal in another source's name is spoofed, exactly as `proposal_refusal` judges it)."""
    kept: list[Proposal] = []
    refused: list[str] = []
    for p in answer.proposals:
        why = proposal_refusal(source, ProposalMessage(epoch=answer.epoch, proposal=p), answer.epoch)
        if why is None:
            kept.append(p)
        else:
            refused.append(why)
    return kept, refused


def view_refusal(state: State, frontier: tuple[str, ...], source: str, said: AgentSaid) -> str | None:
    """On arrival: why what an agent says it was shown is not the view of `state` (the epoch's opening, whose
    EpochStarted offered `frontier`) for `source`, or None. A view of another version is stale."""
    if said.version != state.version:
        return (f"view-mismatch: view stated at version {said.version}, the epoch opened at version "
                f"{state.version}")
    if said.view_digest != view_digest(agent_view(state, source, frontier)):
        return f"view-mismatch: the digest is not that of the view at version {state.version}"
    return None


def agent_answered(source: str, epoch: int, said: AgentSaid, proposals: list[Proposal]) -> AgentAnswered:
    """On arrival: the record of what a source's model said, cut to the documented caps (a longer response is
    recorded `truncated`), with the ids of the proposals the answer brought to the epoch."""
    return AgentAnswered(epoch=epoch, source=source, view_digest=said.view_digest[:64],
                         outcome=said.outcome[:OUTCOME_CAP], response=said.response[:RESPONSE_CAP],
                         truncated=len(said.response) > RESPONSE_CAP, detail=said.detail[:10 * OUTCOME_CAP],
                         proposals=tuple(p.id for p in proposals))


def record_lost(ep: Epoch, owners: OwnerIndex, rid: str, reason: str) -> set[str]:
    """RobotLost for a known robot not lost yet; its active work is disturbed."""
    robot = ep.state.board.robots.get(rid)
    if robot is None or robot.status is RobotStatus.LOST:
        return set()
    ep.emit(RobotLost(robot=rid, epoch=ep.epoch, reason=reason))
    return owners.active_of(ep.state, rid)


def record_report(ep: Epoch, policy: Policy, owners: OwnerIndex, rid: str, rep: Report) -> set[str]:
    """Record one robot's report (or refuse it whole); the nodes it disturbs."""
    why = refusal(ep.state, ep.epoch, rid, rep)
    if why is not None:
        ep.refused.add(rid)
        ep.reject(rid, "feedback", why)
        return set()
    fb = rep.feedback
    ep.emit(fb)  # nothing else in recording feedback can fail, so no fork is needed
    disturbed = _transitions(ep, policy, rid, fb)
    if fb.status is RobotStatus.BROKEN:
        disturbed |= owners.active_of(ep.state, rid)
    for ob in fb.observations:
        if isinstance(ob, SiteSeen):
            _ground(ep, policy, rid, ob, fb.tick)
        elif isinstance(ob, HazardSeen):
            admit_hazard(ep, rid, ob.cells, ob.until, ob.node)
    return disturbed


def refusal(s: State, epoch: int, rid: str, rep: Report) -> str | None:
    """On recording: why a report (feedback and bids) is refused as a whole, or None. That the report is for the
    open epoch was checked on arrival; here its feedback must be about that epoch too."""
    fb = rep.feedback
    if fb.robot != rid:
        return f"spoofed: report names robot {fb.robot!r}"
    if rid not in s.board.robots:
        return "unknown robot"
    if s.board.robots[rid].status is RobotStatus.LOST:
        return "robot was declared lost"
    if fb.epoch != epoch:
        return f"stale: report for epoch {fb.epoch}, open epoch is {epoch}"
    if not all(math.isfinite(v) for v in (fb.x, fb.y, fb.energy, fb.progress)) or fb.energy < 0:
        return "malformed: non-finite or negative pose/energy/progress"
    for ob in fb.observations:
        why = terrain_problem(s.belief.world, ob) if isinstance(ob, TerrainMeasured) else None
        if why is not None:
            return why
    return None


def _transitions(ep: Epoch, policy: Policy, rid: str, fb: FeedbackRecorded) -> set[str]:
    """The START, COMPLETE and FAIL transitions a feedback implies; the nodes that failed."""
    failed: set[str] = set()
    for nodes, trigger in ((fb.started, Trigger.START), (fb.completed, Trigger.COMPLETE), (fb.failed, Trigger.FAIL)):
        for nid in sorted(set(nodes)):
            if not _owned(policy, ep.state, nid, rid):
                ep.reject(rid, "feedback", f"not owner: {trigger.value} of {nid!r}")
                continue
            node = ep.state.forest.nodes[nid]
            if trigger is Trigger.START and node.state is not NodeState.COMMITTED:
                continue
            if (node.state, trigger) not in TRANSITIONS:
                ep.reject(rid, "feedback", f"illegal: {trigger.value} of {nid!r} in {node.state.value}")
                continue
            ep.emit(NodeTransitioned(node=nid, trigger=trigger, tick=fb.tick, robot=rid))
            if trigger is Trigger.FAIL:
                failed.add(nid)
    return failed


def _owned(policy: Policy, s: State, nid: str, rid: str) -> bool:
    """Whether `rid` may report on `nid` (a flat blackboard keeps no owners, so any robot may)."""
    if nid not in s.forest.nodes:
        return False
    if policy.blackboard is BlackboardMode.FLAT:
        return True
    task = s.board.tasks.get(nid)
    return task is not None and rid in task.owner


def _ground(ep: Epoch, policy: Policy, rid: str, ob: SiteSeen, tick: int) -> None:
    """Verified delayed grounding: an ungrounded, open node learns its attributes (and descendants)."""
    if policy.forest is ForestMode.STATIC:
        return
    s = ep.state
    nid = ob.node
    if nid not in s.forest.nodes:
        if ob.attrs is None and ob.expansion and not any(c.id in s.forest.nodes for c in ob.expansion):
            _apply_grounding(ep, rid, NodeGrounded(node=nid, expansion=ob.expansion, add_preds=ob.add_preds,
                                                   source=rid, tick=tick))
        return
    if s.forest.nodes[nid].attrs is not None or not s.forest.nodes[nid].executable:
        return
    attrs = ob.attrs
    if attrs is None:
        if ob.expansion:
            _apply_grounding(ep, rid, NodeGrounded(node=nid, expansion=ob.expansion, add_preds=ob.add_preds,
                                                   source=rid, tick=tick))
        return
    if not all(math.isfinite(v) for v in (attrs.x, attrs.y, attrs.work, attrs.energy)) or attrs.work < 0:
        ep.reject(rid, "feedback", f"malformed: grounding of {nid!r} has non-finite attributes")
        return
    _apply_grounding(ep, rid, NodeGrounded(node=nid, attrs=attrs, expansion=ob.expansion,
                                           add_preds=ob.add_preds, source=rid, tick=tick))


def _apply_grounding(ep: Epoch, rid: str, event: NodeGrounded) -> None:
    """Ground on a fork; a grounding that does not apply is a recorded rejection."""
    err = ep.attempt(event)
    if err is not None:
        ep.reject(rid, "feedback", f"malformed: grounding of {event.node!r}: {err}")
