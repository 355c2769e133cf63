"""An agent as a declared proposal source: a program (a language model behind an HTTP endpoint, a scripted
planner) that reads the mission state each epoch and proposes, and whose every word is a fact on the ledger.

The client joins a mission like any declared source (peers/sources/source.py: a verified replica through the shared
follower, the liveliness token, one answer per epoch, kept per epoch so a re-announced epoch gets the same
answer), folds the replica with `governor.fold.evolve` into the mission State, and at each epoch builds the **view**
(`governor.derive.agent_view`, documented there) its backend reasons over. The backend answers with text; the
client reads it (`read_reply`) into typed proposals and sends them with what the model said (messages.AgentSaid: the ledger
version the view was built from, the view's digest, the response text, the outcome of reading it), which the
governor checks against the view it rebuilds itself and records as an AgentAnswered event before the proposals'
verdicts (a view that is not the governor's is a `view-mismatch` rejection instead). Replay and audit read that
record; they never ask the model again.

Reading a reply is strict and never raises: a reply longer than `max_reply` characters is "oversize", text that
is no JSON is "not-json", an item that is no Proposal is dropped and the outcome is "schema"; a backend that
could not answer (HTTP error, timeout) says so in its outcome. In every such case the answer is whatever valid
proposals remain, possibly none, and the epoch goes on. What is judged is left to the governor: a proposal that
names unknown nodes or robots, or was made against a stale version, is sent as the model wrote it, so the
verifier's rejection (predicate and reason) is on the ledger; the client only notes such ids in `detail`.

Ids: a model cannot know which proposal ids the mission has used, so the client names each proposal
`<source>-e<epoch>-<k>-<id the model gave>` (cut to a safe alphabet and length), and sets `source` to its own
id; a missing `version` is the view's.

`t_propose` sums the wall-clock of the client's answers (building the view, asking the backend, reading the reply):
the agent's share of a mission's proposal time, reported beside the decision time and never on the ledger."""

from __future__ import annotations

import re
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import msgspec

from governor.derive.agent_view import agent_view, view_digest
from governor.events import RESPONSE_CAP, Event
from governor.fold.evolve import fold, initial_state
from governor.messages import AgentSaid
from governor.proposals import Proposal, delta_nodes
from governor.state.state import State, Undeclared
from ledger.trust import SealVerifier
from peers.bus import Bus
from peers.sources.source import Answer, SourceRunner, SourceView

MAX_REPLY = 65536  # characters of a reply the client reads at all; a longer one is "oversize" and proposes nothing
MAX_PROPOSALS = 16  # proposals taken from one reply (the rest are dropped and noted)

__all__ = ["MAX_PROPOSALS", "MAX_REPLY", "AgentClient", "Backend", "Prompt", "Reply", "read_reply",
           "reply_schema"]


class ReplySchema(msgspec.Struct, kw_only=True):
    """What a model answers: the proposals it makes this epoch (possibly none)."""

    proposals: list[Proposal] = []


def reply_schema() -> dict[str, Any]:
    """The JSON schema of a reply, generated from the Proposal Struct (msgspec.json.schema)."""
    return msgspec.json.schema(ReplySchema)


@dataclass(frozen=True)
class Prompt:
    """What a backend is handed each epoch: the view (JSON-ready), its digest, and the folded State (for a
    backend that plans on the belief map, like the scripted one; a model is shown the view only)."""

    source: str
    epoch: int
    view: dict[str, Any]
    digest: str
    state: State


@dataclass(frozen=True)
class Reply:
    """A backend's answer: the response text, or None with the outcome that says why there is none."""

    text: str | None
    outcome: str = "ok"
    detail: str = ""


class Backend(Protocol):
    name: str

    def ask(self, prompt: Prompt) -> Reply: ...


_ID_CHARS = re.compile(r"[^A-Za-z0-9_.-]")
_FENCE = re.compile(r"^\s*```[A-Za-z0-9]*\s*\n(.*?)\n?```\s*$", re.S)


