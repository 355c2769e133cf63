"""Reading a ledger for `forestboard log`: once, or following a file that is being written (`--follow`).

Once: the file is opened with the full verifying scan (forestboard.app.ledgerio) and its intact prefix is shown;
a damaged file ends with the damage line and exit 3, like every other reader.

Following: like `tail -f`, the file is polled (every `poll_s`) and, whenever it has grown, opened again with the
verifying scan and read from the first event not yet shown, so every line shown is of a verified event. A file
that does not exist yet is waited for; a torn last record is what a file being written looks like, so it is
waited on, never reported. Following ends when the mission ends (its `mission-ended` event is shown), when
`stop` is set, or on Ctrl-C. Each poll re-scans the file: cheap for the ledgers a mission writes (the XL one is
~8 MB), and it needs no cooperation from the writer."""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator

from forestboard.app.ledgerio import EXIT_DAMAGED, damage_line, open_for_reading
from forestboard.errors import UserError
from ledger import LedgerError, open_ledger
from ledger.errors import NotALedger
from replay.eventlog import Entry, EventLog


def read_once(path: str, log: EventLog) -> Iterator[Entry]:
    """The entries of the ledger's intact prefix; a damaged file then raises the damage line (exit 3)."""
    store, rec = open_for_reading(path)
    with store:
        yield from log.entries(store.read())
    if rec.first_bad_seq is not None:
        raise UserError(damage_line(path, rec), EXIT_DAMAGED)


def follow(path: str, log: EventLog, poll_s: float = 0.5, stop: threading.Event | None = None
           ) -> Iterator[Entry]:
    """The entries of a ledger being written, as they are appended, until its mission ends or `stop` is set."""
    stop = stop or threading.Event()
    seen_size, not_ledger_polls = -1, 0
    while not stop.is_set():
        size = _size(path)
        if size is not None and size != seen_size:
            try:
                store, _ = open_ledger(path, "r")
            except NotALedger as err:  # a file still being created has no header yet; a wrong file stays wrong
                not_ledger_polls += 1
                if size > 0 and not_ledger_polls * poll_s >= 2.0:
                    raise UserError(f"{path}: not a forestboard ledger ({err.reason})") from None
                stop.wait(poll_s)
                continue
            except LedgerError:
                stop.wait(poll_s)
                continue
            except (IsADirectoryError, PermissionError) as err:
                raise UserError(f"{path}: cannot read ({err.strerror})") from None
            seen_size, not_ledger_polls = size, 0
            with store:
                if log.next_seq > store.head().count:
                    raise UserError(f"{path}: the ledger got shorter while it was followed (it was replaced)")
                for entry in log.entries(store.read(log.next_seq)):
                    yield entry
                    if entry.kind == "mission-ended":
                        return
        stop.wait(poll_s)


def _size(path: str) -> int | None:
    try:
        return os.stat(path).st_size
    except FileNotFoundError:
        return None


def wait_note(path: str) -> str:
    """The one line said while a file to follow does not exist yet."""
    return f"forestboard log: waiting for {path} to be written (Ctrl-C stops)"

