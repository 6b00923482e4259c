"""Every operation of the API, once, for both clients.

Each function builds the request of one client method and says how to read
its answer, without sending anything: it returns a :class:`Call` (one
request), :class:`Pages` (a list followed through its cursors) or
:class:`Lines` (a streamed body read line by line). ``Client`` and
``AsyncClient`` turn each function into a method of the same name,
signature and documentation (``select = _call(_api.select)``), one
blocking, one awaitable.
"""

from __future__ import annotations

import functools
import inspect
import json as _json
import re
import uuid
from dataclasses import dataclass, field
from datetime import datetime, timezone
from typing import Any, Callable, Dict, Generic, Iterable, List, Mapping, Optional, Type, TypeVar, Union
from urllib.parse import quote

import httpx

from ._parse import Page, Result, array
from .errors import InvalidResponseError
from ._transport import IDEMPOTENCY_KEY, Call, json_body
from .types import (
    ActionSettings,
    ActionSuitability,
    BucketWidth,
    ClassInfo,
    ClassRef,
    Cluster,
    ExportFormat,
    Generalisation,
    Health,
    Histogram,
    IriMapping,
    ListOrder,
    Model,
    OntologyVersion,
    Outcome,
    OutcomeRecord,
    Policy,
    PosteriorForm,
    Promotion,
    Readiness,
    RegisteredModel,
    RobotStats,
    Selection,
    SelectionSummary,
    SessionInfo,
    SimilarityResult,
    Specification,
    Suitability,
    Taxonomy,
    UploadPreview,
)

T = TypeVar("T")
R = TypeVar("R", bound=Result)

#: A query parameter's value before it is written into the URL.
Param = Union[str, int, float, bool, datetime, None]


@dataclass(frozen=True)
class Pages(Generic[T]):
    """A list endpoint: its first page's call, and the call of any later page."""

    path: str
    item: Type[Result]
    read_page: Callable[[httpx.Response], Page[T]]
    params: Dict[str, str] = field(default_factory=dict)
    #: Where the first page starts: a ``next_cursor`` from an earlier page.
    cursor: Optional[str] = None

    def call(self, cursor: Optional[str]) -> Call[Page[T]]:
        params = dict(self.params)
        if cursor:
            params["cursor"] = cursor
        return Call("GET", self.path, self.read_page, "Page_" + self.item.openapi_schema, params=params)


@dataclass(frozen=True)
class Lines(Generic[T]):
    """A streamed answer read one line at a time, without holding it whole."""

    call: Call[None]
    read_line: Callable[[str], T]


# -- building blocks ------------------------------------------------------------


def _query(**params: Param) -> Dict[str, str]:
    out: Dict[str, str] = {}
    for name, value in params.items():
        if value is None:
            continue
        if isinstance(value, bool):
            out[name] = "true" if value else "false"
        elif isinstance(value, datetime):
            when = value if value.tzinfo else value.replace(tzinfo=timezone.utc)
            out[name] = when.astimezone(timezone.utc).isoformat().replace("+00:00", "Z")
        else:
            out[name] = str(value)
    return out


def _segment(value: Union[str, int]) -> str:
    """One path segment: a class IRI is percent-encoded whole, once."""
    return quote(str(value), safe="")


def _reader(cls: Type[R]) -> Callable[[httpx.Response], R]:
    def read(response: httpx.Response) -> R:
        return cls.from_json(json_body(response))

    return read


def _one(method: str, path: str, cls: Type[R], *, params: Optional[Dict[str, str]] = None,
         body: Any = None, headers: Optional[Dict[str, str]] = None) -> Call[R]:
    return Call(method, path, _reader(cls), cls.openapi_schema, params=params or {}, json=body,
                headers=headers or {})


def _single_page(path: str, cls: Type[R], params: Optional[Dict[str, str]] = None) -> Call[List[R]]:
    """A list the service answers in one page (``next_cursor`` always null)."""
    read_page = Page.reader(cls.from_json, cls.__name__)

    def read(response: httpx.Response) -> List[R]:
        where = f"Page[{cls.__name__}]"
        page = read_page(json_body(response), where)
        if page.next_cursor:
            # Never a silently short list.
            raise InvalidResponseError(f"{where}.next_cursor", "a list the service answers in one page has more")
        return page.items

    return Call("GET", path, read, "Page_" + cls.openapi_schema, params=params or {})


