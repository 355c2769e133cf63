"""The OpenAI backend asks for structured output (`response_format` json_schema) and, when the endpoint refuses it
with HTTP 400, asks the same prompt plainly and keeps asking plainly from then on; an endpoint that refuses a
plain request too gives an http-error reply, never a loop. A loopback chat server plays both endpoints."""

from __future__ import annotations

import json
from typing import Any

import pytest

import synthetic
from chat_server import ChatServer
from governor.fold.evolve import evolve, initial_state
from peers.sources.agent import Prompt

pytest.importorskip("openai")
from peers.sources.agent_backends import OpenAIBackend  # noqa: E402

ANSWER = json.dumps({"proposals": []})


def _prompt(epoch: int) -> Prompt:
    state = evolve(initial_state(), synthetic.declaration(nodes=4, robots=1, trees=1))
    return Prompt(source="agent", epoch=epoch, view={"mission": {"epoch": epoch}}, digest="d", state=state)  # type: ignore[arg-type]


def _asked(structured_server: bool, script: Any = lambda _view: ("text", ANSWER)) -> tuple[list[Any], list[Any]]:
    server = ChatServer(script, structured=structured_server)
    try:
        backend = OpenAIBackend(url=server.url, model="m", timeout=10)
        replies = [backend.ask(_prompt(e)) for e in (1, 2)]
        return replies, server.requests
    finally:
        server.stop()


@pytest.mark.timeout(60)
def test_a_400_to_structured_output_falls_back_to_plain_requests() -> None:
    replies, requests = _asked(structured_server=False)
    assert [(r.outcome, r.text) for r in replies] == [("ok", ANSWER), ("ok", ANSWER)]
    assert ["response_format" in q for q in requests] == [True, False, False]  # refused once, then plain
    # the control: an endpoint that takes structured output is asked for it every time, once per prompt
    replies, requests = _asked(structured_server=True)
    assert [r.outcome for r in replies] == ["ok", "ok"]
    assert ["response_format" in q for q in requests] == [True, True]


@pytest.mark.timeout(60)
def test_a_400_to_the_plain_request_too_is_an_http_error_reply() -> None:
    replies, requests = _asked(structured_server=False, script=lambda _view: ("status", 400))
    assert [r.outcome for r in replies] == ["http-error", "http-error"]
    assert all("HTTP 400" in r.detail for r in replies)
    assert ["response_format" in q for q in requests] == [True, False, False]
