"""Who the governor can reach, as it sees the bus: which liveliness tokens are alive, since when each missing one
has been gone, and whether the governor itself is cut off from the bus.

A participant is lost when its token has been gone longer than the grace period *while the governor is connected*.
A token that vanishes because the governor's own link went (a router paused past its lease, or restarted) says
nothing about its owner: every token behind that link vanishes at the same moment. So while cut off nobody's
grace runs out, and when the governor is connected again every grace still running starts afresh: a robot that
really died meanwhile is lost one grace after the reconnection, one that lived comes back within it. The service
owns one Presence and changes it on its own thread only (bus callbacks enqueue; governor.service.inbox)."""

from __future__ import annotations

from collections.abc import Callable, Iterable


class Presence:
    """Liveliness and connection state, and the grace rule on top of them."""

    def __init__(self, grace: float, clock: Callable[[], float]) -> None:
        self.grace, self.clock = grace, clock
        self.alive: dict[str, bool] = {}
        self.gone_since: dict[str, float] = {}
        self.cut = False
        self.returned = False  # a token or the bus came back since `take_returned` was last asked

    def expect(self, pids: Iterable[str]) -> None:
        """Count each of `pids` not seen alive yet as gone since now."""
        now = self.clock()
        for pid in pids:
            if not self.alive.get(pid, False):
                self.gone_since.setdefault(pid, now)

    def seen(self) -> set[str]:
        """The participants whose token is alive."""
        return {p for p, a in self.alive.items() if a}

    def on_alive(self, pid: str, alive: bool) -> None:
        """A token appeared (`alive`) or vanished."""
        self.alive[pid] = alive
        if alive:
            if self.gone_since.pop(pid, None) is not None:
                self.returned = True
        else:
            self.gone_since.setdefault(pid, self.clock())

    def on_connected(self, connected: bool) -> None:
        """The governor's own link to the bus went (False) or came back (True)."""
        if connected and self.cut:
            now = self.clock()
            self.gone_since = dict.fromkeys(self.gone_since, now)
            self.returned = True
        self.cut = not connected

    def gone(self, pid: str, now: float) -> bool:
        """Whether `pid`'s token has been gone past the grace while the governor was connected."""
        since = self.gone_since.get(pid)
        return not self.cut and since is not None and now - since >= self.grace

    def gone_past_grace(self) -> set[str]:
        """Every participant `gone` now."""
        now = self.clock()
        return {p for p in self.gone_since if self.gone(p, now)}

    def take_returned(self) -> bool:
        """Whether a token or the bus came back since the last call."""
        returned, self.returned = self.returned, False
        return returned
