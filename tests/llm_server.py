"""A local HTTP server that speaks the Anthropic Messages and OpenAI chat-completions
wire formats, answering from a script so tests can make it fail on purpose.

Each request takes the next step of the script (the last step repeats):
    ("ok", text)              200 with a message / completion and usage fields
    ("status", code)          an error body with that HTTP status (429, 500, 401 ...)
    ("slow", seconds, text)   waits, then answers (past the client's timeout)
    ("malformed",)            200 with a body that is not the API's JSON
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

ERROR_TYPES = {400: "invalid_request_error", 401: "authentication_error",
               404: "not_found_error", 429: "rate_limit_error", 500: "api_error",
               529: "overloaded_error"}


def tokens(text: str) -> int:
    return max(1, len(text) // 4)


class Script:
    def __init__(self, steps):
        self.steps = list(steps)
        self.requests: list[dict] = []
        self.lock = threading.Lock()

    def next(self):
        with self.lock:
            return self.steps.pop(0) if len(self.steps) > 1 else self.steps[0]

    def push(self, *steps):
        with self.lock:
            self.steps = list(steps)


class Handler(BaseHTTPRequestHandler):
    protocol_version = "HTTP/1.1"

    def log_message(self, *args):  # quiet
        pass

    def _send(self, code: int, body: bytes, headers: dict | None = None):
        self.send_response(code)
        self.send_header("content-type", "application/json")
        self.send_header("content-length", str(len(body)))
        for k, v in (headers or {}).items():
            self.send_header(k, v)
        self.end_headers()
        try:
            self.wfile.write(body)
        except (BrokenPipeError, ConnectionResetError):  # the client timed out first
            pass

    def do_POST(self):
        script: Script = self.server.script
        body = json.loads(self.rfile.read(int(self.headers.get("content-length", 0))) or b"{}")
        script.requests.append({"path": self.path, "headers": dict(self.headers), "body": body})
        step = script.next()
        anthropic = self.path.endswith("/messages")
        if step[0] == "status":
            code = step[1]
            kind = ERROR_TYPES.get(code, "api_error")
            err = ({"type": "error", "error": {"type": kind, "message": f"scripted {code}"}}
                   if anthropic else {"error": {"message": f"scripted {code}", "type": kind}})
            return self._send(code, json.dumps(err).encode(), {"retry-after-ms": "10"})
        if step[0] == "malformed":
            return self._send(200, b'{"this is": not json')
        if step[0] == "slow":
            time.sleep(step[1])
        text = step[-1]
        prompt = json.dumps(body.get("messages", [])) + str(body.get("system", ""))
        n_in, n_out = tokens(prompt), tokens(text)
        if anthropic:
            out = {"id": "msg_test", "type": "message", "role": "assistant",
                   "model": body.get("model"), "content": [{"type": "text", "text": text}],
                   "stop_reason": "end_turn", "stop_sequence": None,
                   "usage": {"input_tokens": n_in, "output_tokens": n_out}}
        else:
            out = {"id": "chatcmpl-test", "object": "chat.completion", "created": 0,
                   "model": body.get("model"),
                   "choices": [{"index": 0, "finish_reason": "stop",
                                "message": {"role": "assistant", "content": text}}],
                   "usage": {"prompt_tokens": n_in, "completion_tokens": n_out,
                             "total_tokens": n_in + n_out}}
        self._send(200, json.dumps(out).encode())


class FakeLLM:
    """``with FakeLLM(steps) as llm:`` then point a client at ``llm.url``."""

    def __init__(self, steps=(("ok", "hello"),)):
        self.script = Script(steps)
        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        self.server.script = self.script
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)

    def __enter__(self):
        self.thread.start()
        return self

    def __exit__(self, *exc):
        self.server.shutdown()
        self.server.server_close()

    @property
    def requests(self):
        return self.script.requests
