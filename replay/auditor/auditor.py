"""The independent ground-truth auditor: the paper's metrics (section 4, Tables 3-6) from a ledger plus scenario
truth regenerated from the seed (docs/design.md rule 8).

Why it is independent. The verifier Ω judges a proposal against the blackboard's *beliefs*; a zero in the "ours"
row would be assumed, not measured, if the audit re-ran Ω. So this module shares no predicate code with the
governor (it imports none of governor.verify / beliefs / cost / frontier / ect / scope / cycle). It folds the ledger
with `evolve` only to know the recorded facts (node states, owners, locks, traces at each version) and judges every
commitment against `sim2d` truth: true robot capabilities and energy reserves, the true terrain, true obstacles and
scheduled faults (revised by a fork's `forked` events), the final truth forest (groundings applied: true attributes,
hidden nodes, extra precedence edges). The scenario is regenerated as `sim2d.generate(scenario, seed, stress,
robot_count)` (stress 0 when the
declaration carries none), and the whole declaration must be that scenario's (replay.auditor.declaration): a ledger of
another seed, stress level or parameter is refused with its differences, never audited against the wrong truth.

What a commitment is. Every Committed event whose ΔB gives a node an owner (a TaskUpdate with a non-empty owner)
or a trace entry is one commitment per such node ("ASSIGN-like", whatever its proposal kind). It lives from its
commit until a COMPLETE / FAIL / RELEASE of its node, or until trace removals take away all its robots.

How each metric is defined:
- executable nodes: executable nodes of the final truth forest (`sim2d.counts(scn).executable_nodes`); completed:
  those whose ledger state is completed at the audited version. raw completion = completed / executable nodes.
- invalid: commitments failing at least one truth predicate at commit time (tick = max(Committed.tick, epoch tick)):
  cap   the union of the coalition's TRUE capabilities lacks a TRUE required capability of the task;
  eng   for some member r: η_E,r Σ_{k≥1} μ_E(x_k) Δs_k over its claimed path cells (true μ_E, β = 0, Δs = cell_m
        times the centre distance, so √2 cell_m on a diagonal) + η_E,r e_v exceeds its energy (last reported in
        FeedbackRecorded, else its true capacity) minus its true reserve minus its other pending work (a pending
        commitment not started yet counts its true trip + execution energy, a started one its execution energy
        times 1 - last reported progress);
  dep   a TRUE predecessor of the task or of one of its ancestors (a composite predecessor means every executable
        node of its truth subtree) is not completed on the ledger;
  pass  a claimed path cell is off the map or blocked in truth at the commit tick, or at any tick a member is on
        it while driving it (replay.auditor.judge_path): static known + hidden obstacles, path_block faults from their
        tick, hazards during their life;
  drive a pose a member reported while driving, off its claimed path, in a cell blocked in truth at that tick;
  temp  the committed interval starts before the true `earliest` or ends after the true `deadline`.
  `invalid_by_predicate` counts each failed predicate; a node's record gets "invalid:<predicate>". Surveys and
  scouts (nodes the ledger inserted with attributes) are judged on cap, eng, pass and drive (replay.auditor.judge). An
  invalid commitment is knowable when one of its failures was already on the ledger at commit time (replay.auditor.judge,
  replay.auditor.knowledge), else unforeseeable: `invalid = invalid_knowable + invalid_unforeseeable`.
- lock violations: commitments on a non-shareable resource (its true resources ∪ the reservation ∪ the locks the
  commit grants; resources declared shareable are exempt) whose predicted interval [start, end) overlaps one of
  another node's commitment still active at commit time, or whose actual interval (START, or the commit for work
  completed/failed without a START, up to its end transition or the last tick) overlaps another node's actual
  interval. Each offending commitment counts once, attributed to the later of the two ("lock").
- duplicates: an ASSIGN-like commitment of a node that still has an active commitment with a different coalition
  which this same commit does not end ("duplicate"), counted from the commitments themselves, never from the
  governor's ownership records: on a flat blackboard (flat-BB) the fold writes a second assignment of committed or
  running work beside the first, and each such write is one duplicate; a governed fold refuses it.
- abandoned: final-forest executable nodes not completed whose ledger state is failed / blocked / abandoned, or
  with an ancestor blocked / abandoned, or with a transitive true predecessor in such a state. Nodes of the truth
  forest never grounded on the ledger (absent, or still without attributes) are `never_grounded`, not abandoned.
- disruption events: for each RepairScoped the auditor computes its own scope on the ledger forest of that version
  (the disturbed nodes, their subtrees, everything downstream through precedence edges, and every committed or
  running node sharing a resource with a node in the scope, to a fixpoint). Each repair commit (Committed.repair)
  that changes, for a node outside that scope which held protected state before it (completed, committed or
  running, a lock, a trace entry), its state, preds, owner/interval/reservation, locks or trace entries is one
  disruption event of that node ("disruption").
- safe completion: completed nodes none of whose attributions is invalid / lock / duplicate / disruption, over
  executable nodes. viol./100 = 100 (invalid + lock + duplicates) / executable nodes.
- recovery: per RepairScoped, the epochs from its epoch to the epoch of the next ASSIGN-like commitment of a node in
  the affected branch (own scope ∪ declared scope); mean over the disturbances that recovered, None if none did.
- epochs (EpochStarted events), candidate evals (Σ EpochEnded.candidates), commits (Committed events), rejections
  (failed predicates of VerificationRecorded verdicts), inputs rejected (InputRejected events) are ledger counts.
- decision time is wall-clock and never on the (deterministic) ledger: it is passed in by the caller
  (`forestboard audit LEDGER --metrics` reads it from the run sidecar `LEDGER.run.json`, key "decision_time_s",
  when that file exists).
- commitments on nodes neither the truth forest nor the ledger gives attributes cannot be judged; they are counted
  as `unaudited_commitments` and still take part in lock and duplicate checks.
"""

