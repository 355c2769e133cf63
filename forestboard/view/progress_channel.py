"""The `/progress` channel of the Foxglove views: the mission's counts at the end of every epoch (the one
definition, governor.state.counts), as JSON with a described schema, for a Plot or Raw Message panel. The numbers
are the ones `info`, `audit`, the `render` legend and the `run` progress line show."""

from __future__ import annotations

from typing import Any

from governor.state.counts import MissionCounts

PROGRESS_SCHEMA_TITLE = "forestboard.MissionProgress"
_FIELDS: dict[str, str] = {
    "version": "ledger version (events folded) at the end of the epoch",
    "epoch": "decision epoch",
    "task_nodes": "executable nodes that are mission work (surveys and scouts excluded)",
    "completed": "task nodes completed",
    "surveys_and_scouts": "diagnostic nodes inserted by DIAGNOSE proposals (not mission work)",
    "commits": "commits so far",
    "failed_checks": "failed verifier predicate checks so far (one rejected proposal may fail several)",
    "disturbances": "repairs opened so far",
    "inputs_rejected": "inputs refused so far",
}


def progress_schema() -> dict[str, Any]:
    """The JSON schema of `/progress`."""
    props: dict[str, Any] = {"tick": {"type": "integer", "description": "simulation tick"},
                             "time_s": {"type": "number", "description": "simulated time in seconds"}}
    props |= {k: {"type": "integer", "description": d} for k, d in _FIELDS.items()}
    return {"title": PROGRESS_SCHEMA_TITLE, "type": "object", "properties": props, "required": list(props)}


def progress_record(tick: int, time_s: float, c: MissionCounts) -> dict[str, Any]:
    """One `/progress` message."""
    return {"tick": tick, "time_s": time_s} | {k: getattr(c, k) for k in _FIELDS}
