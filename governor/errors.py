"""Errors of the governor core. One root; each subclass carries what a caller needs to report it."""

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
