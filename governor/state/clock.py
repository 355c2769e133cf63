"""Where a mission is in time, as the fold sees it: a part of the State of its own because nearly every event
moves it and nothing else reads it beside the epoch fences.

`epoch` is the open decision epoch and `epoch_version` the version at which it opened (proposals made before it
are fenced out); `tick` is the latest simulated time an event carried; `ended` is set once by the mission's end and
refuses every later event. The value is frozen: the fold replaces it whole."""

from __future__ import annotations

import msgspec


class Clock(msgspec.Struct, frozen=True, kw_only=True, forbid_unknown_fields=True):
    """The open epoch, the version it opened at, the latest tick, and whether the mission has ended."""

    epoch: int = 0
    epoch_version: int = 0
    tick: int = 0
    ended: bool = False
