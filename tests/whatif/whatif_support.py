"""Shared missions of the what-if tests: recorded once per module, forked and compared by the tests."""

from __future__ import annotations

from pathlib import Path

import msgspec

from forestboard.app.session import run_mission
from governor.events import Event, FeedbackRecorded, decode_event
from governor.service.journal import Journal, ledger_schema
from ledger import Envelope, MCAPStore


def record(tmp: Path, scenario: str, method: str, name: str | None = None, **kw: object) -> Path:
    """A lockstep in-process mission's ledger (the original a fork starts from)."""
    path = tmp / f"{name or f'{scenario}-{method}'}.mcap"
    run_mission(scenario, 42, method, peers="inproc", ledger=path, **kw)  # type: ignore[arg-type]
    return path


def envelopes(path: Path) -> list[Envelope]:
    with MCAPStore.open(path, "r") as store:
        return list(store.read())


def events(path: Path) -> list[Event]:
    return [decode_event(e.payload) for e in envelopes(path)]


def epoch_seq(path: Path, epoch: int) -> int:
    """The seq of the ledger's epoch-started of `epoch`."""
    for env in envelopes(path):
        if env.kind == "epoch-started" and msgspec.json.decode(env.payload)["epoch"] == epoch:
            return env.seq
    raise AssertionError(f"no epoch {epoch} in {path}")


def rewritten(original: Path, out: Path, seq: int) -> Path:
    """A validly chained copy of `original` in which the feedback at `seq` reports 1 more energy: a mission that
    no re-run can reproduce from its declaration."""
    store = MCAPStore.create(out, batch_schema=ledger_schema())
    journal = Journal(store)
    for env in envelopes(original):
        event = decode_event(env.payload)
        if env.seq == seq:
            assert isinstance(event, FeedbackRecorded)
            event = msgspec.structs.replace(event, energy=event.energy + 1.0)
        journal.append([event], env.log_time)
    store.close()
    return out
