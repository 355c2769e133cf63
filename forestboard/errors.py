"""Errors the CLI turns into one line on stderr and an exit code."""

from __future__ import annotations


class UserError(Exception):
    """Bad input from a flag or a file: shown as one line, exit code `exit_code`."""

    def __init__(self, message: str, exit_code: int = 2) -> None:
        super().__init__(message)
        self.exit_code = exit_code


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised in the main thread like Ctrl-C (so every clean-up a Ctrl-C runs, runs): exit 143."""