def read_reply(text: str, *, source: str, epoch: int, version: int, state: State | None = None,
               max_reply: int = MAX_REPLY) -> tuple[list[Proposal], str, str]:
    """The proposals in a reply, the outcome and its detail (see the module docstring); never raises."""
    if len(text) > max_reply:
        return [], "oversize", f"{len(text)} characters, more than the {max_reply} read"
    fenced = _FENCE.match(text)
    try:
        doc = msgspec.json.decode((fenced.group(1) if fenced else text).encode())
    except msgspec.DecodeError as err:
        return [], "not-json", str(err)[:200]
    items = doc.get("proposals") if isinstance(doc, dict) else doc
    if not isinstance(items, list):
        return [], "schema", "the reply holds no list of proposals"
    out: list[Proposal] = []
    errors: list[str] = []
    for k, item in enumerate(items[:MAX_PROPOSALS]):
        try:
            out.append(_proposal(item, source=source, epoch=epoch, k=k, version=version))
        except (msgspec.ValidationError, TypeError, ValueError) as err:
            errors.append(f"item {k}: {str(err)[:120]}")
    if len(items) > MAX_PROPOSALS:
        errors.append(f"{len(items) - MAX_PROPOSALS} proposals over the {MAX_PROPOSALS} taken")
    if errors:
        return out, "schema", f"{len(errors)} dropped; " + "; ".join(errors[:3])
    unknown = sorted(_unknown_ids(out, state)) if state is not None else []
    if unknown:
        return out, "ok", "names unknown ids: " + ", ".join(unknown[:8])
    return out, "ok", ""


def _proposal(item: Any, *, source: str, epoch: int, k: int, version: int) -> Proposal:
    if not isinstance(item, dict):
        raise TypeError("a proposal is a JSON object")
    given = str(item.get("id", ""))
    mid = _ID_CHARS.sub("_", given)[:48]
    fields = {**item, "id": f"{source}-e{epoch}-{k}" + (f"-{mid}" if mid else ""), "source": source}
    fields.setdefault("version", version)
    return msgspec.convert(fields, Proposal)


def _unknown_ids(proposals: list[Proposal], state: State) -> set[str]:
    """Node and robot ids the proposals name that the state does not hold (inserted nodes aside)."""
    inserted = {n.id for p in proposals for n in p.delta_f.insert}
    nodes = {n for p in proposals for n in (*p.scope, *delta_nodes(p.delta_f, p.delta_b))}
    robots = {r for p in proposals for r in (*p.coalition, *(c.robot for c in p.claims))}
    return {n for n in nodes - inserted if n not in state.forest.nodes} | {r for r in robots if r not in state.board.robots}


class AgentClient(SourceRunner):
    """A declared source whose proposals come from a backend, with what it said recorded on the ledger."""

    def __init__(self, bus: Bus, mission: str, source_id: str, backend: Backend, *,
                 verifier: SealVerifier | None = None, log: Callable[[str], None] | None = None,
                 catch_up_timeout: float = 120.0, max_reply: int = MAX_REPLY) -> None:
        super().__init__(bus, mission, source_id, self._timed, verifier=verifier, log=log,
                         catch_up_timeout=catch_up_timeout)
        self.t_propose = 0.0  # wall-clock of answering (view, model, reply): proposal time, never on the ledger
        self.backend = backend
        self.max_reply = max_reply
        self.state: State | Undeclared = initial_state()
        self._pending: list[Event] = []
        self.asked = 0

    def on_event(self, event: Event, seq: int, live: bool) -> None:
        super().on_event(event, seq, live)
        self._pending.append(event)

    def current_state(self) -> State:
        """The mission State at the replica's head (the pending events folded in; asked once an epoch is open)."""
        if self._pending:
            events, self._pending = self._pending, []
            self.state = fold(self.state, events)
        if isinstance(self.state, Undeclared):
            raise ValueError("no mission declared yet")
        return self.state

    def _timed(self, view: SourceView) -> Answer:
        t0 = time.perf_counter()  # wall-clock: a model's answer is mostly waiting, which CPU time would miss
        try:
            return self._propose(view)
        finally:
            self.t_propose += time.perf_counter() - t0

    def _propose(self, view: SourceView) -> Answer:
        state = self.current_state()
        body = agent_view(state, self.source_id, view.frontier)
        digest = view_digest(body)
        self.asked += 1
        try:
            reply = self.backend.ask(Prompt(source=self.source_id, epoch=view.epoch, view=body, digest=digest,
                                            state=state))
        except Exception as err:  # a backend's own failure is an outcome, never a dead source
            reply = Reply(text=None, outcome="error", detail=f"{type(err).__name__}: {err}"[:200])
        if reply.text is None:
            self.log(f"epoch {view.epoch}: no reply ({reply.outcome}: {reply.detail})")
            return Answer(proposals=(), said=AgentSaid(version=state.version, view_digest=digest,
                                                       outcome=reply.outcome, detail=reply.detail[:400]))
        proposals, outcome, detail = read_reply(reply.text, source=self.source_id, epoch=view.epoch,
                                                version=view.version, state=state, max_reply=self.max_reply)
        if outcome != "ok":
            self.log(f"epoch {view.epoch}: {outcome}: {detail}")
        said = AgentSaid(version=state.version, view_digest=digest, response=reply.text[:RESPONSE_CAP + 1],
                         outcome=outcome, detail=detail[:400])
        return Answer(proposals=tuple(proposals), said=said)

