"""The asyncio client (httpx.AsyncClient): the methods of :class:`Client`,
with the same arguments, results and retry rules, awaitable."""

from __future__ import annotations

import asyncio
from typing import TYPE_CHECKING, Any, AsyncIterator, Callable, Coroutine, Generic, List, Optional, TypeVar

import httpx

from . import _api
from ._api import Lines, Pages
from ._parse import Page
from ._transport import Attempts, Call, Settings, cut_off

if TYPE_CHECKING:
    from typing_extensions import Concatenate, ParamSpec

    P = ParamSpec("P")

T = TypeVar("T")

# Module-level so that a test can make the waits instant.
_sleep = asyncio.sleep


class AsyncPaginator(Generic[T]):
    """The items of a list endpoint for ``async for``, fetched a page at a
    time; :meth:`pages` gives the pages with their ``next_cursor``."""

    def __init__(self, client: AsyncClient, pages: Pages[T]):
        self._client = client
        self._pages = pages

    async def __aiter__(self) -> AsyncIterator[T]:
        async for page in self.pages():
            for item in page.items:
                yield item

    async def pages(self) -> AsyncIterator[Page[T]]:
        cursor = self._pages.cursor
        while True:
            page = await self._client._run(self._pages.call(cursor))
            yield page
            if not page.next_cursor:
                return
            cursor = page.next_cursor

    async def page(self) -> Page[T]:
        """The first page only (from the method's ``cursor``, if given)."""
        return await self._client._run(self._pages.call(self._pages.cursor))

    async def collect(self) -> List[T]:
        """Every item, following the pages to the end."""
        return [item async for item in self]


def _call(operation: Callable[P, Call[T]]) -> Callable[Concatenate[AsyncClient, P], Coroutine[Any, Any, T]]:
    async def method(self: AsyncClient, /, *args: P.args, **kwargs: P.kwargs) -> T:
        return await self._run(operation(*args, **kwargs))

    return _api.method_of(method, operation, "{}")


def _paged(operation: Callable[P, Pages[T]]) -> Callable[Concatenate[AsyncClient, P], AsyncPaginator[T]]:
    def method(self: AsyncClient, /, *args: P.args, **kwargs: P.kwargs) -> AsyncPaginator[T]:
        return AsyncPaginator(self, operation(*args, **kwargs))

    return _api.method_of(method, operation, "AsyncPaginator[{}]")


def _collected(
    operation: Callable[P, Pages[T]],
) -> Callable[Concatenate[AsyncClient, P], Coroutine[Any, Any, List[T]]]:
    async def method(self: AsyncClient, /, *args: P.args, **kwargs: P.kwargs) -> List[T]:
        return await AsyncPaginator(self, operation(*args, **kwargs)).collect()

    return _api.method_of(method, operation, "List[{}]")


def _lines(operation: Callable[P, Lines[T]]) -> Callable[Concatenate[AsyncClient, P], AsyncIterator[T]]:
    async def method(self: AsyncClient, /, *args: P.args, **kwargs: P.kwargs) -> AsyncIterator[T]:
        lines = operation(*args, **kwargs)
        response = await self._send(lines.call)
        try:
            async for line in response.aiter_lines():
                if line.strip():
                    yield lines.read_line(line)
        except httpx.TransportError as e:
            raise cut_off(self.settings, lines.call, e) from e
        finally:
            await response.aclose()

    return _api.method_of(method, operation, "AsyncIterator[{}]")


class AsyncClient:
    """:class:`Client` for asyncio: the same methods, arguments, typed
    results and retry rules (an ``Idempotency-Key`` on every selection and
    report, kept across its retries; ``Retry-After`` honoured up to
    ``max_retry_after``; a write without a key never retried), awaitable.
    List methods return an :class:`AsyncPaginator` for ``async for``;
    ``history`` is an async iterator. Close it with ``await client.aclose()``
    or ``async with``.

    ``http_client`` is an ``httpx.AsyncClient`` of your own (not closed by
    :meth:`aclose`); ``transport`` an httpx async transport for the client
    made here.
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
        http_client: Optional[httpx.AsyncClient] = None,
        transport: Optional[httpx.AsyncBaseTransport] = None,
    ):
        self.settings = Settings.of(base_url, token, timeout, retries, backoff, max_backoff, max_retry_after)
        self._owns_http = http_client is None
        self._http = http_client if http_client is not None else httpx.AsyncClient(transport=transport)

    @property
    def base_url(self) -> str:
        return self.settings.base_url

    async def aclose(self) -> None:
        if self._owns_http:
            await self._http.aclose()

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: Any) -> None:
        await self.aclose()

    async def _send(self, call: Call[Any]) -> httpx.Response:
        attempts = Attempts(self.settings, call)
        request = self.settings.request(self._http, call)
        while True:
            try:
                response = await self._http.send(request, stream=call.stream)
                if call.stream and response.status_code >= 400:
                    await response.aread()
                    await response.aclose()
            except httpx.TransportError as e:
                delay = attempts.failed(e)
            else:
                answered = attempts.answered(response)
                if answered is None:
                    return response
                delay = answered
            await _sleep(delay)

    async def _run(self, call: Call[T]) -> T:
        return call.read(await self._send(call))

    # The same methods as Client's, in the same order.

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
