"""A chat-completions server on loopback for the agent tests: http.server in a thread on a free port, speaking
the OpenAI protocol (POST /v1/chat/completions) with replies scripted per epoch (the epoch is read from the view
the agent sends), so a mission's ledger does not depend on timing."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any

# what the server does for an epoch: ("text", content) | ("status", code) | ("slow", seconds, content)
Script = Callable[[dict[str, Any]], tuple[Any, ...]]


class ChatServer:
    """Serves until `stop`; `requests` keeps every request body (parsed) it was sent."""

    def __init__(self, script: Script, *, structured: bool = True) -> None:
        self.script, self.structured = script, structured
        self.requests: list[dict[str, Any]] = []
        server = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *_args: Any) -> None:
                pass

            def do_POST(self) -> None:  # noqa: N802
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                server.requests.append(body)
                if "response_format" in body and not server.structured:
                    return self._send(400, {"error": {"message": "response_format is not supported"}})
                view = json.loads(body["messages"][-1]["content"])
                action = server.script(view)
                if action[0] == "status":
                    return self._send(action[1], {"error": {"message": "scripted failure"}})
                if action[0] == "slow":
                    time.sleep(action[1])
                content = action[-1]
                self._send(200, {"id": "cmpl-1", "object": "chat.completion", "created": 0, "model": body["model"],
                                 "choices": [{"index": 0, "finish_reason": "stop",
                                              "message": {"role": "assistant", "content": content}}],
                                 "usage": {"prompt_tokens": 1, "completion_tokens": 1, "total_tokens": 2}})

            def _send(self, code: int, doc: dict[str, Any]) -> None:
                data = json.dumps(doc).encode()
                try:
                    self.send_response(code)
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client gave up (a reply slower than its timeout)

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self._thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
        self._thread.join(timeout=10)
