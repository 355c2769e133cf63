"""Errors of the replay layer."""

from __future__ import annotations


class ReplayError(Exception):
    """Root of every error the replay layer raises."""


class AuditError(ReplayError):
    """The ledger cannot be audited (no declaration, or one that does not match the regenerated scenario)."""


class VersionOutOfRange(ReplayError):
    def __init__(self, version: int, count: int) -> None:
        super().__init__(f"version {version} is out of range: the ledger holds versions 0..{count}")
        self.version, self.count = version, count
