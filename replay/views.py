"""A mission as a timeline: the view model the Foxglove export, the playback server and the pictures draw.

`build_view(store)` walks the ledger with `governor.fold.ledger_fold.LedgerFold` (the chain is checked and every event
applies, up to the last event the view uses) and collects, in simulated ticks: each robot's reported poses and
energy, the commitments (who, which node, the committed interval and path, the locks, how it ended), the node
states and task sites as they change, keepouts and site windows as they open and close, the cells learnt blocked,
and one log line per commit, rejection (with the failing predicates) and repair. The static map (size, cell,
the obstacles known at start) comes from the mission declaration. Nothing here writes files or draws: this is a
pure function of the ledger's events; a ledger whose walk fails is a ViewError (`forestboard.app.ledgerio`'s
prefix loader builds the view of a damaged ledger's intact prefix instead, and says so)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

from governor.events import (
    BranchBlocked, Committed, EpochEnded, EpochStarted, Event, FeedbackRecorded, InputRejected,
    MissionDeclared, MissionEnded, NodeTransitioned, ProposalReceived, RepairScoped, RobotLost, VerificationRecorded,
)
from governor.fold.evolve import initial_state
from governor.fold.ledger_fold import LedgerFold
from governor.model import LIVE_CONSTRAINT, Constraint, ConstraintStatus, NodeState, Trigger
from governor.proposals import BlackboardDelta, Proposal
from governor.state.counts import MissionCounts, mission_counts
from governor.state.state import State, Undeclared
from ledger import Envelope
from replay.errors import ReplayError

ENDINGS = {Trigger.COMPLETE: "completed", Trigger.FAIL: "failed", Trigger.RELEASE: "released"}
OUTCOMES = ("completed", "failed", "released", "in progress")
DEAD = frozenset({ConstraintStatus.REJECTED, ConstraintStatus.EXPIRED})


class ViewError(ReplayError):
    """The ledger cannot be shown: its walk failed before the view's last event, or it declares no mission."""


@dataclass(frozen=True)
class MapView:
    width: int
    height: int
    cell_m: float
    static_blocked: tuple[int, ...]

    def center(self, cell: int) -> tuple[float, float]:
        """Centre (x, y) in metres of a row-major cell index."""
        cy, cx = divmod(cell, self.width)
        return ((cx + 0.5) * self.cell_m, (cy + 0.5) * self.cell_m)


@dataclass(frozen=True)
class Pose:
    tick: int
    x: float
    y: float
    energy: float
    status: str
    node: str | None


@dataclass
class Commitment:
    """A node committed to robots for [start, end] ticks; `outcome` is one of OUTCOMES."""

    node: str
    robots: tuple[str, ...]
    tick: int
    start: int
    end: int
    proposal: str
    repair: str | None
    paths: dict[str, tuple[int, ...]]
    locks: tuple[tuple[str, int, int], ...]
    outcome: str = "in progress"
    ended: int | None = None


@dataclass(frozen=True)
class Span:
    """A constraint while it is in force: keepout cells or coupled nodes, from tick `start` to `end` (None: on)."""

    id: str
    type: str
    guard: str
    cells: tuple[int, ...]
    nodes: tuple[str, ...]
    start: int
    end: int | None

    def live(self, tick: int) -> bool:
        return self.start <= tick and (self.end is None or tick < self.end)


@dataclass(frozen=True)
class LogLine:
    tick: int
    level: str  # info | warning | error
    kind: str  # commit | rejection | repair | blocked | robot-lost | input-rejected | node-failed | mission
    text: str


