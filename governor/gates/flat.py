"""The flat-blackboard gate (the flat-BB ablation of paper §4, Policy blackboard="flat").

A flat blackboard keeps no ownership records, so the verifier judging a proposal on it may see the forest, the
beliefs and the constraints but none of what the governed blackboard adds: no resource locks, no robot traces
(`governor.derive.flatboard.board_view`) and no node taken (committed or running work the proposal commits
again is shown ready, `untaken`). Lock overlaps, trace overlaps and second assignments of active work
therefore go unseen; the fold writes a second assignment beside the first (governor.fold.board_delta) and the
auditor counts it as a duplicate. The checks themselves are Ω's (`governor.verify`): only what they are shown
differs."""

from __future__ import annotations

from governor.derive.cache import Derived
from governor.derive.flatboard import board_view, untaken
from governor.fold.board_delta import rewritten
from governor.proposals import Proposal, Verdict
from governor.state.state import State
from governor.verify import verify


def flat_gate(proposal: Proposal, state: State, *, cache: Derived | None = None) -> Verdict:
    """Ω over the flat blackboard's view of `state`: no locks, no traces, no node taken."""
    view = board_view(state, cache)
    return verify(proposal, untaken(view, rewritten(state, proposal.delta_f)), cache=cache)
