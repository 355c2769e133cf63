"""Errors of the peers: one root for every reason a peer cannot take part in a mission."""

from __future__ import annotations


class PeerError(Exception):
    """A peer cannot take part (no mission found, a broken ledger it cannot repair, ...)."""


class ConfigError(PeerError, ValueError):
    """A bus config value did not read back as written (an ignored or rejected key)."""


class BusUnavailable(PeerError, ConnectionError):
    """No bus session could be opened: nothing listening at a connect endpoint, or a listen endpoint taken."""