def _array(path: str, cls: Type[R], params: Dict[str, str]) -> Call[List[R]]:
    read_items = array(cls.from_json)

    def read(response: httpx.Response) -> List[R]:
        return read_items(json_body(response), f"[{cls.__name__}]")

    return Call("GET", path, read, f"[{cls.openapi_schema}]", params=params)


def _pages(path: str, cls: Type[R], params: Dict[str, str], cursor: Optional[str] = None) -> Pages[R]:
    read_page = Page.reader(cls.from_json, cls.__name__)

    def read(response: httpx.Response) -> Page[R]:
        return read_page(json_body(response), f"Page[{cls.__name__}]")

    return Pages(path, cls, read, params, cursor)


def _text(path: str, params: Dict[str, str]) -> Call[str]:
    return Call("GET", path, lambda r: r.text, "text", params=params)


def _keyed(key: Optional[str]) -> Dict[str, str]:
    """The ``Idempotency-Key`` of a write the client may retry: the caller's,
    or a fresh one for this call (kept across its retries)."""
    return {IDEMPOTENCY_KEY: key or str(uuid.uuid4())}


def _body(**fields: Any) -> Dict[str, Any]:
    return {k: v for k, v in fields.items() if v is not None}


# -- the robot loop -----------------------------------------------------------------


def select(
    action: str,
    object_class: str,
    mode: Optional[str] = None,
    robot_id: Optional[str] = None,
    seed: Optional[int] = None,
    exclude: Optional[Iterable[str]] = None,
    idempotency_key: Optional[str] = None,
) -> Call[Selection]:
    """Asks which execution model to use for ``action`` on ``object_class``
    (an IRI, local name or label).

    A fresh ``Idempotency-Key`` is sent unless one is given, the same on
    each retry of this call, so a selection whose answer was lost is
    answered again instead of being made twice (P_t's t moves once).
    """
    body = _body(action=action, object_class=object_class, mode=mode, robot_id=robot_id, seed=seed)
    if exclude:
        body["exclude"] = list(exclude)
    return _one("POST", "/v1/selections", Selection, body=body, headers=_keyed(idempotency_key))


def get_selection(selection_id: int) -> Call[Selection]:
    """One selection, exactly as it was answered."""
    return _one("GET", f"/v1/selections/{int(selection_id)}", Selection)


def report(
    selection: Union[Selection, int],
    success: bool,
    details: Any = None,
    robot_id: Optional[str] = None,
    idempotency_key: Optional[str] = None,
) -> Call[Outcome]:
    """Reports the outcome of executing a selection's model.

    A fresh ``Idempotency-Key`` is sent unless one is given, the same on
    each retry of this call, so a report is counted once.
    """
    selection_id = selection.selection_id if isinstance(selection, Selection) else int(selection)
    body = _body(selection_id=selection_id, success=bool(success), details=details, robot_id=robot_id)
    return _one("POST", "/v1/outcomes", Outcome, body=body, headers=_keyed(idempotency_key))


def report_direct(
    action: str,
    object_class: str,
    model_class: str,
    success: bool,
    mode: Optional[str] = None,
    robot_id: Optional[str] = None,
    details: Any = None,
    idempotency_key: Optional[str] = None,
) -> Call[Outcome]:
    """Reports an outcome of ``model_class``'s model used on ``object_class``
    without a selection (keyed and retried like :meth:`report`)."""
    body = _body(action=action, object_class=object_class, model_class=model_class,
                 success=bool(success), mode=mode, robot_id=robot_id, details=details)
    return _one("POST", "/v1/outcomes", Outcome, body=body, headers=_keyed(idempotency_key))


