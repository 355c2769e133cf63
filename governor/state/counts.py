"""The one definition of every count a command shows of a ledger's state (docs/counts.md).

Every command that prints how far a mission got — the `run` progress line, `info`, `audit`, the `render` legend,
the Foxglove `/progress` channel — reads these numbers from `mission_counts(state)`, so one ledger gives one set
of numbers everywhere. The words are fixed:

- **task nodes**: the executable nodes of the forest that are mission work, i.e. not diagnostic. A *diagnostic*
  node is one a DIAGNOSE proposal inserted: a survey of an ungrounded site (`diag.`) or a scout of unknown ground
  (`scout.`). They are real commitments of real robots, but they are a means, not the mission: they are counted
  apart, as **surveys and scouts**, with their own states (a survey nobody could take is abandoned for the next
  search point, which is not abandoned mission work).
- **completed**: task nodes whose ledger state is completed. `completed / task nodes` is the progress fraction.
- **nodes**: every node of the forest (composites, task nodes, surveys and scouts).
- **failed checks**: failed verifier predicate checks, summed over predicates; one **rejected proposal** may fail
  several, so the two are different numbers with different names (the rejected proposals are counted off the
  verdicts, replay.facts).
- **disturbances**: repairs opened (RepairScoped events).
- **inputs rejected**: refused inputs (InputRejected events, a counted flood as its count).

The audited numbers are the independent auditor's (replay.auditor.auditor): its *executable nodes* are those of
the truth forest, which equal the task nodes of an ended, fully grounded ledger, and its *abandoned* is mission
work that can no longer complete (a failed, blocked or abandoned node, or one under such an ancestor or
predecessor): a node *state* count of "abandoned" is not that metric, and is shown as a state, never under that
name alone."""

from __future__ import annotations

import msgspec

from governor.model import NodeState, is_diagnostic
from governor.state.state import State, Undeclared



class MissionCounts(msgspec.Struct, kw_only=True, frozen=True):
    """The counts of one state, JSON-ready with `msgspec.to_builtins`."""

    version: int
    epoch: int
    nodes: int
    task_nodes: int
    completed: int
    task_states: dict[str, int]
    surveys_and_scouts: int
    survey_states: dict[str, int]
    commits: int
    failed_checks: int
    failed_checks_by_predicate: dict[str, int]
    disturbances: int
    inputs_rejected: int


def _states() -> dict[str, int]:
    return {s.value: 0 for s in NodeState}


def mission_counts(state: State | Undeclared) -> MissionCounts:
    """The counts of `state` (an Undeclared ledger counts zero)."""
    task, diag = _states(), _states()
    if isinstance(state, Undeclared):
        return MissionCounts(version=state.version, epoch=0, nodes=0, task_nodes=0, completed=0, task_states=task,
                             surveys_and_scouts=0, survey_states=diag, commits=0, failed_checks=0,
                             failed_checks_by_predicate={}, disturbances=0, inputs_rejected=0)
    for node in state.forest.nodes.values():
        if node.executable:
            (diag if is_diagnostic(node.id) else task)[node.state.value] += 1
    rejections = dict(sorted(state.board.rejections.items()))
    books = state.books
    return MissionCounts(
        version=state.version, epoch=state.clock.epoch, nodes=len(state.forest.nodes), task_nodes=sum(task.values()),
        completed=task[NodeState.COMPLETED.value], task_states=task, surveys_and_scouts=sum(diag.values()),
        survey_states=diag, commits=books.commits, failed_checks=sum(rejections.values()),
        failed_checks_by_predicate=rejections, disturbances=len(books.repairs),
        inputs_rejected=sum(books.inputs_rejected.values()),
    )


def counts_dict(c: MissionCounts) -> dict[str, object]:
    """The counts as plain JSON values."""
    out: dict[str, object] = msgspec.to_builtins(c)
    return out


def states_line(states: dict[str, int]) -> str:
    """'completed 70  running 2' (the states that hold at least one node), or '-'."""
    return "  ".join(f"{k} {v}" for k, v in states.items() if v) or "-"