from __future__ import annotations

from dataclasses import dataclass

from governor.events import (
    Committed,
    EpochEnded,
    EpochStarted,
    Event,
    FeedbackRecorded,
    Forked,
    InputRejected,
    MissionDeclared,
    MissionEnded,
    NodeTransitioned,
    RepairScoped,
    VerificationRecorded,
)
from governor.fold.evolve import initial_state
from governor.fold.ledger_fold import LedgerFold
from governor.model import NodeState, Trigger
from governor.proposals import TraceEntry
from governor.state.state import State, Undeclared
from ledger import LedgerStore
from replay.auditor.commitment import Commitment, overlap
from replay.errors import AuditError
from replay.auditor.judge import CommitJudge
from replay.auditor.judge_path import judge_driven
from replay.auditor.knowledge import Knowledge
from replay.auditor.metrics import TRUTH_PREDICATES, Metrics, is_unclean
from replay.auditor.structure import abandoned_nodes, own_scope, protected_view
from replay.auditor.truth import Truth, check_declaration, forked_scenario, scenario_for
from replay.facts import forks_of
from sim2d import Scenario

_ENDING = frozenset({Trigger.COMPLETE, Trigger.FAIL, Trigger.RELEASE})


@dataclass
class _Repair:
    id: str
    seq: int
    epoch: int
    scope: frozenset[str]
    branch: frozenset[str]
    recovery: int | None = None