def selections(
    *,
    pending: Optional[bool] = None,
    action: Optional[str] = None,
    mode: Optional[str] = None,
    object_class: Optional[str] = None,
    robot_id: Optional[str] = None,
    limit: Optional[int] = None,
    cursor: Optional[str] = None,
    order: Optional[ListOrder] = None,
) -> Pages[SelectionSummary]:
    """Answered selections, oldest first (``order="desc"``: newest first),
    following the pages; ``pending=True``: only those with a model and no
    outcome yet. ``limit`` is the page size; ``cursor`` starts from a page's
    ``next_cursor``."""
    params = _query(pending=pending, action=action, mode=mode, object_class=object_class,
                    robot_id=robot_id, limit=limit, order=order)
    return _pages("/v1/selections", SelectionSummary, params, cursor)


def pending_selections(robot_id: Optional[str] = None) -> Pages[SelectionSummary]:
    """Selections with a model and no outcome yet (``selections(pending=True)``)."""
    return _pages("/v1/selections", SelectionSummary, _query(pending=True, robot_id=robot_id))


def outcomes(
    *,
    action: Optional[str] = None,
    mode: Optional[str] = None,
    object_class: Optional[str] = None,
    model_class: Optional[str] = None,
    robot_id: Optional[str] = None,
    since: Union[datetime, str, None] = None,
    limit: Optional[int] = None,
    cursor: Optional[str] = None,
    order: Optional[ListOrder] = None,
) -> Pages[OutcomeRecord]:
    """The outcome history, oldest first (``order="desc"``: newest first),
    following the pages; ``since`` (a datetime, naive means UTC, or RFC 3339
    text) keeps outcomes reported at or after it."""
    params = _query(action=action, mode=mode, object_class=object_class, model_class=model_class,
                    robot_id=robot_id, since=since, limit=limit, order=order)
    return _pages("/v1/outcomes", OutcomeRecord, params, cursor)


def histogram(
    *,
    bucket: Optional[BucketWidth] = None,
    action: Optional[str] = None,
    mode: Optional[str] = None,
    limit: Optional[int] = None,
) -> Call[Histogram]:
    """Outcome counts per time bucket (``minute``, ``hour`` or ``day``, UTC),
    oldest first, for success-rate plots."""
    params = _query(bucket=bucket, action=action, mode=mode, limit=limit)
    return _one("GET", "/v1/outcomes/histogram", Histogram, params=params)


def export_history(
    format: ExportFormat = "csv",
    action: Optional[str] = None,
    mode: Optional[str] = None,
) -> Call[str]:
    """The outcome history with its selection context, oldest first, as CSV
    or JSON lines text (``/v1/export``). For a large history iterate
    :meth:`history` instead, which does not hold it whole."""
    return _text("/v1/export", _query(format=format, action=action, mode=mode))


def history(*, action: Optional[str] = None, mode: Optional[str] = None) -> Lines[Dict[str, Any]]:
    """The outcome history with its selection context, oldest first, one
    dict per outcome, streamed from ``/v1/export?format=jsonl``."""

    def read_line(line: str) -> Dict[str, Any]:
        try:
            row = _json.loads(line)
        except ValueError as e:
            raise InvalidResponseError("GET /v1/export", f"a line is not JSON ({e}): {line[:200]!r}") from e
        if not isinstance(row, dict):
            raise InvalidResponseError("GET /v1/export", f"a line is not a JSON object: {line[:200]!r}")
        return row

    params = _query(format="jsonl", action=action, mode=mode)
    return Lines(Call("GET", "/v1/export", lambda r: None, "text", params=params, stream=True), read_line)


def export_posteriors(
    format: ExportFormat = "csv",
    action: Optional[str] = None,
    mode: Optional[str] = None,
) -> Call[str]:
    """The learned pair posteriors as CSV or JSON lines text (``/v1/export/posteriors``)."""
    return _text("/v1/export/posteriors", _query(format=format, action=action, mode=mode))


# -- ontologies and classes ---------------------------------------------------------


