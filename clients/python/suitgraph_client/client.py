"""The HTTP client."""

import email.utils
import random
import time
import uuid
from datetime import datetime, timezone
from typing import Any, Dict, Iterable, Iterator, List, Optional, Union
from urllib.parse import quote

import requests

from .errors import ProblemError, TransportError
from .types import (
    ActionSettings,
    ClassInfo,
    ClassRef,
    Cluster,
    Generalisation,
    IriMapping,
    Model,
    OntologyVersion,
    Outcome,
    OutcomeRecord,
    Promotion,
    RobotStats,
    Selection,
    SelectionSummary,
    SimilarityResult,
    Specification,
    Suitability,
    UploadPreview,
)

RETRY_STATUSES = frozenset({429, 502, 503, 504})

# Methods whose repetition changes nothing on the server.
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


class Client:
    """A suitgraph client for a robot controller or a dashboard.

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
    lost after it was stored. Problem answers raise :class:`ProblemError`.
    """

    def __init__(
        self,
        base_url: str,
        token: Optional[str] = None,
        timeout: float = 5.0,
        retries: int = 3,
        backoff: float = 0.2,
        max_backoff: float = 5.0,
        session: Optional[requests.Session] = None,
        max_retry_after: float = 30.0,
    ):
        self.base_url = base_url.rstrip("/")
        self.timeout = timeout
        self.retries = max(0, int(retries))
        self.backoff = backoff
        self.max_backoff = max_backoff
        self.max_retry_after = max(0.0, float(max_retry_after))
        self._session = session or requests.Session()
        if token:
            self._session.headers["Authorization"] = f"Bearer {token}"

    def close(self) -> None:
        self._session.close()

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- transport -------------------------------------------------------

    def _request(
        self,
        method: str,
        path: str,
        *,
        params: Optional[Dict[str, Any]] = None,
        json: Any = None,
        data: Optional[bytes] = None,
        headers: Optional[Dict[str, str]] = None,
        stream: bool = False,
    ) -> requests.Response:
        url = self.base_url + path
        if params:
            params = {k: v for k, v in params.items() if v is not None}
        # A write is retried only with a key: the server then answers a
        # repeat with the first answer instead of storing it again.
        keyed = any(k.lower() == "idempotency-key" for k in (headers or {}))
        retryable = method.upper() in SAFE_METHODS or keyed
        attempt = 0
        while True:
            retry_after = None
            try:
                response = self._session.request(
                    method,
                    url,
                    params=params,
                    json=json,
                    data=data,
                    headers=headers,
                    timeout=self.timeout,
                    stream=stream,
                )
            except (requests.ConnectionError, requests.Timeout) as e:
                if not retryable:
                    raise TransportError(
                        f"{method} {url} failed: {e} (a write without an Idempotency-Key is not "
                        "retried: it may have been stored)"
                    ) from e
                if attempt >= self.retries:
                    raise TransportError(f"{method} {url} failed after {attempt + 1} attempt(s): {e}") from e
            else:
                if response.status_code < 400:
                    return response
                if not retryable:
                    raise _problem(response)
                if response.status_code not in RETRY_STATUSES and response.status_code < 500:
                    raise _problem(response)
                if attempt >= self.retries:
                    raise _problem(response)
                retry_after = _retry_after(response)
            self._sleep(attempt, retry_after)
            attempt += 1

    def _sleep(self, attempt: int, retry_after: Optional[float] = None) -> None:
        delay = min(self.max_backoff, self.backoff * (2 ** attempt))
        delay *= 0.5 + random.random() / 2
        if retry_after is not None:
            # The server said when; a bound keeps a wrong header from
            # stalling the robot.
            delay = max(delay, min(retry_after, self.max_retry_after))
        time.sleep(delay)

    def _get(self, path: str, **params: Any) -> Any:
        return self._request("GET", path, params=params).json()

    # -- the robot loop ----------------------------------------------------

    def select(
        self,
        action: str,
        object_class: str,
        mode: Optional[str] = None,
        robot_id: Optional[str] = None,
        seed: Optional[int] = None,
        exclude: Optional[Iterable[str]] = None,
        idempotency_key: Optional[str] = None,
    ) -> Selection:
        """Asks which execution model to use for ``action`` on ``object_class``.

        A fresh ``Idempotency-Key`` is generated unless one is given, and it
        is reused across this call's retries, so a selection whose answer was
        lost is answered again instead of being made twice (P_t's t moves
        once).
        """
        body: Dict[str, Any] = {"action": action, "object_class": object_class}
        if mode is not None:
            body["mode"] = mode
        if robot_id is not None:
            body["robot_id"] = robot_id
        if seed is not None:
            body["seed"] = seed
        if exclude:
            body["exclude"] = list(exclude)
        key = idempotency_key or str(uuid.uuid4())
        response = self._request("POST", "/v1/selections", json=body, headers={"Idempotency-Key": key})
        return Selection.from_json(response.json())

    def report(
        self,
        selection: Union[Selection, int],
        success: bool,
        details: Any = None,
        robot_id: Optional[str] = None,
        idempotency_key: Optional[str] = None,
    ) -> Outcome:
        """Reports the outcome of executing a selection's model.

        A fresh ``Idempotency-Key`` is generated unless one is given, and it
        is reused across this call's retries, so a report is counted once.
        """
        selection_id = selection.selection_id if isinstance(selection, Selection) else int(selection)
        body: Dict[str, Any] = {"selection_id": selection_id, "success": bool(success)}
        if details is not None:
            body["details"] = details
        if robot_id is not None:
            body["robot_id"] = robot_id
        key = idempotency_key or str(uuid.uuid4())
        response = self._request("POST", "/v1/outcomes", json=body, headers={"Idempotency-Key": key})
        return Outcome.from_json(response.json())

    def report_direct(
        self,
        action: str,
        object_class: str,
        model_class: str,
        success: bool,
        mode: Optional[str] = None,
        robot_id: Optional[str] = None,
        details: Any = None,
        idempotency_key: Optional[str] = None,
    ) -> Outcome:
        """Reports an outcome of ``model_class``'s model used on ``object_class`` without a selection."""
        body: Dict[str, Any] = {
            "action": action,
            "object_class": object_class,
            "model_class": model_class,
            "success": bool(success),
        }
        for k, v in (("mode", mode), ("robot_id", robot_id), ("details", details)):
            if v is not None:
                body[k] = v
        key = idempotency_key or str(uuid.uuid4())
        response = self._request("POST", "/v1/outcomes", json=body, headers={"Idempotency-Key": key})
        return Outcome.from_json(response.json())

    # -- ontology and classes ---------------------------------------------

    def upload_ontology(
        self,
        document: Union[bytes, str],
        content_type: str = "application/rdf+xml",
        iri_map: Optional[Dict[str, str]] = None,
        equivalent_classes: bool = False,
    ) -> OntologyVersion:
        """Stores a new ontology version (RDF/XML or Turtle) and makes it active.

        ``iri_map`` (old class IRI -> new class IRI) and ``equivalent_classes``
        (use the document's ``owl:equivalentClass`` axioms) carry models, pair
        counts and P_t from IRIs the new version lacks to their new IRIs; the
        answer's ``iri_map_applied`` says what was carried.
        """
        return OntologyVersion.from_json(
            self._upload(document, content_type, iri_map, equivalent_classes, dry_run=False)
        )

    def preview_ontology(
        self,
        document: Union[bytes, str],
        content_type: str = "application/rdf+xml",
        iri_map: Optional[Dict[str, str]] = None,
        equivalent_classes: bool = False,
    ) -> UploadPreview:
        """What :meth:`upload_ontology` would change, storing nothing (``dry_run``)."""
        return UploadPreview.from_json(
            self._upload(document, content_type, iri_map, equivalent_classes, dry_run=True)
        )

    def _upload(
        self,
        document: Union[bytes, str],
        content_type: str,
        iri_map: Optional[Dict[str, str]],
        equivalent_classes: bool,
        dry_run: bool,
    ) -> Any:
        params: Dict[str, Any] = {"dry_run": "true" if dry_run else None}
        if iri_map is None:
            # A raw body, as before; the equivalence switch is a query parameter.
            if equivalent_classes:
                params["equivalent_classes"] = "true"
            data = document.encode("utf-8") if isinstance(document, str) else document
            response = self._request(
                "POST", "/v1/ontologies", params=params, data=data, headers={"Content-Type": content_type}
            )
            return response.json()
        text = document.decode("utf-8") if isinstance(document, bytes) else document
        essence = content_type.split(";")[0].strip().lower()
        body = {
            "format": "turtle" if essence in ("text/turtle", "application/x-turtle") else "rdfxml",
            "document": text,
            "iri_map": dict(iri_map),
            "equivalent_classes": bool(equivalent_classes),
        }
        return self._request("POST", "/v1/ontologies", params=params, json=body).json()

    def ontology_iri_map(self, ontology_id: int, limit: Optional[int] = None) -> Iterator[IriMapping]:
        """The IRI mapping applied when version ``ontology_id`` was uploaded, following the pages."""
        path = f"/v1/ontologies/{int(ontology_id)}/iri-map"
        return (IriMapping.from_json(m) for m in self._paged(path, limit=limit))

    def active_ontology(self) -> OntologyVersion:
        return OntologyVersion.from_json(self._get("/v1/ontologies/active"))

    def ontologies(self) -> List[OntologyVersion]:
        return [OntologyVersion.from_json(v) for v in _items(self._get("/v1/ontologies"))]

    def get_class(self, class_ref: str) -> ClassInfo:
        """A class by IRI, local name or label (case-insensitive when unambiguous)."""
        return ClassInfo.from_json(self._get("/v1/classes/" + quote(class_ref, safe="")))

    def classes(self, search: Optional[str] = None, limit: Optional[int] = None) -> Iterator[ClassRef]:
        """Every class matching ``search``, following the pages."""
        return (ClassRef.from_json(c) for c in self._paged("/v1/classes", search=search, limit=limit))

    def similarity(self, a: str, b: str) -> SimilarityResult:
        return SimilarityResult.from_json(self._get("/v1/similarity", a=a, b=b))

    def cluster(self, object_class: str, action: str, mode: Optional[str] = None) -> Cluster:
        return Cluster.from_json(
            self._get("/v1/clusters/" + quote(object_class, safe=""), action=action, mode=mode)
        )

    # -- actions and models -------------------------------------------------

    def set_action(self, action: str, **hyperparameters: Any) -> ActionSettings:
        """Sets an action's alpha0, beta0, tau, samples and posterior form."""
        return ActionSettings.from_json(
            self._request("PUT", "/v1/actions/" + quote(action, safe=""), json=hyperparameters).json()
        )

    def actions(self) -> List[ActionSettings]:
        """Every action in use: stored hyperparameters or a registered model."""
        return [ActionSettings.from_json(a) for a in _items(self._get("/v1/actions"))]

    def get_action(self, action: str) -> ActionSettings:
        return ActionSettings.from_json(self._get("/v1/actions/" + quote(action, safe="")))

    def register_model(
        self,
        action: str,
        object_class: str,
        name: str,
        parameters: Any = None,
        uri: Optional[str] = None,
        mode: Optional[str] = None,
        training: Optional[Dict[str, int]] = None,
        replace: bool = False,
    ) -> Model:
        """Registers an execution model. ``training`` (executions, successes)
        is stored and shown for information; no posterior uses it."""
        body: Dict[str, Any] = {"action": action, "object_class": object_class, "name": name}
        for k, v in (("parameters", parameters), ("uri", uri), ("mode", mode), ("training", training)):
            if v is not None:
                body[k] = v
        if replace:
            body["replace"] = True
        return Model.from_json(self._request("POST", "/v1/models", json=body).json())

    def models(self, action: Optional[str] = None, mode: Optional[str] = None,
               object_class: Optional[str] = None) -> Iterator[Model]:
        return (
            Model.from_json(m)
            for m in self._paged("/v1/models", action=action, mode=mode, object_class=object_class)
        )

    def get_model(self, model_id: int) -> Model:
        return Model.from_json(self._get(f"/v1/models/{int(model_id)}"))

    def retire_model(self, model_id: int) -> Model:
        return Model.from_json(self._request("DELETE", f"/v1/models/{int(model_id)}").json())

    def promote_model(self, model_id: int) -> Promotion:
        """Registers the model for its class's parent when the generalisation heuristic holds."""
        return Promotion.from_json(self._request("POST", f"/v1/models/{int(model_id)}/promote").json())

    # -- dashboards and heuristics -------------------------------------------

    def suitability(self, action: str, object_class: Optional[str] = None,
                    mode: Optional[str] = None) -> Suitability:
        return Suitability.from_json(
            self._get("/v1/suitability", action=action, object_class=object_class, mode=mode)
        )

    def suitability_of_every_action(self, mode: Optional[str] = None,
                                    object_class: Optional[str] = None,
                                    include_untried: bool = False) -> List[Suitability]:
        """``/v1/suitability`` without an action: one entry per (action, mode) with models."""
        body = self._get("/v1/suitability", mode=mode, object_class=object_class,
                         include_untried="true" if include_untried else None)
        return [Suitability.from_json(s) for s in _items(body)]

    def export_posteriors(self, format: str = "csv", action: Optional[str] = None,
                          mode: Optional[str] = None) -> str:
        """The pair posteriors as CSV or JSON lines text (``/v1/export/posteriors``)."""
        params = {k: v for k, v in {"format": format, "action": action, "mode": mode}.items() if v is not None}
        return self._request("GET", "/v1/export/posteriors", params=params).text

    def generalisation(self, action: str, model_class: str, mode: Optional[str] = None) -> Generalisation:
        return Generalisation.from_json(
            self._get("/v1/heuristics/generalisation", action=action, model_class=model_class, mode=mode)
        )

    def specification(self, action: str, object_class: str, mode: Optional[str] = None) -> Specification:
        return Specification.from_json(
            self._get("/v1/heuristics/specification", action=action, object_class=object_class, mode=mode)
        )

    def pending_selections(self, robot_id: Optional[str] = None) -> Iterator[SelectionSummary]:
        return (
            SelectionSummary.from_json(s)
            for s in self._paged("/v1/selections", pending="true", robot_id=robot_id)
        )

    def outcomes(self, **filters: Any) -> Iterator[OutcomeRecord]:
        return (OutcomeRecord.from_json(o) for o in self._paged("/v1/outcomes", **filters))

    def robots(self) -> List[RobotStats]:
        """Every robot, following ``next_cursor`` through all pages."""
        return [RobotStats.from_json(r) for r in self._paged("/v1/robots", limit=1000)]

    def _paged(self, path: str, **params: Any) -> Iterator[Dict[str, Any]]:
        cursor = None
        while True:
            page = self._get(path, cursor=cursor, **params)
            yield from page["items"]
            cursor = page.get("next_cursor")
            if not cursor:
                return


def _items(body: Any) -> List[Any]:
    """A list answered bare or in the ``{items, next_cursor}`` envelope."""
    if isinstance(body, dict):
        return list(body.get("items", []))
    return list(body)


def _retry_after(response: requests.Response) -> Optional[float]:
    """The answer's ``Retry-After`` in seconds (delay or HTTP date), if any."""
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


def _problem(response: requests.Response) -> ProblemError:
    try:
        body = response.json()
    except ValueError:
        body = {}
    if not isinstance(body, dict):
        body = {}
    return ProblemError(
        status=int(body.get("status", response.status_code)),
        title=str(body.get("title", response.reason or "error")),
        detail=str(body.get("detail", response.text[:500])),
        body=body,
    )