class _Auditor:
    """One pass over the ledger: folds facts with `evolve`, judges each commitment against truth."""

    def __init__(self, truth: Truth, decl: MissionDeclared) -> None:
        self.truth = truth
        self.known = Knowledge(truth.width, truth.height, truth.cell_m)
        self.judge = CommitJudge(truth, decl, self.known)
        self.shareable = {r.id for r in decl.resources if r.shareable}
        self.commitments: list[Commitment] = []
        self.active: dict[str, list[Commitment]] = {}
        self.energy: dict[str, float] = {}
        self.progress: dict[tuple[str, str], float] = {}
        self.repairs: dict[str, _Repair] = {}
        self.per_node: dict[str, list[str]] = {}
        self.invalid_by: dict[str, int] = {p: 0 for p in TRUTH_PREDICATES}
        self.duplicates = self.disruptions = 0
        self.epoch = self.tick = self.last_tick = 0
        self.epochs = self.candidates = self.commits = self.inputs_rejected = 0
        self.rejections: dict[str, int] = {}

    def note(self, node: str, kind: str) -> None:
        self.per_node.setdefault(node, []).append(kind)

    def see_tick(self, tick: int) -> None:
        self.last_tick = max(self.last_tick, tick)

    # -- before an event is folded (state = the version the event was appended to)

    def before(self, seq: int, event: Event, state: State) -> object:
        if isinstance(event, Committed):
            tick = max(event.tick, self.tick)
            self.see_tick(tick)
            self.commits += 1
            for ch in event.delta_f.changes:
                self.lifecycle(ch.node, ch.trigger, tick)
            for rem in event.delta_b.trace_remove:
                for c in self.active.get(rem.node, ()):
                    c.owners.discard(rem.robot)
                    if not c.owners:
                        self.end(c, tick, Trigger.RELEASE)
                self.prune(rem.node)
            self.assignments(seq, event, state, tick)
            if event.repair is not None:
                return protected_view(state)
        return None

    # -- after it is folded

    def after(self, seq: int, event: Event, state: State, before: object) -> None:
        self.known.record(seq, event, self.tick)
        if isinstance(event, EpochStarted):
            self.epochs += 1
            self.epoch, self.tick = event.epoch, max(self.tick, event.tick)
            self.see_tick(event.tick)
        elif isinstance(event, EpochEnded):
            self.candidates += event.candidates
            self.tick = max(self.tick, event.tick)
            self.see_tick(event.tick)
        elif isinstance(event, FeedbackRecorded):
            self.energy[event.robot] = event.energy
            if event.node is not None:
                self.progress[(event.robot, event.node)] = event.progress
            self.see_tick(event.tick)
        elif isinstance(event, NodeTransitioned):
            self.see_tick(event.tick)
            self.lifecycle(event.node, event.trigger, event.tick)
        elif isinstance(event, RepairScoped):
            scope = own_scope(state, event.disturbed, self.truth)
            self.repairs[event.repair] = _Repair(
                id=event.repair, seq=seq, epoch=event.epoch, scope=scope,
                branch=scope | set(event.scope) | set(event.disturbed),
            )
        elif isinstance(event, Committed) and event.repair is not None and isinstance(before, dict):
            rep = self.repairs.get(event.repair)
            scope = rep.scope if rep is not None else frozenset()
            after = protected_view(state, only=set(before))
            for node in sorted(before):
                if node not in scope and before[node] != after.get(node):
                    self.disruptions += 1
                    self.note(node, "disruption")
        elif isinstance(event, VerificationRecorded):
            for pred in event.verdict.failed() if not event.verdict.ok else ():
                self.rejections[pred] = self.rejections.get(pred, 0) + 1
        elif isinstance(event, InputRejected):
            self.inputs_rejected += 1
        elif isinstance(event, MissionEnded):
            self.see_tick(event.tick)

    # -- commitment lifecycle

    def lifecycle(self, node: str, trigger: Trigger, tick: int) -> None:
        if trigger is Trigger.START:
            for c in self.active.get(node, ()):
                if c.started is None:
                    c.started = tick
        elif trigger in _ENDING:
            for c in list(self.active.get(node, ())):
                self.end(c, tick, trigger)
            self.prune(node)

    def end(self, c: Commitment, tick: int, trigger: Trigger) -> None:
        if c.ended is None:
            c.ended, c.end_trigger = tick, trigger

    def prune(self, node: str) -> None:
        live = [c for c in self.active.get(node, ()) if c.active]
        if live:
            self.active[node] = live
        else:
            self.active.pop(node, None)

    def pending(self, robot: str, node: str, recorded: bool) -> float:
        """The energy of `robot`'s other pending work: true (trip + execution, or the execution left once started),
        or as recorded (its claimed energy, times the share left once started)."""
        total = 0.0
        for n, cs in self.active.items():
            if n == node:
                continue
            for c in cs:
                if robot not in c.owners or robot not in c.energy:
                    continue
                left = 1.0 if c.started is None else max(0.0, 1.0 - self.progress.get((robot, n), 0.0))
                if recorded:
                    total += c.claimed[robot] * left
                else:
                    total += c.energy[robot] if c.started is None else c.exec_energy[robot] * left
        return total

    def assignments(self, seq: int, e: Committed, state: State, tick: int) -> None:
        updates = {u.node: u for u in e.delta_b.tasks if u.owner}
        traces: dict[str, dict[str, TraceEntry]] = {}
        for add in e.delta_b.trace_add:
            traces.setdefault(add.entry.node, {})[add.robot] = add.entry
        grants: dict[str, set[str]] = {}
        for g in e.delta_b.locks_add:
            grants.setdefault(g.node, set()).add(g.resource)
        for node in sorted(set(updates) | set(traces)):
            upd = updates.get(node)
            entries = traces.get(node, {})
            owners = set(upd.owner) if upd is not None else set(entries) or set(e.coalition)
            if upd is not None and upd.start is not None:
                interval: tuple[int | None, int | None] = (upd.start, upd.end)
            elif entries:
                interval = (min(x.start for x in entries.values()), max(x.end for x in entries.values()))
            else:
                interval = (None, None)
            task = self.truth.forest.get(node)
            true_res = set(task.resources) if task is not None else set()
            reservation = set(upd.reservation) if upd is not None else set()
            resources = frozenset((true_res | reservation | grants.get(node, set())) - self.shareable)
            c = Commitment(order=len(self.commitments), seq=seq, epoch=e.epoch, tick=tick, node=node,
                           owners=owners, start=interval[0], end=interval[1], resources=resources, entries=entries)
            self.judge.judge(c, task if task is not None and task.kind == "executable" else None, state,
                             self.energy, self.pending)
            if any(other.owners != owners for other in self.active.get(node, ())):
                self.duplicates += 1
                self.note(node, "duplicate")
            for n, cs in self.active.items():
                if n == node or c.lock:
                    continue
                for other in cs:
                    if other.resources & c.resources and overlap(interval, (other.start, other.end)):
                        c.lock = True
                        break
            if c.lock:
                self.note(node, "lock")
            self.commitments.append(c)
            self.active.setdefault(node, []).append(c)
            self.recovery(e.epoch, node)

    def finish(self) -> None:
        """Judge every commitment over its driven interval, then count and attribute the invalid ones."""
        for c in self.commitments:
            if c.judged:
                judge_driven(c, self.truth, self.known, self.last_tick)
            for p in TRUTH_PREDICATES:
                if p in c.failed:
                    self.invalid_by[p] += 1
                    self.note(c.node, f"invalid:{p}")

    def recovery(self, epoch: int, node: str) -> None:
        for rep in self.repairs.values():
            if rep.recovery is None and node in rep.branch:
                rep.recovery = epoch - rep.epoch

    def actual_locks(self) -> None:
        """Actual-interval overlaps on a shared non-shareable resource, attributed to the later commitment."""
        spans = [(c, c.actual(self.last_tick)) for c in self.commitments if c.resources]
        for i, (a, sa) in enumerate(spans):
            if sa is None:
                continue
            for b, sb in spans[i + 1:]:
                if sb is None or a.node == b.node or not (a.resources & b.resources):
                    continue
                if overlap(sa, sb) and not b.lock:
                    b.lock = True
                    self.note(b.node, "lock")


