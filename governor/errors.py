"""Errors of the governor core. One root; each subclass carries what a caller needs to report it.

Not every failure inside the core is one of these: the belief and pricing helpers (`beliefs`, `cost`) raise
`ValueError` for a claim that cannot be priced, and the verifier and the coarse gate record a malformed proposal
as "malformed proposal: <exception class>: <text>" on the ledger — so those keep raising `ValueError`, whose
name is part of recorded verdicts."""

from __future__ import annotations


class GovernorError(Exception):
    """Root of every error the governor core raises."""


class IllegalTransition(GovernorError):
    """A node-state trigger that the transition table does not allow; the state is left untouched."""

    def __init__(self, node: str, state: str, trigger: str) -> None:
        super().__init__(f"node {node!r}: trigger {trigger!r} is illegal in state {state!r}")
        self.node, self.state, self.trigger = node, state, trigger


class NotApplicable(GovernorError):
    """An event that cannot be applied to the state it is folded onto (unknown node, robot, duplicate id...)."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(f"{kind}: {reason}")
        self.kind, self.reason = kind, reason


class UndeclaredMission(NotApplicable):
    """An event folded before the mission was declared (or a second declaration)."""


class BadConfiguration(GovernorError, ValueError):
    """A governor service asked to run with settings it cannot run with (an unknown mode, an empty journal)."""


class VersionMismatch(GovernorError):
    """A state handed to the journal is not at the version its store or its events say it must be."""

    def __init__(self, what: str, expected: int, actual: int) -> None:
        super().__init__(f"{what} is at version {actual}, expected {expected}")
        self.what, self.expected, self.actual = what, expected, actual


class InvalidKey(GovernorError):
    """A mission id, peer id or channel that cannot be part of a bus key."""

    def __init__(self, what: str, name: str, reason: str) -> None:
        super().__init__(f"invalid {what} {name!r}: {reason}")
        self.what, self.name, self.reason = what, name, reason


class BadEnvelope(GovernorError):
    """A ledger envelope whose payload is not the event its kind names."""

    def __init__(self, seq: int, reason: str) -> None:
        super().__init__(reason)
        self.seq, self.reason = seq, reason
