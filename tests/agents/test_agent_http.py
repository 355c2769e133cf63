"""An agent on a real chat-completions endpoint (a loopback HTTP server with scripted replies): the mission
finishes, every reply is on the ledger with its outcome, no bad proposal is committed, and the ledger replays
to the same head with the server stopped."""

from __future__ import annotations

import io
import json
import contextlib
from pathlib import Path
from typing import Any

import pytest

from chat_server import ChatServer
from agent_support import events, run_mission
from forestboard.cli import main
from governor.events import RESPONSE_CAP, AgentAnswered, Committed, EpochEnded, VerificationRecorded
from ledger import MCAPStore
from peers.sources.agent import AgentClient
from peers.sources.agent_backends import OpenAIBackend

pytest.importorskip("openai")

SCHEDULE = ("valid", "not-json", "ghost", "oversize", "http-500", "slow", "valid", "fenced")
EXPECTED = {"valid": "ok", "not-json": "not-json", "ghost": "schema", "oversize": "oversize", "http-500": "http-error",
            "slow": "timeout", "fenced": "ok"}


def kind_of(epoch: int) -> str:
    return SCHEDULE[epoch % len(SCHEDULE)] if epoch <= 24 else "valid"


def constraint(view: dict[str, Any], tag: str) -> dict[str, Any]:
    """A valid proposal made from the view alone: a soft preference between two frontier nodes."""
    a, b = (n["id"] for n in view["frontier"][:2])
    cid = f"llm.{tag}.{view['mission']['epoch']}"
    return {"id": tag, "kind": "constraint", "version": view["mission"]["version"], "scope": [a, b],
            "delta_b": {"constraints_add": [{"id": cid, "type": "preference", "scope": {"nodes": [a, b]},
                                             "status": "verified-soft", "source": "llm"}]}}


def script(view: dict[str, Any]) -> tuple[Any, ...]:
    kind = kind_of(view["mission"]["epoch"])
    two = len(view["frontier"]) >= 2
    if kind in ("valid", "fenced"):
        body = json.dumps({"proposals": [constraint(view, "prefer")] if two else []})
        return ("text", f"```json\n{body}\n```" if kind == "fenced" else body)
    if kind == "not-json":
        return ("text", "Sure! Here is my plan: {proposals: [assign r01 to the pump")
    if kind == "ghost":
        robot = view["robots"][0]["id"]
        ghost = {"id": "ghost", "kind": "assign", "version": view["mission"]["version"], "scope": ["weld.tower.9"],
                 "coalition": [robot], "delta_f": {"changes": [{"node": "weld.tower.9", "trigger": "commit"}]},
                 "delta_b": {"tasks": [{"node": "weld.tower.9", "owner": [robot], "start": 0, "end": 5}]}}
        stale = {**constraint(view, "stale"), "version": 1} if two else ghost
        return ("text", json.dumps({"proposals": [ghost, stale, {"kind": "teleport"}]}))
    if kind == "oversize":
        return ("text", json.dumps({"proposals": [], "thoughts": "x" * 70_000}))
    if kind == "http-500":
        return ("status", 500)
    return ("slow", 3.0, json.dumps({"proposals": []}))


@pytest.mark.network
@pytest.mark.timeout(300)
def test_an_agent_on_a_chat_endpoint_every_reply_recorded_nothing_bad_committed_replay_without_it(
        tmp_path: Path) -> None:
    server = ChatServer(script)
    path = tmp_path / "agent.mcap"
    store = MCAPStore.create(path)
    try:
        backend = OpenAIBackend(server.url, "scripted-model", timeout=1.0)
        envs = run_mission({"llm": lambda bus, m: AgentClient(bus, m, "llm", backend)}, store=store)
    finally:
        server.stop()
        store.close()
    evs = events(envs)
    epochs = [e.epoch for e in evs if isinstance(e, EpochEnded)]
    said = {e.epoch: e for e in evs if isinstance(e, AgentAnswered)}
    assert len(epochs) > len(SCHEDULE) and sorted(said) == epochs  # every epoch's reply is on the ledger
    for epoch, rec in said.items():
        assert rec.source == "llm" and len(rec.view_digest) == 64
        assert rec.outcome == EXPECTED[kind_of(epoch)], (epoch, rec)
    over = [r for e, r in said.items() if kind_of(e) == "oversize"]
    assert over and all(r.truncated and len(r.response) == RESPONSE_CAP and not r.proposals for r in over)
    assert all("HTTP 500" in r.detail for e, r in said.items() if kind_of(e) == "http-500")
    ghosts = [r for e, r in said.items() if kind_of(e) == "ghost"]
    assert ghosts and all(r.proposals[0] == f"llm-e{r.epoch}-0-ghost" and len(r.proposals) == 2 for r in ghosts)
    # the verifier judged every proposal that came; none from a bad reply was committed
    verdicts = {e.verdict.proposal: e.verdict for e in evs if isinstance(e, VerificationRecorded) and e.source == "llm"}
    bad = {p for e, r in said.items() if kind_of(e) == "ghost" for p in r.proposals}
    assert bad and bad <= verdicts.keys() and all(not verdicts[p].ok for p in bad)
    committed = {e.proposal for e in evs if isinstance(e, Committed) and e.source == "llm"}
    assert committed and not committed & bad
    assert all(kind_of(int(p.split("-")[1][1:])) in ("valid", "fenced") for p in committed)
    # replay: the server is gone, the ledger alone gives the same head
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["replay", str(path), "--json"]) == 0
    assert json.loads(out.getvalue())["head_hash"] == envs[-1].hash
    # audit: per-source accounting and one proposal explained, from the file alone
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["audit", str(path), "--json"]) == 0
    llm = json.loads(out.getvalue())["sources"]["llm"]
    assert llm["committed"] == len(committed) and llm["rejected"]["dep"] >= len(bad)
    assert llm["answers"] == {o: sum(1 for r in said.values() if r.outcome == o) for o in set(EXPECTED.values())
                              if any(r.outcome == o for r in said.values())}
    ghost = sorted(bad)[0]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert main(["audit", str(path), "--proposal", ghost]) == 0
    text = out.getvalue()
    assert "not committed" in text and "unknown node weld.tower.9" in text and "the model said" in text
    assert main(["audit", str(path), "--proposal", "no-such-id"]) == 2
