"""Backends of an agent (peers/sources/agent.py): what turns the epoch's view into a reply text.

- `ScriptedBackend`: a deterministic planner (seeded from (seed, source, epoch), so an agent that joins late or
  is asked again answers the same) that writes its reply as a model would, as JSON text. Each epoch it makes
  `per_epoch` slots, each filled by a kind drawn (left empty when that kind does not apply): assignments (70 %), diagnostic branches (a `diag.` node inserted near a frontier node's site),
  repairs inside an open repair scope, and constraint updates (a soft preference between two frontier nodes);
  with probability `share` one is plausibly wrong instead — each of peers/sources/noisy.py's mistakes (missing
  capability, optimistic energy, ignored lock, repair outside scope, relaxed safety hold), a hallucinated node or
  robot id, or a stale version. The proposal id names the kind (`assign-...`, `wrong-cap-...`), so the ledger's
  verdicts show which predicate caught which mistake. For tests, CI and demos.
- `OpenAIBackend`: any OpenAI-compatible chat-completions endpoint (vLLM, llama.cpp server, Ollama, ...) through
  the `openai` client (the `agent` extra): a system message with the instructions and the reply's JSON schema
  (generated from the Proposal Struct), a user message with the view as JSON; structured output
  (`response_format` json_schema) is asked for, and when the endpoint refuses it (HTTP 400) the request is made
  once more without it and not asked for again. No retries (an HTTP error or a timeout is that epoch's
  outcome); temperature 0."""

from __future__ import annotations

import json
import math
import os
import zlib
from typing import Any

import msgspec
import numpy as np

from governor.model import (
    Anchor,
    Attributes,
    Constraint,
    ConstraintScope,
    ConstraintStatus,
    Contract,
    NodeSpec,
    NodeState,
    RepairStatus,
)
from governor.proposals import BlackboardDelta, ForestDelta, Proposal, ProposalKind, TravelClaim, assignment
from governor.state.state import State
from peers.sources.agent import Prompt, Reply, reply_schema
from peers.sources.noisy import WRONG_KINDS, NoisyAgent

GOOD_KINDS = ("assign",) * 7 + ("diagnose", "repair", "constraint")  # drawn uniformly: 70 % assignments
SCRIPTED_WRONG = (*WRONG_KINDS, "ghost", "stale")


class ScriptedBackend:
    """A deterministic agent, a share of whose proposals are plausibly wrong (see the module docstring)."""

    name = "scripted"

    def __init__(self, seed: int | None = None, *, share: float = 0.3, per_epoch: int = 3) -> None:
        self.seed, self.share, self.per_epoch = seed, share, per_epoch  # seed None: the mission's

    def ask(self, prompt: Prompt) -> Reply:
        s = prompt.state
        frontier = tuple(n["id"] for n in prompt.view["frontier"])
        seed = self.seed if self.seed is not None else s.mission.seed
        rng = np.random.default_rng([seed, zlib.crc32(prompt.source.encode()), prompt.epoch])
        agent = NoisyAgent(seed, share=self.share, per_epoch=1)
        agent.name, agent.rng = prompt.source, rng
        out: list[Proposal] = []
        for k in range(self.per_epoch):
            kinds = SCRIPTED_WRONG if rng.random() < self.share else GOOD_KINDS
            kind = kinds[int(rng.integers(len(kinds)))]
            if not self._applies(agent, s, frontier, kind):
                continue  # the slot stays empty: what was drawn does not apply to this state
            p = self._make(agent, s, frontier, k, kind, rng)
            if p is not None:
                out.append(p)
        body = {"proposals": [msgspec.to_builtins(p) for p in out]}
        return Reply(text=json.dumps(body, sort_keys=True, separators=(",", ":")))

    @staticmethod
    def _applies(agent: NoisyAgent, s: State, frontier: tuple[str, ...], kind: str) -> bool:
        if kind in WRONG_KINDS:
            return agent._applies(s, frontier, kind)
        if kind == "repair":
            return any(_ready_in(s, r.scope) for r in s.books.repairs.values() if r.status is RepairStatus.OPEN)
        if kind == "constraint":
            return len(frontier) >= 2
        if kind == "diagnose":
            return any(s.forest.nodes[n].parent is not None and s.forest.nodes[n].attrs is not None for n in frontier)
        return any(agent._capable(s, n) for n in frontier)  # assign, ghost, stale

    def _make(self, agent: NoisyAgent, s: State, frontier: tuple[str, ...], k: int, kind: str,
              rng: np.random.Generator) -> Proposal | None:
        if kind in WRONG_KINDS:
            p = agent._wrong(s, frontier, k, kind)
            if p is None or (kind == "lock" and not _overlaps_a_held_lock(s, p)):
                return None  # a lock held over another interval is no mistake: the slot stays empty
            return _renamed(p, f"wrong-{kind}")
        if kind == "assign":
            p = agent._reasonable(s, frontier, k)
            return None if p is None else _renamed(p, f"assign-{p.scope[0]}-{p.coalition[0]}")
        if kind == "ghost":
            return _ghost(s, agent.name, k, rng)
        if kind == "stale":
            p = agent._reasonable(s, frontier, k)
            return None if p is None else msgspec.structs.replace(
                _renamed(p, "wrong-stale"), version=max(0, s.clock.epoch_version - 1))
        if kind == "repair":
            return self._repair(agent, s, k)
        if kind == "constraint":
            return _constraint(s, agent.name, frontier, k, rng)
        return _diagnose(s, agent.name, frontier, k, rng)

    @staticmethod
    def _repair(agent: NoisyAgent, s: State, k: int) -> Proposal | None:
        """An assignment of a ready node inside the newest open repair scope, as that repair's answer."""
        reps = sorted((r for r in s.books.repairs.values() if r.status is RepairStatus.OPEN and _ready_in(s, r.scope)),
                      key=lambda r: (r.epoch, r.id))
        rep = reps[-1]
        p = agent._reasonable(s, tuple(_ready_in(s, rep.scope)), k)
        if p is None:
            return None
        return msgspec.structs.replace(_renamed(p, f"repair-{rep.id}"), kind=ProposalKind.REPAIR,
                                       repair=rep.id, scope=tuple(rep.scope), rationale="re-assign in scope")