def _upload(
    document: Union[bytes, str],
    content_type: str,
    iri_map: Optional[Mapping[str, str]],
    equivalent_classes: bool,
    dry_run: bool,
    allow_orphans: bool = False,
) -> Dict[str, Any]:
    """The keyword arguments of the upload's :class:`Call`."""
    params = _query(dry_run=True if dry_run else None, orphan="allow" if allow_orphans else None)
    if iri_map is None:
        # A raw body; the equivalence switch is a query parameter.
        if equivalent_classes:
            params["equivalent_classes"] = "true"
        content = document.encode("utf-8") if isinstance(document, str) else document
        return {"params": params, "content": content, "headers": {"Content-Type": content_type}}
    text = document.decode("utf-8") if isinstance(document, bytes) else document
    essence = content_type.split(";")[0].strip().lower()
    body = {
        "format": "turtle" if essence in ("text/turtle", "application/x-turtle") else "rdfxml",
        "document": text,
        "iri_map": dict(iri_map),
        "equivalent_classes": bool(equivalent_classes),
    }
    return {"params": params, "json": body}


def upload_ontology(
    document: Union[bytes, str],
    content_type: str = "application/rdf+xml",
    iri_map: Optional[Mapping[str, str]] = None,
    equivalent_classes: bool = False,
    allow_orphans: bool = False,
) -> Call[OntologyVersion]:
    """Stores a new ontology version (RDF/XML or Turtle) and makes it active.

    ``iri_map`` (old class IRI -> new class IRI) and ``equivalent_classes``
    (use the document's ``owl:equivalentClass`` axioms) carry models, pair
    counts and P_t from IRIs the new version lacks to their new IRIs; the
    answer's ``iri_map_applied`` says what was carried. An upload that would
    orphan active models or experience (classes it lacks, after the mapping)
    is a 409 :class:`ProblemError` whose ``body["orphans"]`` says what,
    unless ``allow_orphans`` confirms it.
    """
    request = _upload(document, content_type, iri_map, equivalent_classes, dry_run=False,
                      allow_orphans=allow_orphans)
    return Call("POST", "/v1/ontologies", _reader(OntologyVersion), OntologyVersion.openapi_schema, **request)


def preview_ontology(
    document: Union[bytes, str],
    content_type: str = "application/rdf+xml",
    iri_map: Optional[Mapping[str, str]] = None,
    equivalent_classes: bool = False,
) -> Call[UploadPreview]:
    """What :meth:`upload_ontology` would change, storing nothing (the dry
    run); ``needs_confirmation`` and ``orphans`` say what it would orphan."""
    request = _upload(document, content_type, iri_map, equivalent_classes, dry_run=True)
    return Call("POST", "/v1/ontologies", _reader(UploadPreview), UploadPreview.openapi_schema, **request)


def activate_ontology(ontology_id: int, allow_orphans: bool = False) -> Call[OntologyVersion]:
    """Makes an earlier stored version the active one again; like an upload,
    one that would orphan models or experience needs ``allow_orphans``."""
    return _one("POST", f"/v1/ontologies/{int(ontology_id)}/activate", OntologyVersion,
                params=_query(orphan="allow" if allow_orphans else None))


def ontologies() -> Call[List[OntologyVersion]]:
    """Every stored ontology version, newest first."""
    return _single_page("/v1/ontologies", OntologyVersion)


def active_ontology() -> Call[OntologyVersion]:
    """The active ontology version."""
    return _one("GET", "/v1/ontologies/active", OntologyVersion)


def ontology_iri_map(ontology_id: int, limit: Optional[int] = None, *,
                     cursor: Optional[str] = None) -> Pages[IriMapping]:
    """The IRI mapping applied when version ``ontology_id`` was uploaded, following the pages."""
    return _pages(f"/v1/ontologies/{int(ontology_id)}/iri-map", IriMapping, _query(limit=limit), cursor)


def get_class(class_ref: str) -> Call[ClassInfo]:
    """A class by IRI, local name or label (case-insensitive when unambiguous)."""
    return _one("GET", "/v1/classes/" + _segment(class_ref), ClassInfo)


def classes(search: Optional[str] = None, limit: Optional[int] = None, *,
            cursor: Optional[str] = None) -> Pages[ClassRef]:
    """Classes of the active ontology matching ``search``, by IRI, following the pages."""
    return _pages("/v1/classes", ClassRef, _query(search=search, limit=limit), cursor)


