"""File handling a ledger file needs whatever its format: checking what a path is, one writer's lock, a
durable directory entry, and keeping damaged bytes beside a ledger that recovery cuts back."""

from __future__ import annotations

import fcntl
import os
import shutil
from typing import BinaryIO

from .errors import LedgerError, LedgerFileMissing, NotALedger


def ledger_size(path: str) -> int:
    """The size of the ledger file at `path`; LedgerFileMissing / NotALedger when it cannot be one."""
    try:
        size = os.path.getsize(path)
    except FileNotFoundError:
        raise LedgerFileMissing(path) from None
    except OSError as e:
        raise NotALedger(path, str(e)) from None
    if not os.path.isfile(path):
        raise NotALedger(path, "not a regular file")
    if size == 0:
        raise NotALedger(path, "empty file")
    return size


def locked(f: BinaryIO, path: str) -> BinaryIO:
    """``f`` with an exclusive advisory lock: a ledger has one writer, across processes too."""
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        f.close()
        raise LedgerError(f"{path}: ledger is open for writing elsewhere") from None
    return f


def fsync_dir(path: str) -> None:
    """Make the directory entry of `path` durable."""
    fd = os.open(os.path.dirname(os.path.abspath(path)), os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def keep_damaged(path: str, offset: int) -> str:
    """Copy the bytes of `path` from `offset` on to ``<path>.damaged-<offset>``; the copy's file name."""
    kept = f"{path}.damaged-{offset}"
    with open(path, "rb") as src, open(kept, "wb") as dst:
        src.seek(offset)
        shutil.copyfileobj(src, dst)
    return os.path.basename(kept)
