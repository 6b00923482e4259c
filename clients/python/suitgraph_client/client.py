"""The blocking client (httpx.Client); aio.py has the same methods, awaitable."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any, Callable, Generic, Iterator, List, Optional, TypeVar

import httpx

from . import _api
from ._api import Lines, Pages
from ._parse import Page
from ._transport import Attempts, Call, Settings, cut_off

if TYPE_CHECKING:
    from typing_extensions import Concatenate, ParamSpec

    P = ParamSpec("P")

T = TypeVar("T")


class Paginator(Generic[T]):
    """The items of a list endpoint, fetched a page at a time as they are
    iterated (each iteration starts again from the first page).
    :meth:`pages` gives the pages themselves, with their ``next_cursor``;
    pass one back as the method's ``cursor`` to go on from there later."""

    def __init__(self, client: Client, pages: Pages[T]):
        self._client = client
        self._pages = pages

    def __iter__(self) -> Iterator[T]:
        for page in self.pages():
            yield from page.items

    def pages(self) -> Iterator[Page[T]]:
        cursor = self._pages.cursor
        while True:
            page = self._client._run(self._pages.call(cursor))
            yield page
            if not page.next_cursor:
                return
            cursor = page.next_cursor

    def page(self) -> Page[T]:
        """The first page only (from the method's ``cursor``, if given)."""
        return self._client._run(self._pages.call(self._pages.cursor))


def _call(operation: Callable[P, Call[T]]) -> Callable[Concatenate[Client, P], T]:
    def method(self: Client, /, *args: P.args, **kwargs: P.kwargs) -> T:
        return self._run(operation(*args, **kwargs))

    return _api.method_of(method, operation, "{}")


def _paged(operation: Callable[P, Pages[T]]) -> Callable[Concatenate[Client, P], Paginator[T]]:
    def method(self: Client, /, *args: P.args, **kwargs: P.kwargs) -> Paginator[T]:
        return Paginator(self, operation(*args, **kwargs))

    return _api.method_of(method, operation, "Paginator[{}]")


def _collected(operation: Callable[P, Pages[T]]) -> Callable[Concatenate[Client, P], List[T]]:
    def method(self: Client, /, *args: P.args, **kwargs: P.kwargs) -> List[T]:
        return list(Paginator(self, operation(*args, **kwargs)))

    return _api.method_of(method, operation, "List[{}]")


def _lines(operation: Callable[P, Lines[T]]) -> Callable[Concatenate[Client, P], Iterator[T]]:
    def method(self: Client, /, *args: P.args, **kwargs: P.kwargs) -> Iterator[T]:
        lines = operation(*args, **kwargs)
        response = self._send(lines.call)
        try:
            for line in response.iter_lines():
                if line.strip():
                    yield lines.read_line(line)
        except httpx.TransportError as e:
            raise cut_off(self.settings, lines.call, e) from e
        finally:
            response.close()

    return _api.method_of(method, operation, "Iterator[{}]")


class Client:
    """A suitgraph client for a robot controller or an operator's script.

    ``timeout`` bounds each attempt (seconds). A read, and a write that
    carries an ``Idempotency-Key`` (every selection and report: a fresh key
    per call, the same on each of its retries), is retried up to ``retries``
    times on connection errors, timeouts and 5xx/429 answers, with
    exponential backoff and jitter, and never sooner than the answer's
    ``Retry-After`` (at most ``max_retry_after`` seconds). The server answers
    a retry of a keyed write with the first answer, so it is stored once;
    that includes 504 ``outcome-unknown`` (the write began to commit but was
    not answered in time). A write without a key (registering a model,
    setting an action, an upload...) is sent once: its answer may have been
    lost after it was stored. Problem answers raise :class:`ProblemError`,
    an answer that does not match the API :class:`InvalidResponseError`.

    ``http_client`` is an ``httpx.Client`` of your own (proxies, TLS,
    limits; it is not closed by :meth:`close`); ``transport`` an httpx
    transport for the client made here.
    """

    def __init__(
        self,
        base_url: str,
        token: Optional[str] = None,
        timeout: float = 5.0,
        retries: int = 3,
        backoff: float = 0.2,
        max_backoff: float = 5.0,
        max_retry_after: float = 30.0,
        *,
        http_client: Optional[httpx.Client] = None,
        transport: Optional[httpx.BaseTransport] = None,
    ):
        self.settings = Settings.of(base_url, token, timeout, retries, backoff, max_backoff, max_retry_after)
        self._owns_http = http_client is None
        self._http = http_client if http_client is not None else httpx.Client(transport=transport)

    @property
    def base_url(self) -> str:
        return self.settings.base_url

    def close(self) -> None:
        if self._owns_http:
            self._http.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _send(self, call: Call[Any]) -> httpx.Response:
        attempts = Attempts(self.settings, call)
        request = self.settings.request(self._http, call)
        while True:
            try:
                response = self._http.send(request, stream=call.stream)
                if call.stream and response.status_code >= 400:
                    response.read()
                    response.close()
            except httpx.TransportError as e:
                delay = attempts.failed(e)
            else:
                answered = attempts.answered(response)
                if answered is None:
                    return response
                delay = answered
            time.sleep(delay)

    def _run(self, call: Call[T]) -> T:
        return call.read(self._send(call))

    # The methods, in the order of the README; each is documented in _api.

    select = _call(_api.select)
    report = _call(_api.report)
    report_direct = _call(_api.report_direct)
    get_selection = _call(_api.get_selection)
    selections = _paged(_api.selections)
    pending_selections = _paged(_api.pending_selections)
    outcomes = _paged(_api.outcomes)
    histogram = _call(_api.histogram)
    history = _lines(_api.history)
    export_history = _call(_api.export_history)
    export_posteriors = _call(_api.export_posteriors)

    upload_ontology = _call(_api.upload_ontology)
    preview_ontology = _call(_api.preview_ontology)
    activate_ontology = _call(_api.activate_ontology)
    ontologies = _call(_api.ontologies)
    active_ontology = _call(_api.active_ontology)
    ontology_iri_map = _paged(_api.ontology_iri_map)
    get_class = _call(_api.get_class)
    classes = _paged(_api.classes)
    similarity = _call(_api.similarity)
    cluster = _call(_api.cluster)
    taxonomy = _call(_api.taxonomy)

    set_action = _call(_api.set_action)
    actions = _call(_api.actions)
    get_action = _call(_api.get_action)
    register_model = _call(_api.register_model)
    models = _paged(_api.models)
    get_model = _call(_api.get_model)
    retire_model = _call(_api.retire_model)
    promote_model = _call(_api.promote_model)

    suitability = _call(_api.suitability)
    suitability_of_every_action = _call(_api.suitability_of_every_action)
    suitability_per_action = _call(_api.suitability_per_action)
    generalisation = _call(_api.generalisation)
    specification = _call(_api.specification)
    robots = _collected(_api.robots)

    session = _call(_api.session)
    health = _call(_api.health)
    ready = _call(_api.ready)
    metrics = _call(_api.metrics)
