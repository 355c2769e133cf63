"""An agent as a declared proposal source: its backend (the scripted agent or any OpenAI-compatible endpoint),
and the spec `run --agent` adds to a mission (the source itself: peers/sources/agent.py; its process:
forestboard.app.processes).

The mission must declare the source, so lockstep waits for its answer every epoch. The scripted backend is the
deterministic planner (seeded; by default with the mission's seed); the openai backend talks to a
chat-completions endpoint at a URL with a model (the key from OPENAI_API_KEY, if the endpoint needs one).
Whatever the model answers, and whether it answers at all, is recorded on the ledger; replay never asks it
again."""

from __future__ import annotations

from dataclasses import dataclass

from forestboard.errors import UserError
from peers.sources.agent_backends import OpenAIBackend, ScriptedBackend

DEFAULT_SHARE = 0.3  # the scripted agent's share of plausibly wrong proposals
DEFAULT_REQUEST_TIMEOUT_S = 60.0


def backend_of(backend: str, *, seed: int | None = None, share: float = DEFAULT_SHARE, url: str | None = None,
               model: str = "default", request_timeout: float = DEFAULT_REQUEST_TIMEOUT_S,
               structured: bool = True) -> ScriptedBackend | OpenAIBackend:
    """The backend named `backend` with its settings (UserError for a bad combination)."""
    if backend == "scripted":
        if not 0.0 <= share <= 1.0:
            raise UserError(f"--share must be within [0, 1], not {share}")
        return ScriptedBackend(seed, share=share)
    if not url:
        raise UserError("--backend openai needs --url (the endpoint's base URL, e.g. http://127.0.0.1:8000/v1)")
    if request_timeout <= 0:
        raise UserError(f"--request-timeout must be positive, not {request_timeout}")
    try:
        return OpenAIBackend(url, model, timeout=request_timeout, structured=structured)
    except ImportError:
        raise UserError("--backend openai needs the openai package: pip install 'forestboard[agent]'") \
            from None


@dataclass(frozen=True)
class AgentSpec:
    """An agent added to a run as a declared proposal source (`run --agent`): its backend (scripted or
    openai), source id, and for openai the endpoint's base URL and model."""

    backend: str = "scripted"
    source: str = "agent"
    url: str | None = None
    model: str = "default"

    def cli_args(self) -> list[str]:
        """The `forestboard agent` arguments that name this agent's backend."""
        extra = ["--url", self.url, "--model", self.model] if self.backend == "openai" and self.url else []
        return ["--source", self.source, "--backend", self.backend, *extra]

    def backend_object(self) -> ScriptedBackend | OpenAIBackend:
        """The backend itself, as `forestboard agent` would build it (UserError for a bad combination)."""
        return backend_of(self.backend, url=self.url, model=self.model)
