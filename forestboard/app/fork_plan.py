"""What a fork is made of, read off the original ledger and checked before any file is written: the original's
declaration, the fork point (the seq of the original's `epoch-started` of epoch E: every event before it is the
shared prefix), the segments of the prefix (the root method, then each earlier fork's method from its epoch on),
the method, agent and site faults that decide from E on, and the `forked` event that records the change.

Rules (one line and exit 2 when broken):
- E is an epoch the original opens (1 .. its last); the original is read through the full verifying scan (a damaged
  ledger is exit 3 before anything runs).
- the method from E on must fold the ledger the same way: the same blackboard mode and β as the declaration (a
  governed ledger cannot turn flat half-way, and robots price with the declared β).
- a mission that declares an agent source needs `--agent` to say who answers from E on (before E its recorded
  answers are replayed); a fork cannot add a participant to the lockstep barrier, so `--agent` on a mission without
  one is refused, and so is a fork of an agent mission with robot processes (its answers are replayed in-process).
- `--stress X` changes the site's disturbances from the fork point on, nothing else: the robot and task faults of
  the schedule from the first tick the fork may change are taken out, and those the same scenario generated at
  stress X draws from that tick on (on this mission's robots and tasks) put in; the map, team, tasks and declared
  hazard schedule stay the declaration's (the stress level shapes them at generation, which a mission cannot
  redo half-way).
- a site fault changed is a robot or task fault (sim2d.faults.CHANGEABLE) at a tick the prefix's world has not
  reached: after the tick of the original's `epoch-started` of E - 1, where every robot's world stands when the
  `forked` event reaches it (sim2d.faults: the spec language)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from forestboard.app.agents import AgentSpec
from forestboard.app.ledgerio import answerable, open_for_reading
from forestboard.app.methods import Method
from forestboard.app.mission import method_or_error
from forestboard.errors import UserError
from governor.events import AddedFault, AgentAnswered, EpochStarted, Forked, MissionDeclared, decode_event, robot_count_of, stress_of
from governor.model import BlackboardMode
from ledger import Envelope
from replay.auditor.truth import forked_scenario
from sim2d import Scenario, generate
from sim2d.scenario import Fault
from sim2d.faults import CHANGEABLE, FaultSpecError, added_fault, describe, matching, parse_spec


@dataclass
class Segment:
    """From epoch `start` on, `method` decides; `forked` is the event that opens it (None for the root)."""

    start: int
    method: str
    forked: Forked | None = None


@dataclass
class ForkPlan:
    origin: Path
    decl: MissionDeclared
    prefix: list[Envelope]  # the original's events before the fork point (what the re-run must equal)
    segments: list[Segment]  # the root, each earlier fork of the prefix, and this fork (last)
    answers: dict[int, AgentAnswered] = field(default_factory=dict)  # the recorded agent answers by epoch
    scn: Scenario | None = None

    @property
    def forked(self) -> Forked:
        last = self.segments[-1].forked
        assert last is not None
        return last


def plan_fork(origin: str, epoch: int, method: str | None, agent: AgentSpec | None, add: list[str],
              remove: list[str], peers: str, stress: float | None = None) -> ForkPlan:
    """The checked plan of forking the ledger at `origin` at `epoch` (UserError: one line, exit 2 or 3)."""
    store, rec = open_for_reading(origin)
    with store:
        answerable(origin, rec, None)
        envelopes = list(store.read())
    if not envelopes:
        raise UserError(f"{origin}: the ledger is empty")
    decl = decode_event(envelopes[0].payload)
    if not isinstance(decl, MissionDeclared):
        raise UserError(f"{origin}: the ledger does not start with a mission declaration")
    starts = {e.epoch: env for env in envelopes if env.kind == "epoch-started"
              for e in [decode_event(env.payload)] if isinstance(e, EpochStarted)}
    if epoch not in starts:
        raise UserError(f"--epoch {epoch} is out of range: {origin} opens epochs 1..{max(starts, default=0)}")
    fork_seq = starts[epoch].seq
    prefix = envelopes[:fork_seq]
    segments = [Segment(1, decl.method)]
    answers: dict[int, AgentAnswered] = {}
    for env in envelopes:
        event = decode_event(env.payload) if env.kind in ("forked", "agent-answered") else None
        if isinstance(event, Forked) and env.seq < fork_seq:
            segments.append(Segment(event.epoch, event.method, event))
        elif isinstance(event, AgentAnswered):
            answers[event.epoch] = event
    before = segments[-1].method
    meth = _method(decl, method or before)
    sources = tuple(decl.sources or ())
    _check_agent(sources, agent, peers, epoch)
    scn = forked_scenario(generate(decl.scenario, decl.seed, stress_of(decl), robot_count_of(decl)),
                          [s.forked for s in segments if s.forked is not None])
    first_tick = (_tick(starts[epoch - 1]) if epoch > 1 else 0) + 1
    removed = [_removed(scn, text, first_tick) for text in remove]
    added = [_added(scn, text, k, first_tick, len(segments)) for k, text in enumerate(add, 1)]
    by_stress: list[str] = []
    if stress is not None:
        gone, new = stress_faults(scn, decl, stress, first_tick, len(segments), {f.id for f in removed})
        removed += gone
        added += new
        by_stress = [f"stress {stress_of(decl):g} -> {stress:g} from tick {first_tick} "
                     f"({len(gone)} robot and task faults out, {len(new)} in)"]
    change = "; ".join([f"method {before} -> {meth.name}" if meth.name != before else f"method {meth.name}"]
                       + ([f"agent {agent.backend}"] if agent is not None else []) + by_stress
                       + [f"without {describe(f)}" for f in removed]
                       + [f"with {describe(f)}" for f in added])
    prev = prefix[-1]
    forked = Forked(epoch=epoch, tick=first_tick, origin_head=prev.hash, origin_events=fork_seq,
                    origin_method=before, method=meth.name, origin=Path(origin).name,
                    agent=agent.backend if agent is not None else "", removed=tuple(f.id for f in removed),
                    added=tuple(_recorded(f) for f in added), change=change)
    segments.append(Segment(epoch, meth.name, forked))
    return ForkPlan(origin=Path(origin), decl=decl, prefix=prefix, segments=segments, answers=answers, scn=scn)


def _tick(env: Envelope) -> int:
    event = decode_event(env.payload)
    assert isinstance(event, EpochStarted)
    return event.tick


def _method(decl: MissionDeclared, name: str) -> Method:
    """The method `name`, checked to fold the declared mission as it was declared (blackboard mode, β)."""
    meth = method_or_error(name)
    declared = decl.blackboard if isinstance(decl.blackboard, BlackboardMode) else BlackboardMode.GOVERNED
    if meth.policy.blackboard is not declared:
        raise UserError(f"--method {name}: its blackboard is {meth.policy.blackboard.value}, the mission's is "
                        f"{declared.value}; a fork keeps the declared blackboard")
    if meth.beta != decl.params.beta:
        raise UserError(f"--method {name}: its risk weight β = {meth.beta:g}, the mission declares "
                        f"β = {decl.params.beta:g}; a fork keeps the declared β")
    return meth


def _check_agent(sources: tuple[str, ...], agent: AgentSpec | None, peers: str, epoch: int) -> None:
    if not sources:
        if agent is not None:
            raise UserError("--agent: the mission declares no agent source, and a fork cannot add a participant "
                            "to the lockstep barrier (run the mission with --agent instead)")
        return
    if len(sources) > 1:
        raise UserError(f"the mission declares {len(sources)} agent sources ({', '.join(sources)}); a fork replays "
                        f"one")
    if agent is None:
        raise UserError(f"the mission declares the agent source {sources[0]!r}: name the agent that answers from "
                        f"epoch {epoch} on with --agent scripted|openai")
    if agent.source != sources[0]:
        raise UserError(f"--agent-source {agent.source!r}: the mission's agent source is {sources[0]!r}")
    if peers != "inproc":
        raise UserError("a fork of a mission with an agent replays the agent's answers in-process: use --peers inproc")


def stress_faults(scn: Scenario, decl: MissionDeclared, stress: float, first_tick: int, depth: int,
                  taken: set[str]) -> tuple[list[Fault], list[Fault]]:
    """`--stress X`: the robot and task faults of the schedule from `first_tick` on, out, and those the same
    scenario generated at stress X draws from that tick on (on robots and tasks of this mission), in."""
    if not 0.0 <= stress <= 1.0:
        raise UserError(f"--stress must be a number in [0, 1], not {stress:g}")
    gone = [f for f in scn.faults if f.kind in CHANGEABLE and f.tick >= first_tick and f.id not in taken]
    robots, tasks = {r.id for r in scn.robots}, {t.id for t in scn.tasks}
    drawn = generate(decl.scenario, decl.seed, stress, robot_count_of(decl)).faults
    new = [msgspec.structs.replace(f, id=f"s{depth}-{f.id}") for f in drawn if f.kind in CHANGEABLE
           and f.tick >= first_tick and (f.robot in robots if f.robot is not None else f.task in tasks)]
    return gone, new


def _recorded(f: Fault) -> AddedFault:
    return AddedFault(id=f.id, kind=f.kind, tick=f.tick, robot=f.robot, task=f.task, lifetime=f.lifetime,
                      magnitude=f.magnitude)


def _removed(scn: Scenario, text: str, first_tick: int) -> Fault:
    try:
        fault = matching(scn.faults, parse_spec(text), first_tick)
    except FaultSpecError as err:
        raise UserError(f"--without-fault: {err}") from None
    if fault.kind not in CHANGEABLE:
        raise UserError(f"--without-fault {text}: {describe(fault)} is a {fault.kind}; a fork changes robot and task "
                        f"faults only ({', '.join(CHANGEABLE)})")
    if fault.tick < first_tick:
        raise UserError(f"--without-fault {text}: {describe(fault)} is before the fork point (its world is at tick "
                        f"{first_tick - 1})")
    return fault


def _added(scn: Scenario, text: str, k: int, first_tick: int, depth: int) -> Fault:
    try:
        fault = added_fault(parse_spec(text), f"x{depth}-{k:02d}")
    except FaultSpecError as err:
        raise UserError(f"--fault: {err}") from None
    if fault.tick < first_tick:
        raise UserError(f"--fault {text}: tick {fault.tick} is before the fork point (its world is at tick "
                        f"{first_tick - 1})")
    robots, tasks = {r.id for r in scn.robots}, {t.id for t in scn.tasks}
    if fault.robot is not None and fault.robot not in robots:
        raise UserError(f"--fault {text}: no robot {fault.robot!r} in the mission (robots {', '.join(sorted(robots))})")
    if fault.task is not None and fault.task not in tasks:
        raise UserError(f"--fault {text}: no task {fault.task!r} in the mission")
    return fault