def _ready_in(s: State, nodes: Any) -> list[str]:
    return sorted(n for n in nodes if n in s.forest.nodes and s.forest.nodes[n].state is NodeState.READY)


def _overlaps_a_held_lock(s: State, p: Proposal) -> bool:
    """Whether a lock the proposal grants overlaps another node's lock on the same resource."""
    return any(g.start < lk.end and lk.start < g.end and lk.node != g.node
               for g in p.delta_b.locks_add for lk in s.board.locks.get(g.resource, ()))


def _renamed(p: Proposal, pid: str) -> Proposal:
    return msgspec.structs.replace(p, id=pid)


def _ghost(s: State, source: str, k: int, rng: np.random.Generator) -> Proposal:
    """An assignment naming a node or a robot the mission does not have (a hallucinated id)."""
    robots = sorted(s.board.robots)
    rid = robots[int(rng.integers(len(robots)))] if robots and rng.random() < 0.5 else "r99"
    node = "ghost.weld-7" if rid != "r99" else sorted(s.forest.nodes)[int(rng.integers(len(s.forest.nodes)))]
    claim = TravelClaim(robot=rid, path=(), energy=1.0, ticks=1, exec_energy=1.0)
    return assignment(pid="wrong-ghost", source=source, version=s.version, node=node, coalition=(rid,),
                      claims=(claim,), start=s.clock.tick, end=s.clock.tick + 10, rationale="plausible but wrong (ghost)")


def _diagnose(s: State, source: str, frontier: tuple[str, ...], k: int, rng: np.random.Generator) -> Proposal:
    """A diagnostic branch: a survey node inserted beside a frontier node's site."""
    cands = [n for n in frontier if s.forest.nodes[n].parent is not None and s.forest.nodes[n].attrs is not None]
    nid = cands[int(rng.integers(len(cands)))]
    node = s.forest.nodes[nid]
    assert node.attrs is not None and node.parent is not None
    angle = float(rng.random()) * 2 * math.pi
    x, y = node.attrs.x + 2.0 * math.cos(angle), node.attrs.y + 2.0 * math.sin(angle)
    did = f"diag.{source}.e{s.clock.epoch}.{k}"
    spec = NodeSpec(id=did, parent=node.parent, tree=node.tree, executable=True,
                    contract=Contract(summary=f"look around {nid} before work starts", anchor=Anchor(earliest=s.clock.tick)),
                    attrs=Attributes(x=round(x, 2), y=round(y, 2), caps=(), work=1.0, energy=0.0))
    return Proposal(id=f"diagnose-{nid}", kind=ProposalKind.DIAGNOSE, source=source, version=s.version,
                    scope=(node.parent, did), delta_f=ForestDelta(insert=(spec,)), rationale=f"check the site of {nid}")


