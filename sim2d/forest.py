"""The scenario's task forest as the truth will have it once every grounding is revealed, and the Table-2 counts.

Why: Table 2 counts executable nodes *including* those revealed by grounding, and its "unknown" share is the part
of that work the governor cannot see (or cannot see correctly) at the start. Both are defined here once, on the
truth forest, so the CLI, the tests and the auditor report the same numbers:

- final forest = initial tasks, each grounding's `attrs` replacing its node, its `children` added, its `add_preds`
  appended (all groundings applied: the truth decides which inspections fail, so this forest is fixed per seed);
- executable nodes = executable nodes of the final forest (a placeholder that grounds into a composite no longer
  counts; its hidden children do);
- unknown = final executable nodes that are hidden at the start or present but `grounded_at_start=False`;
- cross-tree dependencies = precedence edges of the initial forest whose two ends lie in different trees.
"""

from __future__ import annotations

import msgspec

from sim2d.scenario import Scenario, Task


class Counts(msgspec.Struct, frozen=True, kw_only=True):
    """The Table-2 style summary of one scenario."""

    scenario: str
    seed: int
    robots: int
    robot_ids: tuple[str, ...]
    executable_nodes: int
    unknown_nodes: int
    unknown_fraction: float
    trees: int
    cross_tree_dependencies: int
    resources: int
    faults: int


def final_forest(scn: Scenario) -> dict[str, Task]:
    """Node id -> node after every grounding is applied (insertion order: initial order, then revealed)."""
    nodes: dict[str, Task] = {t.id: t for t in scn.tasks}
    for g in scn.truth.groundings:
        if g.attrs is not None:
            nodes[g.node] = g.attrs
        for child in g.children:
            nodes[child.id] = child
    for g in scn.truth.groundings:
        for node, pred in g.add_preds:
            t = nodes[node]
            if pred not in t.preds:
                nodes[node] = msgspec.structs.replace(t, preds=(*t.preds, pred))
    return nodes


def cross_tree_edges(tasks: tuple[Task, ...] | list[Task]) -> list[tuple[str, str]]:
    """(pred, node) precedence edges whose ends lie in different trees."""
    tree = {t.id: t.tree for t in tasks}
    return [(p, t.id) for t in tasks for p in t.preds if p in tree and tree[p] != t.tree]


def counts(scn: Scenario) -> Counts:
    """Table-2 numbers for a scenario."""
    initial = {t.id: t for t in scn.tasks}
    final = final_forest(scn)
    execs = [t for t in final.values() if t.kind == "executable"]
    unknown = [t for t in execs if t.id not in initial or not initial[t.id].grounded_at_start]
    return Counts(
        scenario=scn.name,
        seed=scn.seed,
        robots=len(scn.robots),
        robot_ids=tuple(r.id for r in scn.robots),
        executable_nodes=len(execs),
        unknown_nodes=len(unknown),
        unknown_fraction=len(unknown) / len(execs) if execs else 0.0,
        trees=len(scn.trees),
        cross_tree_dependencies=len(cross_tree_edges(scn.tasks)),
        resources=len(scn.resources),
        faults=len(scn.faults),
    )
