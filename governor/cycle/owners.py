"""Who owns active work, indexed once and carried from epoch to epoch.

A robot that breaks or is lost disturbs exactly the active (committed or running) nodes it owns. Scanning every
task record for each such robot is the cost this index saves. It is built the first time an epoch asks and is a
superset of the truth, filtered against the current state on every answer, because:

- while an epoch's inputs are recorded, work only leaves the active set (nothing is committed before the repair
  or assignment step), so an index built earlier in the epoch still covers everything;
- a node enters the active set, and a task record gains owners, only through a commit (COMMIT is the one trigger
  into COMMITTED, START only moves COMMITTED to RUNNING, owners are written only by a commit's task updates), so
  adding the owners of every node this epoch's commits wrote covers all new ownership for the next epoch.

The carried index is used only if the next epoch starts from exactly the task and forest dicts (by identity) this
epoch ended with; any other state (a resumed governor, a test driving the cycle by hand) rebuilds it."""

from __future__ import annotations

from collections.abc import Sequence

from governor.events import Committed, Event
from governor.model import Node, NodeState
from governor.proposals import written_nodes
from governor.state.state import State, TaskRecord


class OwnerIndex:
    """robot → active nodes it owns (a superset), for the epoch being closed and carried to the next."""

    def __init__(self) -> None:
        self.current: dict[str, set[str]] | None = None
        # the index of the last epoch that built one, with the task and forest dicts it is valid for
        self.carried: tuple[dict[str, TaskRecord], dict[str, Node], dict[str, set[str]]] | None = None

    def begin(self, state: State) -> None:
        """Start an epoch on `state`: take the carried index if it was made for exactly these dicts."""
        carried, self.carried, self.current = self.carried, None, None
        if carried is not None and carried[0] is state.board.tasks and carried[1] is state.forest.nodes:
            self.current = carried[2]

    def active_of(self, state: State, rid: str) -> set[str]:
        """The active nodes `rid` owns in `state` (building the index on first use)."""
        nodes, tasks, committed, running = state.forest.nodes, state.board.tasks, NodeState.COMMITTED, NodeState.RUNNING
        if self.current is None:
            self.current = {}
            for t in tasks.values():
                if t.owner and ((st := nodes[t.node].state) is committed or st is running):
                    for o in t.owner:
                        self.current.setdefault(o, set()).add(t.node)
        mine = {n for n in self.current.get(rid, ())
                if (t := tasks.get(n)) is not None and rid in t.owner
                and ((st := nodes[n].state) is committed or st is running)}
        self.current[rid] = set(mine)  # exact now, and work only leaves the active set until the assignment step
        return mine

    def carry(self, final: State, events: Sequence[Event]) -> None:
        """Keep this epoch's index for the next one, adding the owners of every node a commit wrote."""
        owners = self.current
        if owners is None:
            return
        tasks = final.board.tasks
        for ev in events:
            if type(ev) is Committed:
                for n in written_nodes(ev.delta_f, ev.delta_b):
                    t = tasks.get(n)
                    if t is not None:
                        for o in t.owner:
                            owners.setdefault(o, set()).add(n)
        self.carried = (tasks, final.forest.nodes, owners)
