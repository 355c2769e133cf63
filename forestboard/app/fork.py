"""`forestboard fork`: a new mission that is a recorded one up to the start of epoch E, then goes on under a change
(another method, agent or site faults).

The prefix is re-run, not copied. The mission is run again from its declaration exactly as `run` runs one (robot
peers re-simulate their world from t0, in threads or as processes), with the original's recorded decisions driving
it: the cycle of the method that decided each part of the prefix (the root method, then each earlier fork's from
its epoch on, so a fork of a fork re-runs both), and, for a declared agent, the answers the ledger recorded
(`ReplayedBackend`: a model is never asked again). Lockstep makes that a pure function of the ledger, so every
event before the fork point must come out equal to the original's, byte for byte (kind, payload, log time and
hash). `PrefixCheck` compares each event as it is appended, before each epoch opens; the first that differs stops
the fork with exit 3 naming its seq (the original was not reproducible, which is worth knowing), and the
re-simulated ledger is kept for `forestboard compare`.

At the fork point the `forked` event is appended (the original's head hash there, the change in words, the fault
changes the robots and the auditor apply), then the method of the fork opens epoch E. A method left unchanged
keeps its very cycle (so a fork without a change continues as the original did: same commitments, same audit). A
new method gets a cycle of its own, but a proposal source it shares with the old method (the same class: the noisy
agent of `noisy-agent` and `noisy-agent-unverified`) carries on with its state, so it proposes at E what it
proposed in the original and only what decides on the proposals changes; its other sources start at E, seeded by
the mission seed as a run seeds them."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from forestboard.app.agents import AgentSpec
from forestboard.app.fork_plan import ForkPlan, plan_fork
from forestboard.app.mission import method_or_error
from forestboard.app.session import RunResult, drive_mission
from forestboard.errors import UserError
from governor.cycle import DecisionCycle, EpochInputs
from governor.cycle.epoch import Stats
from governor.events import AgentAnswered, Event, Forked
from governor.fold.draft import Draft
from governor.fold.evolve import apply
from governor.service.progress import Progress
from governor.state.state import State
from ledger import Envelope, LedgerStore
from peers.sources.agent import Backend, Prompt, Reply

EXIT_NOT_REPRODUCIBLE = 3


class PrefixDiverged(Exception):
    """The re-simulated prefix differs from the original at `seq`."""

    def __init__(self, seq: int, what: str) -> None:
        super().__init__(f"seq {seq}: {what}")
        self.seq, self.what = seq, what


class PrefixCheck:
    """Compares the fork's ledger, as it grows, with the original's prefix, envelope by envelope."""

    def __init__(self, prefix: list[Envelope]) -> None:
        self.prefix = prefix
        self.store: LedgerStore | None = None
        self.checked = 0

    def __call__(self, final: bool = False) -> None:
        """Check what was appended since the last call (raises PrefixDiverged); `final`: the run is over, so a
        prefix not reached is a difference too."""
        if self.store is None:
            return
        head = self.store.head().count
        stop = min(head, len(self.prefix))
        for env in self.store.read(self.checked, stop):
            want = self.prefix[env.seq]
            if (env.kind, bytes(env.payload), env.log_time, env.hash) != (
                    want.kind, bytes(want.payload), want.log_time, want.hash):
                raise PrefixDiverged(env.seq, f"the re-run wrote {env.kind}, the original {want.kind}"
                                     if env.kind != want.kind else f"the re-run's {env.kind} differs")
        self.checked = stop
        if final and stop < len(self.prefix):
            raise PrefixDiverged(stop, f"the re-run ended after {head} events, before the fork point")


class ForkCycle:
    """The decision cycle of a fork: each segment's cycle from its epoch on, its `forked` event first."""

    def __init__(self, plan: ForkPlan, check: PrefixCheck, seed: int) -> None:
        self.check = check
        self.parts: list[tuple[int, Forked | None, DecisionCycle]] = []
        for seg in plan.segments:
            if self.parts and seg.method == plan.segments[len(self.parts) - 1].method:
                cycle = self.parts[-1][2]  # the method goes on: its very cycle (its sources' state) continues
            else:
                cycle = method_or_error(seg.method).cycle(seed)
                if self.parts:
                    _carry_sources(self.parts[-1][2], cycle)
            self.parts.append((seg.start, seg.forked, cycle))
        self.current = self.parts[0][2]
        self._next = 1

    @property
    def stats(self) -> Stats:
        """The segments' instrumentation added up (each cycle counted once)."""
        total = Stats()
        for cycle in {id(c): c for _, _, c in self.parts}.values():
            for name, value in vars(cycle.stats).items():
                if isinstance(value, (int, float)):
                    setattr(total, name, getattr(total, name) + value)
        return total

    def open_epoch(self, state: State, tick: int) -> tuple[list[Event], State]:
        self.check()
        epoch = state.clock.epoch + 1
        if self._next < len(self.parts) and self.parts[self._next][0] == epoch:
            _, forked, self.current = self.parts[self._next]
            self._next += 1
            assert forked is not None
            d = Draft(state)
            apply(d, forked)
            events, after = self.current.open_epoch(d.freeze(), tick)
            return [forked, *events], after
        return self.current.open_epoch(state, tick)

    def close_epoch(self, state: State, inputs: EpochInputs) -> tuple[list[Event], State]:
        return self.current.close_epoch(state, inputs)


