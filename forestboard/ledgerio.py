"""Opening ledger files for the CLI: every ledger problem becomes a UserError with one clear line."""

from __future__ import annotations

import sys

from forestboard.errors import UserError
from ledger import LedgerError, MCAPStore, Recovery, open_ledger
from ledger.errors import CorruptLedger, LedgerFileMissing, NotALedger

EXIT_DAMAGED = 3


def open_for_reading(path: str, *, full_scan: bool = False) -> tuple[MCAPStore, Recovery]:
    """Open `path` read-only: through its index when intact (fast), else its verified prefix."""
    try:
        if full_scan:
            return open_ledger(path, "r")
        try:
            store = MCAPStore.open(path, "r")
            return store, store.recovery
        except CorruptLedger:
            return open_ledger(path, "r")
    except LedgerFileMissing:
        raise UserError(f"{path}: no such file") from None
    except NotALedger as err:
        raise UserError(f"{path}: not a forestboard ledger ({err.reason})") from None
    except LedgerError as err:
        raise UserError(f"{path}: {err}") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a ledger file") from None
    except PermissionError:
        raise UserError(f"{path}: permission denied") from None


def damage_line(path: str, rec: Recovery) -> str:
    """One line: what is damaged, where, how much is intact."""
    where = f"seq {rec.first_bad_seq}" if rec.first_bad_seq is not None else "its end"
    at = f" (byte {rec.damage_offset})" if rec.damage_offset is not None else ""
    return f"{path}: ledger damaged at {where}{at}: {rec.reason}; {rec.intact_events} events intact"


def warn_damage(path: str, rec: Recovery) -> None:
    if rec.first_bad_seq is not None:
        print(f"warning: {damage_line(path, rec)}; reading the intact prefix", file=sys.stderr)
