"""The commit-time truth predicates of one commitment, for the independent auditor (replay.auditor.auditor), each failure
marked knowable or unforeseeable from the ledger's own records (replay.auditor.auditor).

A commitment is judged against truth when truth knows its node (an executable node of the final truth forest) or
when the ledger gave the node attributes (surveys and scouts inserted by DIAGNOSE proposals, rework): those are
judged on capability, energy and passability like any commitment, with the attributes the ledger recorded (a
survey needs no capability and no execution energy), and their energy is pending work of their members.

Knowable, predicate by predicate, from what the ledger recorded before the commit (never the governor's beliefs):
  cap   the declared capabilities of the coalition lack a capability the ledger recorded for the node;
  eng   the claimed energy (the trace entry) exceeds the last reported energy minus the declared reserve minus
        the claimed energy of the member's other pending work;
  dep   an unfinished true predecessor is also a predecessor on the ledger's own forest (of the node or an
        ancestor, a composite standing for its executable subtree);
  pass  a claimed cell blocked in truth at the commit tick was declared or reported blocked (replay.auditor.knowledge);
  temp  the ledger's recorded anchor of the node already excludes the committed interval."""

from __future__ import annotations

from collections.abc import Callable

from governor.events import MissionDeclared
from governor.model import Node, NodeState
from governor.state.state import State
from replay.auditor.commitment import Commitment
from replay.auditor.knowledge import Knowledge
from replay.auditor.truth import Truth
from sim2d import Task

_EPS = 1e-9


def ledger_required(nodes: dict[str, Node], node: str) -> set[str]:
    """Executable predecessors of `node` and its ancestors on the ledger's forest (composites expanded)."""
    need: set[str] = set()
    cur: str | None = node
    seen: set[str] = set()
    while cur is not None and cur in nodes and cur not in seen:
        seen.add(cur)
        for p in nodes[cur].preds:
            stack = [p]
            while stack:
                n = stack.pop()
                v = nodes.get(n)
                if v is None or v.executable:
                    need.add(n)
                else:
                    stack.extend(v.children)
        cur = nodes[cur].parent
    return need


class CommitJudge:
    """Judges commitments at their commit against truth, with the ledger's records for knowability."""

    def __init__(self, truth: Truth, decl: MissionDeclared, known: Knowledge) -> None:
        self.truth = truth
        self.known = known
        self.declared_caps = {r.id: set(r.caps) for r in decl.robots}
        self.declared_reserve = {r.id: r.reserve for r in decl.robots}

    def judge(self, c: Commitment, task: Task | None, state: State, reported: dict[str, float],
              pending: Callable[[str, str, bool], float]) -> None:
        """Record in `c` the commit-time predicates it fails and the energies it books per member."""
        t, node = self.truth, state.forest.nodes.get(c.node)
        attrs = node.attrs if node is not None else None
        if task is None and attrs is None:
            return
        c.judged = True
        known = [r for r in sorted(c.owners) if r in t.robots]
        need = set(task.capabilities) if task is not None else set(attrs.caps if attrs is not None else ())
        caps = {cap for r in known for cap in t.robots[r].capabilities}
        if len(known) < len(c.owners) or not need <= caps:
            rec_need = set(attrs.caps) if attrs is not None else set()
            rec_caps = {cap for r in c.owners for cap in self.declared_caps.get(r, ())}
            c.fail("cap", len(known) < len(c.owners) or not rec_need <= rec_caps)
        self._energy(c, task, attrs.energy if attrs is not None else 0.0, known, reported, pending)
        if task is not None:
            self._dep_temp(c, task, state)
        bad = [x for e in c.entries.values() for x in t.path_blocked(e.path, c.tick)]
        if bad:
            c.fail("pass", any(self.known.known_blocked(x, c.tick, c.seq) for x in bad))

    def _energy(self, c: Commitment, task: Task | None, recorded_energy: float, known: list[str],
                reported: dict[str, float], pending: Callable[[str, str, bool], float]) -> None:
        t = self.truth
        over = knowable = False
        for r in known:
            entry = c.entries.get(r)
            path = entry.path if entry is not None else ()
            robot = t.robots[r]
            c.exec_energy[r] = robot.eta_e * (task.energy if task is not None else recorded_energy)
            c.energy[r] = t.trip_energy(r, path) + c.exec_energy[r]
            c.claimed[r] = entry.energy if entry is not None else 0.0
            have = reported.get(r, robot.energy_capacity) - robot.energy_reserve - pending(r, c.node, False)
            if c.energy[r] > have + _EPS:
                over = True
                rec = reported.get(r, robot.energy_capacity) - self.declared_reserve.get(r, 0.0)
                knowable |= c.claimed[r] > rec - pending(r, c.node, True) + _EPS
        if over:
            c.fail("eng", knowable)

    def _dep_temp(self, c: Commitment, task: Task, state: State) -> None:
        nodes = state.forest.nodes
        open_ = {p for p in self.truth.required(task.id) if p not in nodes or nodes[p].state is not NodeState.COMPLETED}
        if open_:
            c.fail("dep", bool(open_ & ledger_required(nodes, task.id)))
        early = task.earliest is not None and c.start is not None and c.start < task.earliest
        late = task.deadline is not None and c.end is not None and c.end > task.deadline
        if early or late:
            node = nodes.get(task.id)
            anchor = node.contract.anchor if node is not None else None
            rec_early = anchor is not None and c.start is not None and c.start < anchor.earliest
            rec_late = anchor is not None and anchor.deadline is not None and c.end is not None and c.end > anchor.deadline
            c.fail("temp", rec_early or rec_late)