def similarity(a: str, b: str) -> Call[SimilarityResult]:
    """The Wu-Palmer similarity of two classes, with the depths it is computed from."""
    return _one("GET", "/v1/similarity", SimilarityResult, params=_query(a=a, b=b))


def cluster(object_class: str, action: str, mode: Optional[str] = None) -> Call[Cluster]:
    """The object cluster C_o: related classes with an active model for the action and mode."""
    return _one("GET", "/v1/clusters/" + _segment(object_class), Cluster,
                params=_query(action=action, mode=mode))


def taxonomy(
    *,
    root: Optional[str] = None,
    depth: Optional[int] = None,
    action: Optional[str] = None,
    mode: Optional[str] = None,
) -> Call[Taxonomy]:
    """The class hierarchy from ``root`` (owl:Thing by default) down to
    ``depth`` levels, breadth first; with ``action``, each class's standing."""
    return _one("GET", "/v1/taxonomy", Taxonomy, params=_query(root=root, depth=depth, action=action, mode=mode))


# -- actions and models -------------------------------------------------------------


def set_action(
    action: str,
    *,
    alpha0: Optional[float] = None,
    beta0: Optional[float] = None,
    tau: Optional[float] = None,
    samples: Optional[int] = None,
    posterior: Optional[PosteriorForm] = None,
    policy: Optional[Policy] = None,
    similarity_weight: Optional[float] = None,
) -> Call[ActionSettings]:
    """Stores an action's hyperparameters and selection policy. A setting
    not given takes its default (the paper's alpha0 = beta0 = 3, tau = 0.6,
    samples = 100, ``paper`` posterior and policy): this replaces the
    action's settings, it does not patch them."""
    body = _body(alpha0=alpha0, beta0=beta0, tau=tau, samples=samples, posterior=posterior,
                 policy=policy, similarity_weight=similarity_weight)
    return _one("PUT", "/v1/actions/" + _segment(action), ActionSettings, body=body)


def actions() -> Call[List[ActionSettings]]:
    """Every action in use (stored hyperparameters or a registered model), by name."""
    return _single_page("/v1/actions", ActionSettings)


def get_action(action: str) -> Call[ActionSettings]:
    """An action's hyperparameters: the stored ones, or the defaults (``stored`` False)."""
    return _one("GET", "/v1/actions/" + _segment(action), ActionSettings)


def register_model(
    action: str,
    object_class: str,
    name: str,
    parameters: Any = None,
    uri: Optional[str] = None,
    mode: Optional[str] = None,
    training: Optional[Mapping[str, int]] = None,
    replace: bool = False,
    carry_evidence: bool = False,
) -> Call[RegisteredModel]:
    """Registers an execution model for (action, mode, object class).

    A class has one active model per action and mode: registering another
    is a 409 unless ``replace=True``, which retires the current one (its id
    is the answer's ``retired_model_id``). The replacement is a new policy
    and starts from the prior (``lineage`` is its own id) unless
    ``carry_evidence=True`` (only with ``replace``) keeps the retired
    model's record. Registering the first model of a mode is what makes the
    mode known. ``training`` (``executions``, ``successes``) is stored and
    shown for information; no posterior uses it.
    """
    body = _body(action=action, object_class=object_class, name=name, parameters=parameters, uri=uri,
                 mode=mode, training=dict(training) if training is not None else None)
    if replace:
        body["replace"] = True
    if carry_evidence:
        body["carry_evidence"] = True
    return _one("POST", "/v1/models", RegisteredModel, body=body)


def models(
    action: Optional[str] = None,
    mode: Optional[str] = None,
    object_class: Optional[str] = None,
    *,
    include_retired: Optional[bool] = None,
    limit: Optional[int] = None,
    cursor: Optional[str] = None,
    order: Optional[ListOrder] = None,
) -> Pages[Model]:
    """Models, oldest first (``order="desc"``: newest first), active ones
    only unless ``include_retired``, following the pages."""
    params = _query(action=action, mode=mode, object_class=object_class, include_retired=include_retired,
                    limit=limit, order=order)
    return _pages("/v1/models", Model, params, cursor)


