"""Opening ledger files for the CLI: every ledger problem becomes a UserError with one clear line.

Every command that reads a ledger opens it with the full verifying scan (`open_ledger`: each batch decoded and
its hashes recomputed, the file's records checked), so damage anywhere in the file is known before anything is
answered. A command then asks `answerable` for the version it needs: a version the verified chain covers is
answered (with one warning line when the file is damaged later on); a version beyond the first bad seq is one
line naming that seq and exit 3. Never a clean answer over a corrupt middle."""

from __future__ import annotations

import sys

from forestboard.errors import UserError
from ledger import LedgerError, MCAPStore, Recovery, open_ledger
from ledger.errors import CorruptLedger, LedgerFileMissing, NotALedger

EXIT_DAMAGED = 3


def open_for_reading(path: str) -> tuple[MCAPStore, Recovery]:
    """Open `path` read-only after a full verifying scan: the store holds the file's verified prefix."""
    try:
        return open_ledger(path, "r")
    except LedgerFileMissing:
        raise UserError(f"{path}: no such file") from None
    except NotALedger as err:
        raise UserError(f"{path}: not a forestboard ledger ({err.reason})") from None
    except CorruptLedger as err:
        raise UserError(damage_line(path, err.recovery), EXIT_DAMAGED) from None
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


def damaged(path: str, seq: int, reason: str | None) -> UserError:
    """The one-line error (exit 3) for a ledger whose chain is not valid from `seq` on."""
    return UserError(f"{path}: ledger damaged at seq {seq}: {reason}; {seq} events intact", EXIT_DAMAGED)


def answerable(path: str, rec: Recovery, version: int | None) -> None:
    """Raise (exit 3, one line) unless the verified chain covers `version` (None: the head of the file).
    When it does but the file is damaged after it, or was not closed, say so in one warning line."""
    bad = rec.first_bad_seq
    if bad is not None and (version is None or version > bad):
        raise UserError(damage_line(path, rec), EXIT_DAMAGED)
    if bad is not None:
        print(f"warning: {path}: ledger damaged from seq {bad} on ({rec.reason}); version {version} is verified",
              file=sys.stderr)
    elif rec.reason is not None:
        print(f"warning: {path}: {rec.reason}", file=sys.stderr)

