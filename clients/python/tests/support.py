"""What several test modules share: the training models, fake servers, a lossy proxy."""

import http.server
import socket
import threading
from pathlib import Path

HH = "https://suitgraph.dev/ontologies/household#"
KITCHEN = Path(__file__).resolve().parents[3] / "tests" / "data" / "kitchen-equivalent.ttl"
K = "http://example.org/kitchen#"


def register_training_models(client, action="grasp"):
    for cls in ("Apple", "ChipsCan", "SugarBox", "Mug", "TennisBall"):
        client.register_model(action, cls, name=f"{action}-{cls.lower()}", parameters={"approach": "side"},
                              uri=f"file:///models/{action}/{cls}.gp", training={"executions": 25, "successes": 10})


ONTOLOGY_JSON = ('{"id":1,"format":"rdfxml","classes":3,"subclass_edges":2,"max_depth":2,'
                 '"multi_parent_classes":0,"sha256":"00","warnings":[],"active":true,'
                 '"created_at":"2026-01-01T00:00:00.000Z","iri_mappings":0}')


SELECTION_JSON = ('{"selection_id":7,"action":"grasp","mode":"default","object_class":'
                  '{"iri":"urn:x#O","name":"O","label":null},"robot_id":null,"decision":"none",'
                  '"policy":"paper","next_step":"learn","explanation":"e","model":null,"t":0,'
                  '"candidates":[],"new_model_needed":true,"new_model_reason":"empty_cluster",'
                  '"seed":1,"created_at":"2026-01-01T00:00:00.000Z"}')


class DropFirstAnswerProxy:
    """A TCP proxy in front of the real server that forwards every request
    and passes its answer back, except the first answer to ``POST
    /v1/selections``: that one it reads from the server and then drops,
    closing the client's connection, as a proxy or Wi-Fi losing the answer
    would. The server has stored the selection by then."""

    def __init__(self, upstream: str):
        host, port = upstream.rsplit("//", 1)[1].split(":")
        self.upstream = (host, int(port))
        self.dropped = 0
        self.forwarded = 0
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.base_url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    @staticmethod
    def _read_request(conn):
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = conn.recv(65536)
            if not chunk:
                return None
            data += chunk
        head, body = data.split(b"\r\n\r\n", 1)
        length = 0
        for line in head.split(b"\r\n")[1:]:
            name, _, value = line.partition(b":")
            if name.strip().lower() == b"content-length":
                length = int(value.strip())
        while len(body) < length:
            chunk = conn.recv(65536)
            if not chunk:
                return None
            body += chunk
        return head, body

    def _serve(self, conn):
        with conn:
            request = self._read_request(conn)
            if request is None:
                return
            head, body = request
            lines = [l for l in head.split(b"\r\n") if not l.lower().startswith(b"connection:")]
            # One request per connection, so the answer ends where the
            # server closes.
            lines.append(b"Connection: close")
            with socket.create_connection(self.upstream) as up:
                up.sendall(b"\r\n".join(lines) + b"\r\n\r\n" + body)
                answer = b""
                while True:
                    chunk = up.recv(65536)
                    if not chunk:
                        break
                    answer += chunk
            if lines[0].startswith(b"POST /v1/selections") and self.dropped == 0:
                self.dropped += 1
                return  # the answer is lost; the connection closes
            self.forwarded += 1
            conn.sendall(answer)

    def close(self):
        self.sock.close()


class Recorder(http.server.BaseHTTPRequestHandler):
    """A fake server: answers each request with the next scripted answer
    (status, headers, body) and records what it was sent."""

    script = []
    seen = []
    headers = []

    def _answer(self):
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(length) if length else b""
        type(self).seen.append((self.command, self.path, self.headers.get("Idempotency-Key"), body))
        type(self).headers.append(dict(self.headers))
        status, headers, text = type(self).script.pop(0) if type(self).script else (200, {}, "{}")
        self.send_response(status)
        self.send_header("Content-Type", "application/json" if status < 400 else "application/problem+json")
        for k, v in headers.items():
            self.send_header(k, v)
        self.send_header("Content-Length", str(len(text)))
        self.end_headers()
        self.wfile.write(text.encode())

    do_GET = do_POST = do_PUT = do_DELETE = _answer

    def log_message(self, *args):
        pass


def problem_text(status, kind):
    return (f'{{"type":"https://suitgraph.dev/problems/{kind}","title":"t","status":{status},'
            f'"detail":"d"}}')