def _carry_sources(old: DecisionCycle, new: DecisionCycle) -> None:
    """A proposal source the new method shares with the old (the same class) carries on with its state."""
    kept = {type(a): a for a in old.allocators}
    new.allocators = tuple(kept.get(type(a), a) for a in new.allocators)


class ReplayedBackend:
    """An agent's backend in a fork: before epoch `until` the answer the original recorded (never the model), from
    it on `then`'s."""

    name = "replayed"

    def __init__(self, answers: dict[int, AgentAnswered], until: int, then: Backend) -> None:
        self.answers, self.until, self.then = answers, until, then

    def ask(self, prompt: Prompt) -> Reply:
        if prompt.epoch >= self.until:
            return self.then.ask(prompt)
        said = self.answers.get(prompt.epoch)
        if said is None:
            return Reply(text=None, outcome="missing", detail="the original recorded no answer for this epoch")
        if said.response or said.outcome == "ok":
            return Reply(text=said.response)
        return Reply(text=None, outcome=said.outcome, detail=said.detail)


def fork_mission(origin: str, epoch: int, out: str | os.PathLike[str], *, method: str | None = None,
                 agent: AgentSpec | None = None, add: list[str] | None = None, remove: list[str] | None = None,
                 peers: str = "inproc", secure: bool = True, answer_timeout: float = 600.0, stress: float | None = None,
                 on_progress: Callable[[Progress], None] | None = None) -> tuple[RunResult, Forked]:
    """Fork the ledger at `origin` at the start of `epoch` into a new ledger at `out` (see the module docstring);
    UserError (exit 3) when the re-simulated prefix differs from the original."""
    path = _out_path(out)
    if peers not in ("inproc", "processes"):
        raise UserError(f"--peers must be inproc or processes, not {peers!r}")
    plan = plan_fork(origin, epoch, method, agent, add or [], remove or [], peers, stress)
    check = PrefixCheck(plan.prefix)
    cycle = ForkCycle(plan, check, plan.decl.seed)
    backend: Any = None
    if agent is not None:
        backend = ReplayedBackend(plan.answers, epoch, agent.backend_object())
    meth = method_or_error(plan.forked.method)

    def watching(p: Progress) -> None:
        check()
        if on_progress is not None:
            on_progress(p)

    assert plan.scn is not None
    try:
        result = drive_mission(plan.scn, plan.decl, cycle, meth.policy.robot_bids, path, peers=peers,
                               on_progress=watching, answer_timeout=answer_timeout, secure=secure, agent=agent,
                               backend=backend, method=meth.name, store_hook=_hook(check))
        check(final=True)
    except PrefixDiverged as err:
        raise UserError(f"{origin}: not reproducible: the re-simulated prefix differs from the original at "
                        f"{err} (the re-run is kept in {path}; `forestboard compare` shows it)",
                        EXIT_NOT_REPRODUCIBLE) from None
    return result, plan.forked


def _hook(check: PrefixCheck) -> Callable[[LedgerStore], None]:
    def hook(store: LedgerStore) -> None:
        check.store = store

    return hook


def _out_path(out: str | os.PathLike[str]) -> Path:
    path = Path(out)
    if path.exists():
        raise UserError(f"{path}: exists; a fork never overwrites a ledger (choose another --ledger)")
    if not path.parent.is_dir():
        raise UserError(f"{path.parent}: no such folder for --ledger (create it first)")
    return path
