"""Every failure the ledger reports, under one root.

Callers (the governor, the replay layer, the CLI) catch ``LedgerError`` to turn any problem with a ledger into
a one-line message; the subclasses carry the data needed to act on it (the head to retry against, the byte
offset where a file went bad). Bad bytes from a file never escape as a library traceback: they become one of
these.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .envelope import Recovery


class LedgerError(Exception):
    """Root of every error the ledger raises."""


class HeadMismatch(LedgerError):
    """A conditional append named a head that is not the store's head; nothing was written."""

    def __init__(self, expected: str, actual: str) -> None:
        self.expected = expected
        self.actual = actual
        super().__init__(f"stale head: append expected {expected[:12]}…, store head is {actual[:12]}…")


class ChainBroken(LedgerError):
    """An envelope does not continue the hash chain where it claims to."""

    def __init__(self, seq: int, expected: str, found: str) -> None:
        self.seq = seq
        self.expected = expected
        self.found = found
        super().__init__(f"hash chain broken at seq {seq}: expected {expected}, found {found}")


class InvalidEvent(LedgerError):
    """A pending event cannot be sealed (payload not a JSON object, negative log time, empty kind)."""

    def __init__(self, seq: int, reason: str) -> None:
        self.seq = seq
        self.reason = reason
        super().__init__(f"event {seq} rejected: {reason}")


class NotALedger(LedgerError):
    """The file exists but is not a forestboard ledger (not MCAP, or an MCAP without the ledger mark)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: not a forestboard ledger ({reason})")


class LedgerFileMissing(LedgerError):
    """No file at the given path."""

    def __init__(self, path: str) -> None:
        self.path = path
        super().__init__(f"{path}: no such ledger file")


class LedgerExists(LedgerError):
    """A new ledger was asked for at a path that is taken; nothing was written (a ledger is never overwritten)."""

    def __init__(self, path: str) -> None:
        self.path = path
        super().__init__(f"{path}: file exists; open it instead of creating it")


class LedgerUnwritable(LedgerError):
    """A new ledger file cannot be made at the path (a read-only folder, no permission, not a folder)."""

    def __init__(self, path: str, reason: str) -> None:
        self.path = path
        self.reason = reason
        super().__init__(f"{path}: cannot create the ledger file ({reason})")


class CorruptLedger(LedgerError):
    """A ledger file is damaged in a way the caller must see; ``recovery`` says what is still intact."""

    def __init__(self, path: str, recovery: Recovery) -> None:
        self.path = path
        self.recovery = recovery
        super().__init__(
            f"{path}: corrupt ledger, {recovery.intact_events} intact events, "
            f"damage at byte {recovery.damage_offset}: {recovery.reason}"
        )