@dataclass
class MissionView:
    mission: str
    scenario: str
    seed: int
    method: str
    tick_s: float
    epoch_ticks: int
    map: MapView
    robots: tuple[str, ...]
    caps: dict[str, tuple[str, ...]]
    version: int = 0
    head_hash: str = ""
    end_tick: int = 0
    epochs: list[tuple[int, int]] = field(default_factory=list)  # (epoch, tick it started)
    poses: dict[str, list[Pose]] = field(default_factory=dict)
    sites: dict[str, tuple[float, float, int]] = field(default_factory=dict)  # node -> (x, y, tick known)
    node_changes: list[tuple[int, str, str]] = field(default_factory=list)  # (tick, node, state)
    blocked_changes: list[tuple[int, int, bool]] = field(default_factory=list)  # (tick, cell, blocked?)
    constraints: list[Span] = field(default_factory=list)
    commitments: list[Commitment] = field(default_factory=list)
    logs: list[LogLine] = field(default_factory=list)
    progress: list[tuple[int, MissionCounts]] = field(default_factory=list)  # (tick, counts) at each epoch end

    def node_states(self, tick: int) -> dict[str, str]:
        """Each known node's state at `tick`."""
        out: dict[str, str] = {}
        for t, node, state in self.node_changes:
            if t > tick:
                break
            out[node] = state
        return out

    def version_at(self, tick: int) -> int:
        """The ledger version known at `tick`: after the last epoch ended by then (1: the declaration alone)."""
        return next((c.version for t, c in reversed(self.progress) if t <= tick), 1)

    def blocked_at(self, tick: int) -> set[int]:
        """Cells learnt blocked (beyond the static map) by `tick`."""
        cells: set[int] = set()
        for t, cell, on in self.blocked_changes:
            if t > tick:
                break
            (cells.add if on else cells.discard)(cell)
        return cells

    def pose_at(self, robot: str, tick: int) -> Pose | None:
        last = None
        for p in self.poses.get(robot, ()):
            if p.tick > tick:
                break
            last = p
        return last

    def seconds(self, tick: int) -> float:
        return tick * self.tick_s


def build_view(envelopes: Iterable[Envelope], *, epoch: int | None = None) -> MissionView:
    """The view of a ledger's envelopes (all of them, or up to the end of `epoch`); ViewError when the walk
    fails before the view's last event or the ledger declares no mission."""
    collector = _Collector(epoch)
    fold = LedgerFold(initial_state())
    ends: dict[int, str] = {}  # seq -> hash of each epoch-ended envelope (the head when the view stops there)

    def noting(envs: Iterable[Envelope]) -> Iterable[Envelope]:
        for env in envs:
            if env.kind == "epoch-ended":
                ends[env.seq] = env.hash
            yield env

    try:
        fold.run(noting(envelopes) if epoch is not None else envelopes, collector)
    except _Done:
        pass
    if fold.failure is not None and not collector.done:
        seq, reason = fold.failure
        raise ViewError(f"ledger damaged at seq {seq}: {reason}")
    if collector.view is None:
        raise ViewError("the ledger declares no mission (no mission-declared event)")
    if epoch is not None and not collector.done:
        raise ViewError(f"epoch {epoch} does not end in this ledger (it holds epochs up to {collector.epoch})")
    if collector.done:
        return collector.finish(collector.version, ends[collector.version - 1])
    return collector.finish(fold.version, fold.reader.head)


class _Done(Exception):
    """Raised from inside the fold once the requested epoch has ended."""


