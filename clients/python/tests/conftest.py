"""Starts the real suitgraph binary on a free loopback port with a fresh database."""

import os
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import http.server

import pytest

import support

REPO = Path(__file__).resolve().parents[3]


def _binary() -> Path:
    explicit = os.environ.get("SUITGRAPH_BIN")
    if explicit:
        return Path(explicit)
    target = Path(os.environ.get("CARGO_TARGET_DIR", REPO / "target"))
    for profile in ("debug", "release"):
        candidate = target / profile / "suitgraph"
        if candidate.exists():
            return candidate
    subprocess.run(["cargo", "build", "--bin", "suitgraph"], cwd=REPO, check=True)
    return target / "debug" / "suitgraph"


class Server:
    def __init__(self, extra_args=(), env=None):
        self.dir = tempfile.TemporaryDirectory()
        args = [
            str(_binary()),
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--database",
            os.path.join(self.dir.name, "suitgraph.db"),
            *extra_args,
        ]
        self.proc = subprocess.Popen(
            args,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env={**os.environ, "NO_COLOR": "1", "RUST_LOG": "info", **(env or {})},
        )
        self.base_url = self._wait_for_address()
        # Keep draining the log so the server never blocks on a full pipe.
        threading.Thread(target=self._drain, daemon=True).start()

    def _wait_for_address(self) -> str:
        deadline = time.monotonic() + 60
        lines = []
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                if self.proc.poll() is not None:
                    break
                continue
            lines.append(line)
            m = re.search(r"listening on (http://127\.0\.0\.1:\d+)", line)
            if m:
                return m.group(1)
        self.proc.kill()
        raise RuntimeError("suitgraph did not start:\n" + "".join(lines))

    def _drain(self):
        for _ in self.proc.stdout:
            pass

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.dir.cleanup()


@pytest.fixture
def server():
    s = Server()
    yield s
    s.stop()


@pytest.fixture
def client(server):
    from suitgraph_client import Client

    with Client(server.base_url, timeout=10.0, retries=2, backoff=0.05) as c:
        yield c


@pytest.fixture
def fake():
    support.Recorder.script, support.Recorder.seen, support.Recorder.headers = [], [], []
    srv = http.server.ThreadingHTTPServer(("127.0.0.1", 0), support.Recorder)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