def _constraint(s: State, source: str, frontier: tuple[str, ...], k: int, rng: np.random.Generator) -> Proposal:
    """A constraint update: a soft preference that two frontier nodes do not run at once."""
    i, j = sorted(int(x) for x in rng.choice(len(frontier), size=2, replace=False))
    a, b = frontier[i], frontier[j]
    con = Constraint(id=f"{source}.e{s.clock.epoch}.{k}", type="preference", scope=ConstraintScope(nodes=(a, b)),
                     check="prefer not to overlap", source=source, status=ConstraintStatus.VERIFIED_SOFT)
    return Proposal(id=f"constraint-{a}-{b}", kind=ProposalKind.CONSTRAINT, source=source, version=s.version,
                    scope=(a, b), delta_b=BlackboardDelta(constraints_add=(con,)), rationale="spread the work")


SYSTEM_PROMPT = """You are a planning agent proposing work for a multi-robot mission. You never change the mission:
every proposal you make is checked by a verifier against the mission state, and only verified proposals are
committed. Each turn you get the mission VIEW as JSON (frontier nodes you may assign, robots, locks, live
constraints, open repairs). Answer with ONE JSON object {"proposals": [...]}, nothing else; an empty list is a
valid answer. Each proposal follows the schema below. Use only node and robot ids from the view; set "version" to
mission.version; an ASSIGN commits one frontier node (delta_f.changes: [{"node": N, "trigger": "commit"}]) to a
coalition of capable idle robots, with delta_b.tasks [{"node": N, "owner": [robots], "start": tick, "end": tick}]
and one claim per robot (path may be empty, energy and ticks your estimate). Be conservative: a wrong claim is
rejected and wastes the epoch."""


class OpenAIBackend:
    """An OpenAI-compatible chat-completions endpoint (see the module docstring)."""

    name = "openai"

    def __init__(self, url: str, model: str, *, api_key: str | None = None, timeout: float = 60.0,
                 structured: bool = True, max_tokens: int = 2048) -> None:
        import openai  # the `agent` extra; imported here so the scripted backend needs nothing more

        self._openai = openai
        self.client = openai.OpenAI(base_url=url, api_key=api_key or os.environ.get("OPENAI_API_KEY") or "none",
                                    timeout=timeout, max_retries=0)
        self.model, self.structured, self.max_tokens = model, structured, max_tokens
        self.schema = reply_schema()

    def messages(self, prompt: Prompt) -> list[dict[str, str]]:
        system = f"{SYSTEM_PROMPT}\n\nReply JSON schema:\n{json.dumps(self.schema, separators=(',', ':'))}"
        return [{"role": "system", "content": system},
                {"role": "user", "content": json.dumps(prompt.view, sort_keys=True, separators=(",", ":"))}]

    def ask(self, prompt: Prompt) -> Reply:
        err = self._openai
        try:
            return self._complete(prompt, self.structured)
        except err.BadRequestError as e:
            if not self.structured:
                return Reply(text=None, outcome="http-error", detail=_status(e))
            self.structured = False  # the endpoint refuses structured output: ask plainly from now on
            try:
                return self._complete(prompt, False)
            except err.APIError as e2:
                return _failed(err, e2)
        except err.APIError as e:
            return _failed(err, e)

    def _complete(self, prompt: Prompt, structured: bool) -> Reply:
        extra: dict[str, Any] = {}
        if structured:
            extra["response_format"] = {"type": "json_schema",
                                        "json_schema": {"name": "proposals", "schema": self.schema}}
        resp = self.client.chat.completions.create(model=self.model, messages=self.messages(prompt),  # type: ignore
                                                   temperature=0, max_tokens=self.max_tokens, **extra)
        if not resp.choices:
            return Reply(text="", outcome="ok", detail="no choices in the completion")
        return Reply(text=resp.choices[0].message.content or "")


def _status(e: Any) -> str:
    code = getattr(e, "status_code", None)
    return (f"HTTP {code}: " if code is not None else "") + str(e)[:200]


def _failed(err: Any, e: Exception) -> Reply:
    if isinstance(e, err.APITimeoutError):
        return Reply(text=None, outcome="timeout", detail=str(e)[:200])
    return Reply(text=None, outcome="http-error", detail=_status(e))