class _Collector:
    """A FoldObserver that turns each event (and the state after it) into view facts."""

    def __init__(self, epoch: int | None) -> None:
        self.want_epoch, self.done, self.version = epoch, False, 0
        self.view: MissionView | None = None
        self.tick = self.epoch = 0
        self.proposals: dict[str, Proposal] = {}
        self.open: dict[str, Commitment] = {}  # node -> its live commitment
        self.prev_nodes: dict[str, NodeState] = {}
        self.prev_blocked: set[int] = set()
        self.cons: dict[str, tuple[int, Constraint]] = {}  # id -> (start tick, constraint) while in force
        self.closed: set[str] = set()
        self.state: State | None = None

    def before(self, seq: int, event: Event, state: State | Undeclared) -> None:
        return None

    def after(self, seq: int, event: Event, state: State, before: object) -> None:
        self.state, self.version = state, seq + 1
        if isinstance(event, MissionDeclared):
            self._declared(event)
            return
        view = self.view
        if view is None:
            return
        if isinstance(event, FeedbackRecorded):
            view.poses.setdefault(event.robot, []).append(
                Pose(event.tick, event.x, event.y, event.energy, event.status, event.node))
        elif isinstance(event, EpochStarted):
            self.tick, self.epoch = event.tick, event.epoch
            view.epochs.append((event.epoch, event.tick))
        elif isinstance(event, ProposalReceived):
            self.proposals[event.proposal.id] = event.proposal
        elif isinstance(event, (EpochEnded, MissionEnded)):
            self.tick = max(self.tick, event.tick)
            self._sample(state, self.tick)
            view.progress.append((self.tick, mission_counts(state)))
            if isinstance(event, MissionEnded):
                self._log("info", "mission", f"mission ended: {event.reason or 'done'}")
            elif event.epoch == self.want_epoch:
                self.done = True
                raise _Done
        else:
            self._fact(event)

    def _fact(self, event: Event) -> None:
        if isinstance(event, Committed):
            self._committed(event)
        elif isinstance(event, VerificationRecorded) and not event.verdict.ok:
            failed = [f"{c.predicate} ({c.reason})" if c.reason else c.predicate
                      for c in event.verdict.checks if not c.ok]
            nodes = ", ".join(event.nodes) or "-"
            self._log("warning", "rejection", f"rejected {event.verdict.proposal} from {event.source or '?'} "
                      f"for {nodes}: failed {'; '.join(failed)}")
        elif isinstance(event, NodeTransitioned):
            self._transitioned(event)
        elif isinstance(event, RepairScoped):
            self._log("warning", "repair", f"repair {event.repair} opened: disturbed {', '.join(event.disturbed)}; "
                      f"{len(event.scope)} nodes in scope, {len(event.boundary)} on its boundary"
                      + (f" ({event.reason})" if event.reason else ""))
        elif isinstance(event, BranchBlocked):
            self._log("warning", "blocked", f"repair {event.repair}: branch waits ({', '.join(event.nodes)})"
                      + (f": {event.reason}" if event.reason else ""))
        elif isinstance(event, RobotLost):
            self._log("error", "robot-lost", f"robot {event.robot} lost" + (f": {event.reason}" if event.reason else ""))
        elif isinstance(event, InputRejected):
            self._log("warning", "input-rejected", f"input from {event.source} on {event.channel} refused: "
                      f"{event.reason}")

    def _declared(self, d: MissionDeclared) -> None:
        w = d.world
        grid = (w.mu_e.width, w.mu_e.height, w.mu_e.cell_m) if w is not None else (0, 0, 1.0)
        static = tuple(sorted(w.blocked)) if w is not None else ()
        self.view = MissionView(
            mission=d.mission, scenario=d.scenario, seed=d.seed, method=d.method, tick_s=d.params.tick_s,
            epoch_ticks=d.params.epoch_ticks, map=MapView(*grid, static_blocked=static),
            robots=tuple(r.id for r in d.robots), caps={r.id: r.caps for r in d.robots})
        for r in d.robots:
            self.view.poses[r.id] = [Pose(0, r.x, r.y, r.capacity, "idle", None)]
        self.prev_blocked = set(static)
        assert self.state is not None
        self._sample(self.state, 0)

    def _committed(self, c: Committed) -> None:
        delta = _delta_b(c, self.proposals.get(c.proposal))
        paths: dict[str, dict[str, tuple[int, ...]]] = {}
        for t in delta.trace_add:
            paths.setdefault(t.entry.node, {})[t.robot] = t.entry.path
        locks: dict[str, list[tuple[str, int, int]]] = {}
        for g in delta.locks_add:
            locks.setdefault(g.node, []).append((g.resource, g.start, g.end))
        made = []
        for task in delta.tasks:
            if not task.owner or task.start is None or task.end is None:
                continue
            cm = Commitment(node=task.node, robots=task.owner, tick=c.tick, start=task.start, end=task.end,
                            proposal=c.proposal, repair=c.repair, paths=paths.get(task.node, {}),
                            locks=tuple(locks.get(task.node, ())))
            self._close(task.node, "released", c.tick)
            self.open[task.node] = cm
            assert self.view is not None
            self.view.commitments.append(cm)
            made.append(f"{task.node} → {'+'.join(task.owner)} [{task.start}–{task.end}]")
        for ch in _delta_f_changes(c, self.proposals.get(c.proposal)):
            if ch.trigger in ENDINGS:
                self._close(ch.node, ENDINGS[ch.trigger], c.tick)
        what = "; ".join(made) or f"{len(delta.constraints_add)} constraints, {len(delta.constraints_change)} changes"
        repair = f" (repair {c.repair})" if c.repair else ""
        self._log("info", "commit", f"commit {c.proposal} [{c.proposal_kind.value}] from {c.source}{repair}: {what}",
                  c.tick)

    def _transitioned(self, e: NodeTransitioned) -> None:
        if e.trigger in ENDINGS:
            self._close(e.node, ENDINGS[e.trigger], e.tick)
        if e.trigger is Trigger.FAIL:
            self._log("warning", "node-failed", f"{e.node} failed" + (f" ({e.robot})" if e.robot else "")
                      + (f": {e.reason}" if e.reason else ""), e.tick)

    def _close(self, node: str, outcome: str, tick: int) -> None:
        cm = self.open.pop(node, None)
        if cm is not None:
            cm.outcome, cm.ended = outcome, tick

    def _log(self, level: str, kind: str, text: str, tick: int | None = None) -> None:
        assert self.view is not None
        self.view.logs.append(LogLine(self.tick if tick is None else tick, level, kind, text))

    def _sample(self, state: State, tick: int) -> None:
        """Record what changed since the last sample: node states and sites, blocked cells, constraints."""
        view = self.view
        assert view is not None
        prev = self.prev_nodes
        for nid, node in state.forest.nodes.items():
            if prev.get(nid) is not node.state:
                prev[nid] = node.state
                view.node_changes.append((tick, nid, node.state.value))
            if node.executable and node.attrs is not None and nid not in view.sites:
                view.sites[nid] = (node.attrs.x, node.attrs.y, tick)
        blocked = set(state.belief.blocked) | set(view.map.static_blocked)
        for cell in sorted(blocked - self.prev_blocked):
            view.blocked_changes.append((tick, cell, True))
        for cell in sorted(self.prev_blocked - blocked):
            view.blocked_changes.append((tick, cell, False))
        self.prev_blocked = blocked
        self._constraints(state, tick)

    def _constraints(self, state: State, tick: int) -> None:
        """Keepouts and couplings open when they become live and close when they stop being live; a site
        window is declared with its interval and shown over it."""
        view = self.view
        assert view is not None
        for cid, c in state.board.constraints.items():
            if cid in self.cons or cid in self.closed:
                continue
            if c.guard == "window" and c.since is not None and c.status not in DEAD:
                view.constraints.append(_span(c, c.since, c.until))
                self.closed.add(cid)
            elif c.status in LIVE_CONSTRAINT:
                self.cons[cid] = (tick, c)
        for cid, (start, c) in list(self.cons.items()):
            now = state.board.constraints.get(cid)
            if now is None or now.status not in LIVE_CONSTRAINT:
                end = tick if c.until is None else min(tick, c.until)
                view.constraints.append(_span(c, start, end))
                self.closed.add(cid)
                del self.cons[cid]

    def finish(self, version: int, head: str) -> MissionView:
        view = self.view
        assert view is not None and self.state is not None
        self._sample(self.state, self.tick)  # a view that stops mid-epoch shows the states at its last event
        for start, c in self.cons.values():
            view.constraints.append(_span(c, start, c.until))
        view.constraints.sort(key=lambda s: (s.start, s.id))
        view.version, view.head_hash, view.end_tick = version, head, self.tick
        if not view.progress or view.progress[-1][1].version != self.state.version:  # stopped mid-epoch
            view.progress.append((self.tick, mission_counts(self.state)))
        return view


def _span(c: Constraint, start: int, end: int | None) -> Span:
    return Span(c.id, c.type, c.guard, c.scope.cells, c.scope.nodes, start, end)


def _delta_b(c: Committed, p: Proposal | None) -> BlackboardDelta:
    """The ΔB a commit wrote: carried by the commit, or by the proposal it names."""
    delta = getattr(c, "delta_b", None)
    if delta is not None and delta != BlackboardDelta():
        return delta  # type: ignore[no-any-return]
    return p.delta_b if p is not None else BlackboardDelta()


def _delta_f_changes(c: Committed, p: Proposal | None) -> tuple:  # type: ignore[type-arg]
    delta = getattr(c, "delta_f", None)
    if delta is not None and delta.changes:
        return delta.changes  # type: ignore[no-any-return]
    return p.delta_f.changes if p is not None else ()