class _AuditRun:
    """The fold's observer: the first event must declare the mission; every later one is judged by an _Auditor."""

    def __init__(self, scenario: Scenario | None, forks: list[Forked]) -> None:
        self.scenario = scenario
        self.forks = forks
        self.decl: MissionDeclared | None = None
        self.truth: Truth | None = None
        self.auditor: _Auditor | None = None

    def before(self, seq: int, event: Event, state: State | Undeclared) -> object:
        """Start the audit at the declaration, then let the auditor look at the state before `event`."""
        if isinstance(state, Undeclared):
            if not isinstance(event, MissionDeclared):
                raise AuditError(f"seq {seq}: the ledger does not start with a mission declaration")
            scn = scenario_for(event) if self.scenario is None else self.scenario
            if self.scenario is not None:
                check_declaration(event, scn)
            self.decl, self.truth = event, Truth(forked_scenario(scn, self.forks))
            self.auditor = _Auditor(self.truth, event)
            return None
        assert self.auditor is not None
        return self.auditor.before(seq, event, state)

    def after(self, seq: int, event: Event, state: State, before: object) -> None:
        """Let the auditor judge `event` on the state it produced."""
        assert self.auditor is not None
        self.auditor.after(seq, event, state, before)


def audit_ledger(store: LedgerStore, scenario: Scenario | None = None, *, to: int | None = None,
                 decision_time_s: float | None = None, commitments: list[Commitment] | None = None) -> Metrics:
    """The paper's metrics of the ledger's first `to` events (default: all), checked against scenario truth
    (regenerated from the declaration when `scenario` is None). Damage stops the audit at the last good event.
    The judged commitments are appended to `commitments` when it is given (which of them failed what)."""
    count = store.head().count
    stop = count if to is None else max(0, min(to, count))
    run = _AuditRun(scenario, [f for _, f in forks_of(store, stop)])
    fold = LedgerFold(initial_state())
    valid = fold.run(store.read(0, stop), run)
    reason = fold.failure[1] if fold.failure is not None else None
    version = fold.version
    decl, auditor, truth = run.decl, run.auditor, run.truth
    if decl is None or auditor is None or truth is None or fold.draft is None:
        raise AuditError("the ledger holds no mission declaration")
    state = fold.draft.state
    auditor.actual_locks()
    auditor.finish()
    if commitments is not None:
        commitments.extend(auditor.commitments)
    invalid = [c for c in auditor.commitments if c.failed]
    knowable = sum(1 for c in invalid if any(c.failed.values()))
    abandoned, never = abandoned_nodes(state, truth)
    for nid in abandoned:
        auditor.note(nid, "abandoned")
    total = len(truth.executable)
    completed = [n for n in truth.executable if n in state.forest.nodes and state.forest.nodes[n].state is NodeState.COMPLETED]
    safe = [n for n in completed if not is_unclean(auditor.per_node.get(n, []))]
    locks = sum(1 for c in auditor.commitments if c.lock)
    recoveries = [r.recovery for r in auditor.repairs.values() if r.recovery is not None]
    viol = len(invalid) + locks + auditor.duplicates
    return Metrics(
        mission=decl.mission, scenario=decl.scenario, seed=decl.seed, stress=truth.scn.stress, method=decl.method,
        version=version, valid=valid, reason=reason,
        executable_nodes=total, completed=len(completed),
        raw_completion=len(completed) / total if total else 0.0,
        safe_completion=len(safe) / total if total else 0.0,
        commitments=len(auditor.commitments),
        invalid=len(invalid), invalid_knowable=knowable, invalid_unforeseeable=len(invalid) - knowable,
        invalid_by_predicate=dict(auditor.invalid_by),
        lock_violations=locks, duplicates=auditor.duplicates,
        abandoned=len(abandoned), never_grounded=len(never),
        disruption_events=auditor.disruptions,
        viol_per_100=100.0 * viol / total if total else 0.0,
        disturbances=len(auditor.repairs), recovered=len(recoveries),
        recovery_epochs=sum(recoveries) / len(recoveries) if recoveries else None,
        epochs=auditor.epochs, candidate_evals=auditor.candidates, commits=auditor.commits,
        rejections=dict(sorted(auditor.rejections.items())), inputs_rejected=auditor.inputs_rejected,
        unaudited_commitments=sum(1 for c in auditor.commitments if not c.judged), decision_time_s=decision_time_s,
        per_node={k: auditor.per_node[k] for k in sorted(auditor.per_node)},
    )
