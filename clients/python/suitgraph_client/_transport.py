"""What both clients share about sending a request: the call it describes,
the retry rules, Retry-After and the reading of problem answers.

Nothing here does I/O: :class:`Client` and :class:`AsyncClient` each run
the same :class:`Attempts` in a loop of a dozen lines, one with
``time.sleep`` and ``httpx.Client``, the other with ``asyncio.sleep`` and
``httpx.AsyncClient``.
"""

from __future__ import annotations

import email.utils
import json
import random
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any, Callable, Dict, Generic, Optional, TypeVar, Union

import httpx

from .errors import InvalidResponseError, ProblemError, TransportError

T = TypeVar("T")

__version__ = "0.2.0"

#: Answers worth another try of a request that may be repeated.
RETRY_STATUSES = frozenset({429, 502, 503, 504})

#: Methods whose repetition changes nothing on the server.
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})

#: Failures after which the request may or may not have reached the
#: server. Others (an unsupported URL scheme, a proxy refusing the
#: request) fail the same way on every try.
RETRYABLE_ERRORS = (httpx.TimeoutException, httpx.NetworkError, httpx.RemoteProtocolError)

IDEMPOTENCY_KEY = "Idempotency-Key"


@dataclass(frozen=True)
class Call(Generic[T]):
    """One request of the API and how to read its answer.

    Built once per client method call, so the ``Idempotency-Key`` in
    ``headers`` is the same on every retry of that call.
    """

    method: str
    path: str
    read: Callable[[httpx.Response], T]
    #: What the answer is read as, in the OpenAPI document's terms: a
    #: schema name (``SelectionDto``), ``[Schema]`` for a JSON array,
    #: ``text`` for a text body. The contract test compares it with the
    #: operation's responses.
    returns: str
    params: Dict[str, str] = field(default_factory=dict)
    json: Any = None
    content: Optional[bytes] = None
    headers: Dict[str, str] = field(default_factory=dict)
    #: The body is read by the caller, line by line (the history export).
    stream: bool = False

    @property
    def idempotency_key(self) -> Optional[str]:
        return self.headers.get(IDEMPOTENCY_KEY)


@dataclass(frozen=True)
class Settings:
    """A client's connection and retry settings (see :class:`Client`)."""

    base_url: str
    token: Optional[str] = field(default=None, repr=False)
    timeout: float = 5.0
    retries: int = 3
    backoff: float = 0.2
    max_backoff: float = 5.0
    max_retry_after: float = 30.0

    @classmethod
    def of(
        cls,
        base_url: str,
        token: Optional[str],
        timeout: float,
        retries: int,
        backoff: float,
        max_backoff: float,
        max_retry_after: float,
    ) -> "Settings":
        return cls(
            base_url=base_url.rstrip("/"),
            token=token or None,
            timeout=float(timeout),
            retries=max(0, int(retries)),
            backoff=float(backoff),
            max_backoff=float(max_backoff),
            max_retry_after=max(0.0, float(max_retry_after)),
        )

    def request(self, http: Union[httpx.Client, httpx.AsyncClient], call: Call[Any]) -> httpx.Request:
        headers = {"User-Agent": f"suitgraph-client/{__version__}", **call.headers}
        if self.token:
            headers["Authorization"] = f"Bearer {self.token}"
        return http.build_request(
            call.method,
            self.base_url + call.path,
            params=call.params or None,
            json=call.json,
            content=call.content,
            headers=headers,
            timeout=self.timeout,
        )


class Attempts:
    """The retry rules of one call, the same for both clients.

    A read, and a write that carries an ``Idempotency-Key``, is retried up
    to ``retries`` times after a connection failure or timeout and after a
    429 or 5xx answer (504 ``outcome-unknown`` included: the retry with the
    same key is answered with what was stored), with exponential backoff
    and jitter, and never sooner than the answer's ``Retry-After`` (itself
    bounded by ``max_retry_after``). A write without a key is sent once:
    its answer may have been lost after it was stored.
    """

    def __init__(self, settings: Settings, call: Call[Any]):
        self.settings = settings
        self.call = call
        self.retryable = call.method.upper() in SAFE_METHODS or call.idempotency_key is not None
        self.attempt = 0

    def failed(self, error: httpx.TransportError) -> float:
        """The seconds to wait before the next try after ``error``, or raises."""
        where = f"{self.call.method} {self.settings.base_url}{self.call.path}"
        if not isinstance(error, RETRYABLE_ERRORS):
            raise TransportError(f"{where} failed: {error!r}") from error
        if not self.retryable:
            raise TransportError(
                f"{where} failed: {error!r} (a write without an Idempotency-Key is not "
                "retried: it may have been stored)"
            ) from error
        if self.attempt >= self.settings.retries:
            raise TransportError(f"{where} failed after {self.attempt + 1} attempt(s): {error!r}") from error
        return self._next(None)

    def answered(self, response: httpx.Response) -> Optional[float]:
        """None when ``response`` is the answer; else the seconds to wait
        before the next try, or raises its :class:`ProblemError`. A streamed
        response must have been read when it is an error."""
        status = response.status_code
        if status < 400:
            return None
        if not self.retryable or (status < 500 and status not in RETRY_STATUSES):
            raise problem(response)
        if self.attempt >= self.settings.retries:
            raise problem(response)
        return self._next(retry_after(response))

    def _next(self, server_delay: Optional[float]) -> float:
        s = self.settings
        delay = min(s.max_backoff, s.backoff * (2.0**self.attempt))
        delay *= 0.5 + random.random() / 2
        if server_delay is not None:
            # The server said when; the bound keeps a wrong header from
            # stalling the robot.
            delay = max(delay, min(server_delay, s.max_retry_after))
        self.attempt += 1
        return delay


def cut_off(settings: Settings, call: Call[Any], error: httpx.TransportError) -> TransportError:
    """A streamed answer that broke off: not retried, since the lines read
    so far were handed out already."""
    return TransportError(f"{call.method} {settings.base_url}{call.path}: the answer broke off: {error!r}")


def retry_after(response: httpx.Response) -> Optional[float]:
    """The answer's ``Retry-After`` in seconds (a delay or an HTTP date), if any."""
    value = response.headers.get("Retry-After")
    if not value:
        return None
    value = value.strip()
    try:
        return max(0.0, float(value))
    except ValueError:
        pass
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    if when.tzinfo is None:
        when = when.replace(tzinfo=timezone.utc)
    return max(0.0, (when - datetime.now(timezone.utc)).total_seconds())


def problem(response: httpx.Response) -> ProblemError:
    """The error of an answer >= 400, from its problem document when it has one."""
    try:
        body = response.json()
    except ValueError:
        body = {}
    if not isinstance(body, dict):
        body = {}
    status = body.get("status")
    return ProblemError(
        status=status if isinstance(status, int) and not isinstance(status, bool) else response.status_code,
        title=str(body.get("title", response.reason_phrase or "error")),
        detail=str(body.get("detail", response.text[:500])),
        body=body,
    )


def json_body(response: httpx.Response) -> object:
    """A successful answer's JSON, or an :class:`InvalidResponseError`."""
    try:
        return response.json()
    except (ValueError, json.JSONDecodeError) as e:
        where = f"{response.request.method} {response.request.url.path}"
        raise InvalidResponseError(where, f"the answer is not JSON ({e})") from e
