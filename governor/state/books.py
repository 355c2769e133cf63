"""The governance bookkeeping of a mission: what the governor has done rather than what the world or the plan is.

The commit of each proposal by version (a second commit of one proposal does not apply), the repairs scoped and
their outcome, the inputs refused by reason, and counters of epochs and commits with the last epoch that made
progress. Progress is mission work put in motion (a commit that commits an executable node that is not
diagnostic: an assignment, a swap, a repair's reassignment) or done (its completion); a commit that inserts a
diagnostic branch, admits a constraint, defers or relaxes, and the work on a diagnostic node (a survey, a scout,
a source's "look around"), is activity, not progress, so a source that commits such things every epoch cannot
keep a stalled mission alive (the stall rule, `governor/cycle/algorithm.py`). None of it is blackboard: no
proposal reads or writes it, and the verifier never consults it."""

from __future__ import annotations

import msgspec

from governor.state.blackboard import RepairRecord


class Books(msgspec.Struct, kw_only=True, forbid_unknown_fields=True):
    """Commits by proposal, repairs, refused inputs by reason, and the epoch and commit counters."""

    committed: dict[str, int] = {}
    repairs: dict[str, RepairRecord] = {}
    inputs_rejected: dict[str, int] = {}
    epochs: int = 0
    commits: int = 0
    progress_epoch: int = 0