def get_model(model_id: int) -> Call[Model]:
    """One model, active or retired."""
    return _one("GET", f"/v1/models/{int(model_id)}", Model)


def retire_model(model_id: int) -> Call[Model]:
    """Retires a model: it is never selected again; it and its outcomes are kept."""
    return _one("DELETE", f"/v1/models/{int(model_id)}", Model)


def promote_model(model_id: int) -> Call[Promotion]:
    """Registers the model for its class's parents when the generalisation heuristic holds."""
    return _one("POST", f"/v1/models/{int(model_id)}/promote", Promotion)


# -- standing and heuristics ----------------------------------------------------------


def suitability(
    action: str,
    object_class: Optional[str] = None,
    mode: Optional[str] = None,
    include_untried: Optional[bool] = None,
) -> Call[Suitability]:
    """How suitable each candidate model is for each object class (or one),
    for one action and mode, changing nothing."""
    params = _query(action=action, object_class=object_class, mode=mode, include_untried=include_untried)
    return _one("GET", "/v1/suitability", Suitability, params=params)


def suitability_of_every_action(
    mode: Optional[str] = None,
    object_class: Optional[str] = None,
    include_untried: bool = False,
) -> Call[List[Suitability]]:
    """``suitability`` for every (action, mode) with active models."""
    params = _query(mode=mode, object_class=object_class, include_untried=True if include_untried else None)
    return _single_page("/v1/suitability", Suitability, params)


def suitability_per_action(object_class: str) -> Call[List[ActionSuitability]]:
    """One object class's standing for every action and mode with active models."""
    return _array("/v1/suitability/actions", ActionSuitability, _query(object_class=object_class))


def generalisation(action: str, model_class: str, mode: Optional[str] = None,
                   model_id: Optional[int] = None) -> Call[Generalisation]:
    """The paper's generalisation heuristic: may ``model_class``'s model move to its parents?
    ``model_id`` judges that model (active or retired) on its own record."""
    params = _query(action=action, model_class=model_class, mode=mode, model_id=model_id)
    return _one("GET", "/v1/heuristics/generalisation", Generalisation, params=params)


def specification(action: str, object_class: str, mode: Optional[str] = None) -> Call[Specification]:
    """The paper's specification heuristic: does ``object_class`` need a model of its own?"""
    params = _query(action=action, object_class=object_class, mode=mode)
    return _one("GET", "/v1/heuristics/specification", Specification, params=params)


def robots(*, limit: int = 1000) -> Pages[RobotStats]:
    """Every robot that asked for a selection or reported an outcome, by id."""
    return _pages("/v1/robots", RobotStats, _query(limit=limit))


# -- the service ------------------------------------------------------------------------


def session() -> Call[SessionInfo]:
    """The role of the client's token (``admin`` when the service has no tokens)."""
    return _one("GET", "/v1/session", SessionInfo)


def health() -> Call[Health]:
    """Liveness: the process answers."""
    return _one("GET", "/healthz", Health)


def ready() -> Call[Readiness]:
    """Readiness: the database answers and an ontology is loaded (a 503
    :class:`ProblemError` otherwise, after the retries)."""
    return _one("GET", "/readyz", Readiness)


def metrics() -> Call[str]:
    """The Prometheus metrics, as text."""
    return _text("/metrics", {})


# -- methods of the clients ---------------------------------------------------------------

F = TypeVar("F", bound=Callable[..., Any])


def method_of(method: F, operation: Callable[..., Any], returns: str) -> F:
    """Gives a client's ``method`` the name, documentation and signature of
    ``operation`` (with ``self``), its result written as ``returns`` with
    ``{}`` for the operation's type argument (``Paginator[{}]``)."""
    functools.update_wrapper(method, operation)
    signature = inspect.signature(operation)
    declared = str(signature.return_annotation)
    inner = re.fullmatch(r"\w+\[(.*)\]", declared)
    this = inspect.Parameter("self", inspect.Parameter.POSITIONAL_ONLY)
    method.__signature__ = signature.replace(  # type: ignore[attr-defined]
        parameters=[this, *signature.parameters.values()],
        return_annotation=returns.format(inner.group(1) if inner else declared),
    )
    return method
