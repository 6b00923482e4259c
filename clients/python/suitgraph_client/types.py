"""Typed results of the service's JSON answers.

GENERATED from openapi/openapi.json by clients/python/scripts/generate_types.py:
do not edit by hand; run the script after changing the API (the test suite
fails while this file and the OpenAPI document disagree).

Every result is a frozen dataclass with keyword-only fields, read by
``from_json``: a required field that is missing, a null where the schema
allows none, a value of another JSON type or outside a closed enum raises
:class:`~suitgraph_client.errors.InvalidResponseError` naming its path; a
field the schema does not require is None when absent. Fields the service
adds later are kept in ``raw``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Dict, List, Literal, Optional, Tuple

from . import _parse as _p
from ._parse import Result


# -- enums (closed: a value outside them is an InvalidResponseError)

#: A bucket width, in UTC.
BucketWidth = Literal["minute", "hour", "day"]
BUCKET_WIDTH_VALUES: Tuple[BucketWidth, ...] = ("minute", "hour", "day")
_read_bucket_width = _p.enum(BUCKET_WIDTH_VALUES)

#: How a selection was answered (paper Algorithm 1).
Decision = Literal["own_model", "generalised", "none"]
DECISION_VALUES: Tuple[Decision, ...] = ("own_model", "generalised", "none")
_read_decision = _p.enum(DECISION_VALUES)

#: The syntax of a document sent inside a JSON upload.
DocumentFormat = Literal["rdfxml", "turtle"]
DOCUMENT_FORMAT_VALUES: Tuple[DocumentFormat, ...] = ("rdfxml", "turtle")
_read_document_format = _p.enum(DOCUMENT_FORMAT_VALUES)

#: Values of ExportFormat.
ExportFormat = Literal["csv", "jsonl"]
EXPORT_FORMAT_VALUES: Tuple[ExportFormat, ...] = ("csv", "jsonl")
_read_export_format = _p.enum(EXPORT_FORMAT_VALUES)

#: The verdict of the generalisation heuristic.
GeneralisationReason = Literal["all_siblings_meet_tau", "no_siblings", "siblings_below_tau"]
GENERALISATION_REASON_VALUES: Tuple[GeneralisationReason, ...] = (
    "all_siblings_meet_tau",
    "no_siblings",
    "siblings_below_tau",
)
_read_generalisation_reason = _p.enum(GENERALISATION_REASON_VALUES)

#: The direction of an id-ordered list.
ListOrder = Literal["asc", "desc"]
LIST_ORDER_VALUES: Tuple[ListOrder, ...] = ("asc", "desc")
_read_list_order = _p.enum(LIST_ORDER_VALUES)

#: Why the specification heuristic says o needs (or does not need) a model
#: of its own.
NewModelReason = Literal["empty_cluster", "all_unsuitable", "own_model"]
NEW_MODEL_REASON_VALUES: Tuple[NewModelReason, ...] = (
    "empty_cluster",
    "all_unsuitable",
    "own_model",
)
_read_new_model_reason = _p.enum(NEW_MODEL_REASON_VALUES)

#: What the robot should do with a selection, from the paper's rules:
#: Algorithm 1 picks the model, the specification heuristic says whether a
#: new one is needed.
NextStep = Literal["execute", "execute_and_learn", "learn"]
NEXT_STEP_VALUES: Tuple[NextStep, ...] = ("execute", "execute_and_learn", "learn")
_read_next_step = _p.enum(NEXT_STEP_VALUES)

#: Whether a catalog change may orphan models and experience.
OrphanPolicy = Literal["allow", "refuse"]
ORPHAN_POLICY_VALUES: Tuple[OrphanPolicy, ...] = ("allow", "refuse")
_read_orphan_policy = _p.enum(ORPHAN_POLICY_VALUES)

#: `paper`: Algorithm 1, the argmax of the recursive P_{t+1} (Eq. 1), which it stores; `thompson`:
#: one θ drawn from each candidate's Beta posterior, the argmax of θ · s(o, õ)^w with w =
#: `similarity_weight`; P_t is left as stored.
Policy = Literal["paper", "thompson"]
POLICY_VALUES: Tuple[Policy, ...] = ("paper", "thompson")
_read_policy = _p.enum(POLICY_VALUES)

#: `paper`: Beta(alpha0 + N+ - 1, beta0 + N- - 1), needs alpha0 > 1 and beta0 > 1; `conjugate`:
#: Beta(alpha0 + N+, beta0 + N-).
PosteriorForm = Literal["paper", "conjugate"]
POSTERIOR_FORM_VALUES: Tuple[PosteriorForm, ...] = ("paper", "conjugate")
_read_posterior_form = _p.enum(POSTERIOR_FORM_VALUES)

#: How a selection's propensity was obtained: `exact` (closed form, or the quadrature over one
#: dimension within 1e-8), `estimated:normal` (`paper` with more than one sample: each |B|-draw mean
#: by its normal approximation), `estimated:conditional-mc` or `estimated:redraws` (Monte Carlo over
#: re-drawn selections, beyond 32 candidates or where no quadrature converges).
PropensityMethod = Literal[
    "exact",
    "estimated:normal",
    "estimated:conditional-mc",
    "estimated:redraws",
]
PROPENSITY_METHOD_VALUES: Tuple[PropensityMethod, ...] = (
    "exact",
    "estimated:normal",
    "estimated:conditional-mc",
    "estimated:redraws",
)
_read_propensity_method = _p.enum(PROPENSITY_METHOD_VALUES)

#: How a cluster member is related to the object class.
Relation = Literal["ancestor", "sibling", "child"]
RELATION_VALUES: Tuple[Relation, ...] = ("ancestor", "sibling", "child")
_read_relation = _p.enum(RELATION_VALUES)

#: What a token may do; each role includes the ones before it.
Role = Literal["read", "robot", "admin"]
ROLE_VALUES: Tuple[Role, ...] = ("read", "robot", "admin")
_read_role = _p.enum(ROLE_VALUES)

#: Which of the standings a class is in.
StatusKind = Literal["own_model", "generalised", "new_model_needed", "undecided", "no_experience"]
STATUS_KIND_VALUES: Tuple[StatusKind, ...] = (
    "own_model",
    "generalised",
    "new_model_needed",
    "undecided",
    "no_experience",
)
_read_status_kind = _p.enum(STATUS_KIND_VALUES)


@dataclass(frozen=True, kw_only=True)
class ActionSettings(Result):
    """An action's settings: the Beta prior, the threshold tau of both
    heuristics, the sample count |B| of the selection estimate, the
    posterior form and the selection policy.

    Schema ``ActionDto``.
    """

    openapi_schema: ClassVar[str] = "ActionDto"

    action: str
    alpha0: float
    beta0: float
    tau: float

    #: |B|: Beta draws averaged into each selection's p_success.
    samples: int

    #: `paper`: Beta(alpha0 + N+ - 1, beta0 + N- - 1); `conjugate`: Beta(alpha0 + N+, beta0 + N-).
    posterior: str

    #: How selections choose among C_o: `paper` (Algorithm 1) or `thompson`.
    policy: Policy

    #: False when nothing is stored and these are the defaults.
    stored: bool

    #: Active models registered for the action, over every mode.
    models: int

    #: Stored selections of the action, over every mode and decision; only
    #: in the list (`GET /v1/actions`), for fleet views.
    selections: Optional[int] = None

    #: w in θ · s^w; only with the `thompson` policy.
    similarity_weight: Optional[float] = None

    updated_at: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "ActionSettings") -> ActionSettings:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            action=_p.required(o, "action", where, _p.string),
            alpha0=_p.required(o, "alpha0", where, _p.number),
            beta0=_p.required(o, "beta0", where, _p.number),
            tau=_p.required(o, "tau", where, _p.number),
            samples=_p.required(o, "samples", where, _p.integer),
            posterior=_p.required(o, "posterior", where, _p.string),
            policy=_p.required(o, "policy", where, _read_policy),
            stored=_p.required(o, "stored", where, _p.boolean),
            models=_p.required(o, "models", where, _p.integer),
            selections=_p.optional_or_null(o, "selections", where, _p.integer),
            similarity_weight=_p.optional_or_null(o, "similarity_weight", where, _p.number),
            updated_at=_p.optional_or_null(o, "updated_at", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class ObjectSuitability(Result):
    """The standing of one object class.

    Schema ``ObjectSuitability``.
    """

    openapi_schema: ClassVar[str] = "ObjectSuitability"

    object_class: ClassRef

    #: Selections applied to o's P_t so far.
    t: int

    #: Some candidate's exact mean is ≥ τ (so `best` is not null).
    meets_tau: bool

    #: Deprecated (0.x only): the old name of `meets_tau`.
    generalises: bool

    #: The specification heuristic (false when o has its own model).
    new_model_needed: bool

    #: One sentence for a person: the model a selection would rely on (the
    #: best that meets τ), or why there is none yet (do not parse it).
    explanation: str

    candidates: List[SuitabilityCandidate]
    best: Optional[ClassRef] = None
    new_model_reason: Optional[NewModelReason] = None

    #: The id of o's own active model, if it has one (selections then use it directly).
    own_model: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "ObjectSuitability") -> ObjectSuitability:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            t=_p.required(o, "t", where, _p.integer),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            generalises=_p.required(o, "generalises", where, _p.boolean),
            new_model_needed=_p.required(o, "new_model_needed", where, _p.boolean),
            explanation=_p.required(o, "explanation", where, _p.string),
            candidates=_p.required(
                o, "candidates", where, _p.array(SuitabilityCandidate.from_json)
            ),
            best=_p.optional_or_null(o, "best", where, ClassRef.from_json),
            new_model_reason=_p.optional_or_null(
                o, "new_model_reason", where, _read_new_model_reason
            ),
            own_model=_p.optional_or_null(o, "own_model", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class ActionSuitability(ObjectSuitability):
    """The standing of the object class for one (action, mode).

    Schema ``ActionSuitability``.
    """

    openapi_schema: ClassVar[str] = "ActionSuitability"

    action: str
    mode: str
    tau: float

    @classmethod
    def from_json(cls, data: object, where: str = "ActionSuitability") -> ActionSuitability:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            t=_p.required(o, "t", where, _p.integer),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            generalises=_p.required(o, "generalises", where, _p.boolean),
            new_model_needed=_p.required(o, "new_model_needed", where, _p.boolean),
            explanation=_p.required(o, "explanation", where, _p.string),
            candidates=_p.required(
                o, "candidates", where, _p.array(SuitabilityCandidate.from_json)
            ),
            best=_p.optional_or_null(o, "best", where, ClassRef.from_json),
            new_model_reason=_p.optional_or_null(
                o, "new_model_reason", where, _read_new_model_reason
            ),
            own_model=_p.optional_or_null(o, "own_model", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            tau=_p.required(o, "tau", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class Bucket(Result):
    """Outcomes reported in one bucket.

    Schema ``BucketDto``.
    """

    openapi_schema: ClassVar[str] = "BucketDto"

    #: Start of the bucket as a UTC timestamp prefix: `2026-12-14T17:51`
    #: (minute), `2026-12-14T17` (hour) or `2026-12-14` (day).
    bucket: str

    successes: int
    failures: int

    @classmethod
    def from_json(cls, data: object, where: str = "Bucket") -> Bucket:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            bucket=_p.required(o, "bucket", where, _p.string),
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class PairPosterior(Result):
    """The Beta posterior of one (object class, model class) pair.

    Schema ``PairStats``.
    """

    openapi_schema: ClassVar[str] = "PairStats"

    successes: int
    failures: int
    alpha: float
    beta: float

    #: Exact posterior mean alpha / (alpha + beta).
    mean: float

    #: 90% equal-tailed credible interval [lo, hi] of the Beta.
    interval: List[float]

    @classmethod
    def from_json(cls, data: object, where: str = "PairPosterior") -> PairPosterior:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
        )


@dataclass(frozen=True, kw_only=True)
class Candidate(PairPosterior):
    """What every endpoint shows of one member õ of C_o; each endpoint's
    candidate flattens it and adds only its own fields, so the shared ones
    keep one name, one order and one meaning everywhere.

    Schema ``CandidateCore``.
    """

    openapi_schema: ClassVar[str] = "CandidateCore"

    object_class: ClassRef

    #: `ancestor`, `sibling` or `child` (the first that applies).
    relation: Relation

    #: s(o, õ).
    similarity: float

    model_id: int

    @classmethod
    def from_json(cls, data: object, where: str = "Candidate") -> Candidate:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            relation=_p.required(o, "relation", where, _read_relation),
            similarity=_p.required(o, "similarity", where, _p.number),
            model_id=_p.required(o, "model_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class ClassInfo(Result):
    """A class with its place in the hierarchy.

    Schema ``ClassDetail``.
    """

    openapi_schema: ClassVar[str] = "ClassDetail"

    iri: str
    name: str

    #: owl:Thing has depth 1; a class is one deeper than its deepest parent.
    depth: int

    parents: List[ClassRef]
    children: List[ClassRef]

    #: Every ancestor up to owl:Thing, nearest first.
    ancestors: List[ClassRef]

    label: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "ClassInfo") -> ClassInfo:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            iri=_p.required(o, "iri", where, _p.string),
            name=_p.required(o, "name", where, _p.string),
            depth=_p.required(o, "depth", where, _p.integer),
            parents=_p.required(o, "parents", where, _p.array(ClassRef.from_json)),
            children=_p.required(o, "children", where, _p.array(ClassRef.from_json)),
            ancestors=_p.required(o, "ancestors", where, _p.array(ClassRef.from_json)),
            label=_p.optional_or_null(o, "label", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class ClassRef(Result):
    """A class as every response shows it.

    Schema ``ClassDto``.
    """

    openapi_schema: ClassVar[str] = "ClassDto"

    iri: str
    name: str
    label: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "ClassRef") -> ClassRef:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            iri=_p.required(o, "iri", where, _p.string),
            name=_p.required(o, "name", where, _p.string),
            label=_p.optional_or_null(o, "label", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class ClassStatus(Result):
    """The standing of a class for an action and mode.

    Schema ``ClassStatus``.
    """

    openapi_schema: ClassVar[str] = "ClassStatus"

    #: `own_model` (the class has its own model), `generalised` (a model of
    #: C_o reaches tau), `new_model_needed` (the specification heuristic),
    #: `undecided` (candidates with outcomes, none decisive yet) or
    #: `no_experience` (no outcome of any candidate on this class).
    kind: StatusKind

    #: The local name of the best candidate when `generalised`.
    best: Optional[str] = None

    #: The exact posterior mean of the best candidate when `generalised`.
    mean: Optional[float] = None

    #: The model used: o's own, or the best generalising candidate's.
    model_id: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "ClassStatus") -> ClassStatus:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            kind=_p.required(o, "kind", where, _read_status_kind),
            best=_p.optional_or_null(o, "best", where, _p.string),
            mean=_p.optional_or_null(o, "mean", where, _p.number),
            model_id=_p.optional_or_null(o, "model_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class Cluster(Result):
    """The object cluster C_o for an action and mode.

    Schema ``ClusterDto``.
    """

    openapi_schema: ClassVar[str] = "ClusterDto"

    object_class: ClassRef
    action: str
    mode: str
    candidates: List[ClusterCandidate]

    @classmethod
    def from_json(cls, data: object, where: str = "Cluster") -> Cluster:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            candidates=_p.required(o, "candidates", where, _p.array(ClusterCandidate.from_json)),
        )


@dataclass(frozen=True, kw_only=True)
class ClusterCandidate(Candidate):
    """One member of C_o.

    Schema ``ClusterCandidate``.
    """

    openapi_schema: ClassVar[str] = "ClusterCandidate"

    @classmethod
    def from_json(cls, data: object, where: str = "ClusterCandidate") -> ClusterCandidate:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            relation=_p.required(o, "relation", where, _read_relation),
            similarity=_p.required(o, "similarity", where, _p.number),
            model_id=_p.required(o, "model_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class Generalisation(Result):
    """The generalisation heuristic for one model.

    Schema ``GeneralisationDto``.
    """

    openapi_schema: ClassVar[str] = "GeneralisationDto"

    action: str
    mode: str
    model_class: ClassRef
    model_id: int

    #: The classes M_o would be transferred to.
    parents: List[ClassRef]

    tau: float

    #: The heuristic holds: every sibling meets τ (and there is at least one).
    meets_tau: bool

    #: Deprecated (0.x only): the old name of `meets_tau`.
    general: bool

    reason: GeneralisationReason

    #: Every sibling of o in the taxonomy, tried or not, by IRI.
    siblings: List[SiblingStats]

    #: One sentence for a person: the verdict and the sibling with the
    #: lowest mean, which decides it (do not parse it).
    explanation: str

    @classmethod
    def from_json(cls, data: object, where: str = "Generalisation") -> Generalisation:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            model_class=_p.required(o, "model_class", where, ClassRef.from_json),
            model_id=_p.required(o, "model_id", where, _p.integer),
            parents=_p.required(o, "parents", where, _p.array(ClassRef.from_json)),
            tau=_p.required(o, "tau", where, _p.number),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            general=_p.required(o, "general", where, _p.boolean),
            reason=_p.required(o, "reason", where, _read_generalisation_reason),
            siblings=_p.required(o, "siblings", where, _p.array(SiblingStats.from_json)),
            explanation=_p.required(o, "explanation", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class Health(Result):
    """Schema Health.

    Schema ``Health``.
    """

    openapi_schema: ClassVar[str] = "Health"

    status: str

    @classmethod
    def from_json(cls, data: object, where: str = "Health") -> Health:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            status=_p.required(o, "status", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class Histogram(Result):
    """Schema HistogramDto.

    Schema ``HistogramDto``.
    """

    openapi_schema: ClassVar[str] = "HistogramDto"

    bucket: str

    #: Buckets with at least one outcome, oldest first.
    buckets: List[Bucket]

    action: Optional[str] = None
    mode: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Histogram") -> Histogram:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            bucket=_p.required(o, "bucket", where, _p.string),
            buckets=_p.required(o, "buckets", where, _p.array(Bucket.from_json)),
            action=_p.optional_or_null(o, "action", where, _p.string),
            mode=_p.optional_or_null(o, "mode", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class IriMapApplied(Result):
    """What an IRI mapping carried over (or, in a dry run, would carry).

    Schema ``CarriedDto``.
    """

    openapi_schema: ClassVar[str] = "CarriedDto"

    #: Mapping entries applied, and how many of them came from
    #: `owl:equivalentClass`.
    entries: int

    from_equivalent_classes: int

    #: The first 20 entries by old IRI; every entry is listed by
    #: `GET /v1/ontologies/{id}/iri-map`.
    sample: List[IriMapping]

    #: Active models whose object class was rewritten to the new IRI.
    models_remapped: List[int]

    #: Pair-count rows moved to the new IRIs, and the outcomes they count.
    pairs_carried: int

    outcomes_carried: int

    #: Rows under a new IRI that got more than one old row (or an old row
    #: and counts already stored there): successes and failures summed.
    pairs_merged: int

    #: P_t rows moved to the new object IRI, keeping t.
    states_carried: int

    #: P_t rows dropped because several met on one new object (it restarts
    #: from the prior; its summed pair counts keep the evidence).
    states_dropped: int

    #: P_t rows of other objects whose candidate IRIs were renamed.
    states_rekeyed: int

    @classmethod
    def from_json(cls, data: object, where: str = "IriMapApplied") -> IriMapApplied:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            entries=_p.required(o, "entries", where, _p.integer),
            from_equivalent_classes=_p.required(o, "from_equivalent_classes", where, _p.integer),
            sample=_p.required(o, "sample", where, _p.array(IriMapping.from_json)),
            models_remapped=_p.required(o, "models_remapped", where, _p.array(_p.integer)),
            pairs_carried=_p.required(o, "pairs_carried", where, _p.integer),
            outcomes_carried=_p.required(o, "outcomes_carried", where, _p.integer),
            pairs_merged=_p.required(o, "pairs_merged", where, _p.integer),
            states_carried=_p.required(o, "states_carried", where, _p.integer),
            states_dropped=_p.required(o, "states_dropped", where, _p.integer),
            states_rekeyed=_p.required(o, "states_rekeyed", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class IriMapping(Result):
    """One applied mapping entry.

    Schema ``IriMappingDto``.
    """

    openapi_schema: ClassVar[str] = "IriMappingDto"

    old_iri: str
    new_iri: str

    #: `map` (the upload's `iri_map`) or `equivalent_class` (the document).
    origin: str

    @classmethod
    def from_json(cls, data: object, where: str = "IriMapping") -> IriMapping:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            old_iri=_p.required(o, "old_iri", where, _p.string),
            new_iri=_p.required(o, "new_iri", where, _p.string),
            origin=_p.required(o, "origin", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class Model(Result):
    """A stored execution model.

    Schema ``ModelDto``.
    """

    openapi_schema: ClassVar[str] = "ModelDto"

    id: int
    action: str
    mode: str

    #: The class the model was learned for.
    object_class: ClassRef

    name: str

    #: Whatever the robot needs to run the model.
    parameters: Any

    training: Training

    #: The id of the first model of this model's lineage, whose evidence
    #: (pair counts) is this model's record: its own id, unless it replaced
    #: a model with `carry_evidence`.
    lineage: int

    #: False once retired; retired models are kept, never selected.
    active: bool

    created_at: str

    #: The model this one was promoted from (generalisation heuristic).
    promoted_from: Optional[int] = None

    retired_at: Optional[str] = None
    uri: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Model") -> Model:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            id=_p.required(o, "id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            name=_p.required(o, "name", where, _p.string),
            parameters=_p.required(o, "parameters", where, _p.anything),
            training=_p.required(o, "training", where, Training.from_json),
            lineage=_p.required(o, "lineage", where, _p.integer),
            active=_p.required(o, "active", where, _p.boolean),
            created_at=_p.required(o, "created_at", where, _p.string),
            promoted_from=_p.optional_or_null(o, "promoted_from", where, _p.integer),
            retired_at=_p.optional_or_null(o, "retired_at", where, _p.string),
            uri=_p.optional_or_null(o, "uri", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class OntologyVersion(Result):
    """A stored ontology version.

    Schema ``OntologyDto``.
    """

    openapi_schema: ClassVar[str] = "OntologyDto"

    id: int
    format: str

    #: Classes, owl:Thing included.
    classes: int

    subclass_edges: int
    max_depth: int
    multi_parent_classes: int
    sha256: str
    warnings: List[str]
    active: bool
    created_at: str

    #: How many IRI mapping entries the upload of this version applied
    #: (listed by `GET /v1/ontologies/{id}/iri-map`).
    iri_mappings: int

    iri_map_applied: Optional[IriMapApplied] = None

    @classmethod
    def from_json(cls, data: object, where: str = "OntologyVersion") -> OntologyVersion:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            id=_p.required(o, "id", where, _p.integer),
            format=_p.required(o, "format", where, _p.string),
            classes=_p.required(o, "classes", where, _p.integer),
            subclass_edges=_p.required(o, "subclass_edges", where, _p.integer),
            max_depth=_p.required(o, "max_depth", where, _p.integer),
            multi_parent_classes=_p.required(o, "multi_parent_classes", where, _p.integer),
            sha256=_p.required(o, "sha256", where, _p.string),
            warnings=_p.required(o, "warnings", where, _p.array(_p.string)),
            active=_p.required(o, "active", where, _p.boolean),
            created_at=_p.required(o, "created_at", where, _p.string),
            iri_mappings=_p.required(o, "iri_mappings", where, _p.integer),
            iri_map_applied=_p.optional_or_null(
                o, "iri_map_applied", where, IriMapApplied.from_json
            ),
        )


@dataclass(frozen=True, kw_only=True)
class OrphanedModel(Result):
    """An active model a change would orphan.

    Schema ``OrphanedModelDto``.
    """

    openapi_schema: ClassVar[str] = "OrphanedModelDto"

    id: int
    action: str
    mode: str

    #: The IRI of its class, which the version lacks.
    object_class: str

    @classmethod
    def from_json(cls, data: object, where: str = "OrphanedModel") -> OrphanedModel:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            id=_p.required(o, "id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class Orphans(Result):
    """What an ontology version would orphan once active: the same document in
    a dry run and in the 409 that refuses an unconfirmed upload.

    Schema ``OrphansDto``.
    """

    openapi_schema: ClassVar[str] = "OrphansDto"

    #: Active models whose class the version lacks.
    models: int

    #: The first 20 of them, by id.
    model_examples: List[OrphanedModel]

    #: Pair-count rows whose object or model class the version lacks, and
    #: the outcomes they count.
    pairs: int

    outcomes: int

    #: P_t rows holding at least one update whose object class it lacks.
    states: int

    #: The first 20 class IRIs (byte order) named by what would be orphaned.
    class_examples: List[str]

    @classmethod
    def from_json(cls, data: object, where: str = "Orphans") -> Orphans:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            models=_p.required(o, "models", where, _p.integer),
            model_examples=_p.required(
                o, "model_examples", where, _p.array(OrphanedModel.from_json)
            ),
            pairs=_p.required(o, "pairs", where, _p.integer),
            outcomes=_p.required(o, "outcomes", where, _p.integer),
            states=_p.required(o, "states", where, _p.integer),
            class_examples=_p.required(o, "class_examples", where, _p.array(_p.string)),
        )


@dataclass(frozen=True, kw_only=True)
class Outcome(Result):
    """The answer to an outcome report.

    Schema ``OutcomeCreated``.
    """

    openapi_schema: ClassVar[str] = "OutcomeCreated"

    outcome_id: int
    action: str
    mode: str
    success: bool
    pair: PairStats
    created_at: str
    model_id: Optional[int] = None
    robot_id: Optional[str] = None
    selection_id: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Outcome") -> Outcome:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            outcome_id=_p.required(o, "outcome_id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            success=_p.required(o, "success", where, _p.boolean),
            pair=_p.required(o, "pair", where, PairStats.from_json),
            created_at=_p.required(o, "created_at", where, _p.string),
            model_id=_p.optional_or_null(o, "model_id", where, _p.integer),
            robot_id=_p.optional_or_null(o, "robot_id", where, _p.string),
            selection_id=_p.optional_or_null(o, "selection_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class OutcomeRecord(Result):
    """A stored outcome.

    Schema ``OutcomeDto``.
    """

    openapi_schema: ClassVar[str] = "OutcomeDto"

    outcome_id: int
    action: str
    mode: str
    object_class: ClassRef
    model_class: ClassRef
    success: bool
    details: Any
    created_at: str
    model_id: Optional[int] = None
    robot_id: Optional[str] = None
    selection_id: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "OutcomeRecord") -> OutcomeRecord:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            outcome_id=_p.required(o, "outcome_id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            model_class=_p.required(o, "model_class", where, ClassRef.from_json),
            success=_p.required(o, "success", where, _p.boolean),
            details=_p.required(o, "details", where, _p.anything),
            created_at=_p.required(o, "created_at", where, _p.string),
            model_id=_p.optional_or_null(o, "model_id", where, _p.integer),
            robot_id=_p.optional_or_null(o, "robot_id", where, _p.string),
            selection_id=_p.optional_or_null(o, "selection_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class PairStats(PairPosterior):
    """The Beta posterior of the pair after this outcome.

    Schema ``PairDto``.
    """

    openapi_schema: ClassVar[str] = "PairDto"

    object_class: ClassRef
    model_class: ClassRef

    #: Deprecated (0.x only): the exact posterior `mean` under its old name.
    p_success: float

    @classmethod
    def from_json(cls, data: object, where: str = "PairStats") -> PairStats:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            model_class=_p.required(o, "model_class", where, ClassRef.from_json),
            p_success=_p.required(o, "p_success", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class Promotion(Result):
    """The result of a promotion.

    Schema ``PromotionDto``.
    """

    openapi_schema: ClassVar[str] = "PromotionDto"

    #: The id of the model that was promoted.
    promoted_from: int

    #: The new models, one per parent of its class.
    models: List[Model]

    #: The heuristic as it held when the models were registered.
    generalisation: Generalisation

    @classmethod
    def from_json(cls, data: object, where: str = "Promotion") -> Promotion:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            promoted_from=_p.required(o, "promoted_from", where, _p.integer),
            models=_p.required(o, "models", where, _p.array(Model.from_json)),
            generalisation=_p.required(o, "generalisation", where, Generalisation.from_json),
        )


@dataclass(frozen=True, kw_only=True)
class Readiness(Result):
    """Schema Ready.

    Schema ``Ready``.
    """

    openapi_schema: ClassVar[str] = "Ready"

    status: str
    database: bool

    #: Id of the active ontology version.
    ontology_id: int

    classes: int

    @classmethod
    def from_json(cls, data: object, where: str = "Readiness") -> Readiness:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            status=_p.required(o, "status", where, _p.string),
            database=_p.required(o, "database", where, _p.boolean),
            ontology_id=_p.required(o, "ontology_id", where, _p.integer),
            classes=_p.required(o, "classes", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class RegisteredModel(Model):
    """The registered model, and the one it replaced.

    Schema ``CreatedModel``.
    """

    openapi_schema: ClassVar[str] = "CreatedModel"

    #: P_t rows of other objects (same action and mode) that the replaced
    #: model's class was dropped from, so that their next selection takes
    #: the new model in as any model joining C_o; 0 with `carry_evidence`.
    states_reset: int

    #: Id of the model retired by `"replace": true`, if there was one.
    retired_model_id: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "RegisteredModel") -> RegisteredModel:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            id=_p.required(o, "id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            name=_p.required(o, "name", where, _p.string),
            parameters=_p.required(o, "parameters", where, _p.anything),
            training=_p.required(o, "training", where, Training.from_json),
            lineage=_p.required(o, "lineage", where, _p.integer),
            active=_p.required(o, "active", where, _p.boolean),
            created_at=_p.required(o, "created_at", where, _p.string),
            promoted_from=_p.optional_or_null(o, "promoted_from", where, _p.integer),
            retired_at=_p.optional_or_null(o, "retired_at", where, _p.string),
            uri=_p.optional_or_null(o, "uri", where, _p.string),
            states_reset=_p.required(o, "states_reset", where, _p.integer),
            retired_model_id=_p.optional_or_null(o, "retired_model_id", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class RobotStats(Result):
    """What one robot has done.

    Schema ``RobotDto``.
    """

    openapi_schema: ClassVar[str] = "RobotDto"

    robot_id: str

    #: Selections it asked for.
    selections: int

    #: Outcomes it reported.
    outcomes: int

    successes: int
    failures: int

    #: Time of its latest selection or outcome (RFC 3339 UTC).
    last_seen: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "RobotStats") -> RobotStats:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            robot_id=_p.required(o, "robot_id", where, _p.string),
            selections=_p.required(o, "selections", where, _p.integer),
            outcomes=_p.required(o, "outcomes", where, _p.integer),
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            last_seen=_p.optional_or_null(o, "last_seen", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class Selection(Result):
    """The answer to a selection, as stored and as `GET /v1/selections/{id}` returns it.

    Schema ``SelectionDto``.
    """

    openapi_schema: ClassVar[str] = "SelectionDto"

    selection_id: int
    action: str
    mode: str
    object_class: ClassRef
    decision: Decision

    #: The action's policy when this selection was made, which chose the
    #: model when `decision` is `generalised`.
    policy: Policy

    #: What to do now, from the paper's rules: `execute` the model (a model
    #: was selected and `new_model_needed` is false), `execute_and_learn`
    #: (a model was selected but every candidate's failure mean is ≥ τ:
    #: execute it, it is still the best there is, and also learn a model for
    #: the object class), or `learn` (no model: C_o is empty or every member
    #: was excluded; learn one and register it).
    next_step: NextStep

    #: One sentence for a person, built from the numbers of this answer
    #: (relation, LCS, Wu-Palmer similarity, successes of trials, mean
    #: against τ, P_t); its wording may change between releases, so do not
    #: parse it.
    explanation: str

    #: Updates applied to the object's P_t, this one included (`thompson`
    #: applies none).
    t: int

    #: C_o with each member's scores; empty for `own_model`.
    candidates: List[SelectionCandidate]

    #: The specification heuristic: a new model should be learned for o.
    new_model_needed: bool

    #: The seed of this selection's draws; pass it again to reproduce them.
    seed: int

    created_at: str
    model: Optional[Model] = None
    new_model_reason: Optional[NewModelReason] = None

    #: The probability that `policy` chooses this `model` given what it
    #: chose from (1 for `own_model`, a single eligible candidate or
    #: `none`); what off-policy evaluation weighs this selection by.
    #: Absent from selections stored before propensities were recorded
    #: (their stored document is answered as it was).
    propensity: Optional[float] = None

    propensity_method: Optional[PropensityMethod] = None
    robot_id: Optional[str] = None

    #: w in θ · s^w; only with the `thompson` policy.
    similarity_weight: Optional[float] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Selection") -> Selection:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            selection_id=_p.required(o, "selection_id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            decision=_p.required(o, "decision", where, _read_decision),
            policy=_p.required(o, "policy", where, _read_policy),
            next_step=_p.required(o, "next_step", where, _read_next_step),
            explanation=_p.required(o, "explanation", where, _p.string),
            t=_p.required(o, "t", where, _p.integer),
            candidates=_p.required(o, "candidates", where, _p.array(SelectionCandidate.from_json)),
            new_model_needed=_p.required(o, "new_model_needed", where, _p.boolean),
            seed=_p.required(o, "seed", where, _p.integer),
            created_at=_p.required(o, "created_at", where, _p.string),
            model=_p.optional_or_null(o, "model", where, Model.from_json),
            new_model_reason=_p.optional_or_null(
                o, "new_model_reason", where, _read_new_model_reason
            ),
            propensity=_p.optional_or_null(o, "propensity", where, _p.number),
            propensity_method=_p.optional_or_null(
                o, "propensity_method", where, _read_propensity_method
            ),
            robot_id=_p.optional_or_null(o, "robot_id", where, _p.string),
            similarity_weight=_p.optional_or_null(o, "similarity_weight", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class SelectionCandidate(Candidate):
    """One member õ of C_o as this selection scored it.

    Schema ``SelectionCandidate``.
    """

    openapi_schema: ClassVar[str] = "SelectionCandidate"

    #: The |B|-draw estimate of P(S=1 | õ, o) used in this update (the exact
    #: mean for an excluded candidate, which is not updated, and under the
    #: `thompson` policy, which draws `theta` instead). `mean` is the exact
    #: posterior mean.
    sampled_mean: float

    #: Deprecated (0.x only): the old name of `sampled_mean`, which other
    #: endpoints used for the exact mean.
    p_success: float

    #: The exact posterior `mean` is ≥ τ.
    meets_tau: bool

    #: P_t(õ | o).
    prior: float

    #: P_{t+1}(õ | o); equal to `prior` under `thompson`, which leaves P_t
    #: as stored.
    posterior: float

    chosen: bool

    #: Listed in the request's `exclude`.
    excluded: bool

    #: `thompson` only: θ · s(o, õ)^w, the value the argmax compared.
    #: Absent under `paper` and for an excluded candidate.
    score: Optional[float] = None

    #: `thompson` only: the θ drawn from this candidate's Beta posterior.
    #: Absent under `paper` and for an excluded candidate.
    theta: Optional[float] = None

    @classmethod
    def from_json(cls, data: object, where: str = "SelectionCandidate") -> SelectionCandidate:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            relation=_p.required(o, "relation", where, _read_relation),
            similarity=_p.required(o, "similarity", where, _p.number),
            model_id=_p.required(o, "model_id", where, _p.integer),
            sampled_mean=_p.required(o, "sampled_mean", where, _p.number),
            p_success=_p.required(o, "p_success", where, _p.number),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            prior=_p.required(o, "prior", where, _p.number),
            posterior=_p.required(o, "posterior", where, _p.number),
            chosen=_p.required(o, "chosen", where, _p.boolean),
            excluded=_p.required(o, "excluded", where, _p.boolean),
            score=_p.optional_or_null(o, "score", where, _p.number),
            theta=_p.optional_or_null(o, "theta", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class SelectionSummary(Result):
    """One selection in a list.

    Schema ``SelectionSummary``.
    """

    openapi_schema: ClassVar[str] = "SelectionSummary"

    selection_id: int
    action: str
    mode: str
    object_class: ClassRef
    decision: Decision
    t: int

    #: The policy that made it: `paper` or `thompson:w=W`.
    policy: str

    created_at: str

    #: A model was selected and no outcome has been reported yet.
    pending: bool

    model_class: Optional[ClassRef] = None
    model_id: Optional[int] = None

    #: The outcome reported for it, if any.
    outcome_id: Optional[int] = None

    #: The probability that the policy made this choice (see the
    #: selection's `propensity`); null for selections stored before
    #: propensities were recorded.
    propensity: Optional[float] = None

    propensity_method: Optional[PropensityMethod] = None
    robot_id: Optional[str] = None

    @classmethod
    def from_json(cls, data: object, where: str = "SelectionSummary") -> SelectionSummary:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            selection_id=_p.required(o, "selection_id", where, _p.integer),
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            decision=_p.required(o, "decision", where, _read_decision),
            t=_p.required(o, "t", where, _p.integer),
            policy=_p.required(o, "policy", where, _p.string),
            created_at=_p.required(o, "created_at", where, _p.string),
            pending=_p.required(o, "pending", where, _p.boolean),
            model_class=_p.optional_or_null(o, "model_class", where, ClassRef.from_json),
            model_id=_p.optional_or_null(o, "model_id", where, _p.integer),
            outcome_id=_p.optional_or_null(o, "outcome_id", where, _p.integer),
            propensity=_p.optional_or_null(o, "propensity", where, _p.number),
            propensity_method=_p.optional_or_null(
                o, "propensity_method", where, _read_propensity_method
            ),
            robot_id=_p.optional_or_null(o, "robot_id", where, _p.string),
        )


@dataclass(frozen=True, kw_only=True)
class SessionInfo(Result):
    """Schema SessionDto.

    Schema ``SessionDto``.
    """

    openapi_schema: ClassVar[str] = "SessionDto"

    #: Tokens are configured; without them every request is allowed.
    tokens_required: bool

    #: `read`, `robot` or `admin` (`admin` when no tokens are configured).
    role: Role

    @classmethod
    def from_json(cls, data: object, where: str = "SessionInfo") -> SessionInfo:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            tokens_required=_p.required(o, "tokens_required", where, _p.boolean),
            role=_p.required(o, "role", where, _read_role),
        )


@dataclass(frozen=True, kw_only=True)
class SiblingStats(PairPosterior):
    """M_o used on one sibling õ of o.

    Schema ``SiblingDto``.
    """

    openapi_schema: ClassVar[str] = "SiblingDto"

    object_class: ClassRef

    #: Deprecated (0.x only): the exact posterior `mean` under its old name.
    p_success: float

    #: The exact posterior `mean` of P(S=1 | M_o used on õ) is ≥ τ.
    meets_tau: bool

    #: Deprecated (0.x only): the old name of `meets_tau`.
    meets: bool

    @classmethod
    def from_json(cls, data: object, where: str = "SiblingStats") -> SiblingStats:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            p_success=_p.required(o, "p_success", where, _p.number),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            meets=_p.required(o, "meets", where, _p.boolean),
        )


@dataclass(frozen=True, kw_only=True)
class SimilarityResult(Result):
    """Wu-Palmer similarity with what it was computed from.

    Schema ``SimilarityDto``.
    """

    openapi_schema: ClassVar[str] = "SimilarityDto"

    a: ClassRef
    b: ClassRef

    #: 2·depth(LCS) / (depth(a) + depth(b)) on a tree; 1 for a class with itself.
    similarity: float

    #: Least common subsumer: the deepest common ancestor.
    lcs: ClassRef

    depth_a: int
    depth_b: int
    depth_lcs: int

    @classmethod
    def from_json(cls, data: object, where: str = "SimilarityResult") -> SimilarityResult:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            a=_p.required(o, "a", where, ClassRef.from_json),
            b=_p.required(o, "b", where, ClassRef.from_json),
            similarity=_p.required(o, "similarity", where, _p.number),
            lcs=_p.required(o, "lcs", where, ClassRef.from_json),
            depth_a=_p.required(o, "depth_a", where, _p.integer),
            depth_b=_p.required(o, "depth_b", where, _p.integer),
            depth_lcs=_p.required(o, "depth_lcs", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class Specification(Result):
    """The specification heuristic for one object class.

    Schema ``SpecificationDto``.
    """

    openapi_schema: ClassVar[str] = "SpecificationDto"

    action: str
    mode: str
    object_class: ClassRef
    tau: float
    new_model_needed: bool

    #: The members of C_o, as in `/v1/clusters`.
    candidates: List[SpecificationCandidate]

    #: One sentence for a person: the verdict and the candidate least
    #: likely to fail, which decides it (do not parse it).
    explanation: str

    #: The id of o's own active model, if it has one.
    own_model: Optional[int] = None

    reason: Optional[NewModelReason] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Specification") -> Specification:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            tau=_p.required(o, "tau", where, _p.number),
            new_model_needed=_p.required(o, "new_model_needed", where, _p.boolean),
            candidates=_p.required(
                o, "candidates", where, _p.array(SpecificationCandidate.from_json)
            ),
            explanation=_p.required(o, "explanation", where, _p.string),
            own_model=_p.optional_or_null(o, "own_model", where, _p.integer),
            reason=_p.optional_or_null(o, "reason", where, _read_new_model_reason),
        )


@dataclass(frozen=True, kw_only=True)
class SpecificationCandidate(Candidate):
    """One member õ of C_o, as the specification heuristic sees it.

    Schema ``SpecificationCandidate``.
    """

    openapi_schema: ClassVar[str] = "SpecificationCandidate"

    #: Exact posterior mean of P(S=0 | M_õ used on o).
    p_failure: float

    #: Whether p_failure >= tau.
    unsuitable: bool

    @classmethod
    def from_json(
        cls, data: object, where: str = "SpecificationCandidate"
    ) -> SpecificationCandidate:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            relation=_p.required(o, "relation", where, _read_relation),
            similarity=_p.required(o, "similarity", where, _p.number),
            model_id=_p.required(o, "model_id", where, _p.integer),
            p_failure=_p.required(o, "p_failure", where, _p.number),
            unsuitable=_p.required(o, "unsuitable", where, _p.boolean),
        )


@dataclass(frozen=True, kw_only=True)
class Suitability(Result):
    """Suitability of models for objects, per (action, mode).

    Schema ``SuitabilityDto``.
    """

    openapi_schema: ClassVar[str] = "SuitabilityDto"

    action: str
    mode: str
    tau: float

    #: By object class IRI.
    objects: List[ObjectSuitability]

    #: IRIs of classes with experience that the active ontology does not
    #: contain (their experience is kept for a later ontology version).
    unresolved: List[str]

    @classmethod
    def from_json(cls, data: object, where: str = "Suitability") -> Suitability:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            action=_p.required(o, "action", where, _p.string),
            mode=_p.required(o, "mode", where, _p.string),
            tau=_p.required(o, "tau", where, _p.number),
            objects=_p.required(o, "objects", where, _p.array(ObjectSuitability.from_json)),
            unresolved=_p.required(o, "unresolved", where, _p.array(_p.string)),
        )


@dataclass(frozen=True, kw_only=True)
class SuitabilityCandidate(Candidate):
    """One member õ of C_o with its current standing.

    Schema ``SuitabilityCandidate``.
    """

    openapi_schema: ClassVar[str] = "SuitabilityCandidate"

    #: Deprecated (0.x only): the exact posterior `mean` under its old name
    #: (never sampled here).
    p_success: float

    #: The exact posterior `mean` is ≥ τ.
    meets_tau: bool

    #: The stored P_t(õ | o) carried over to the current C_o, as the next
    #: selection will start from it.
    prior: float

    @classmethod
    def from_json(cls, data: object, where: str = "SuitabilityCandidate") -> SuitabilityCandidate:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            successes=_p.required(o, "successes", where, _p.integer),
            failures=_p.required(o, "failures", where, _p.integer),
            alpha=_p.required(o, "alpha", where, _p.number),
            beta=_p.required(o, "beta", where, _p.number),
            mean=_p.required(o, "mean", where, _p.number),
            interval=_p.required(o, "interval", where, _p.array(_p.number)),
            object_class=_p.required(o, "object_class", where, ClassRef.from_json),
            relation=_p.required(o, "relation", where, _read_relation),
            similarity=_p.required(o, "similarity", where, _p.number),
            model_id=_p.required(o, "model_id", where, _p.integer),
            p_success=_p.required(o, "p_success", where, _p.number),
            meets_tau=_p.required(o, "meets_tau", where, _p.boolean),
            prior=_p.required(o, "prior", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class Taxonomy(Result):
    """Schema TaxonomyDto.

    Schema ``TaxonomyDto``.
    """

    openapi_schema: ClassVar[str] = "TaxonomyDto"

    #: Index of the root in `nodes` (always 0).
    root: int

    nodes: List[TaxonomyNode]
    action: Optional[str] = None
    mode: Optional[str] = None
    tau: Optional[float] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Taxonomy") -> Taxonomy:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            root=_p.required(o, "root", where, _p.integer),
            nodes=_p.required(o, "nodes", where, _p.array(TaxonomyNode.from_json)),
            action=_p.optional_or_null(o, "action", where, _p.string),
            mode=_p.optional_or_null(o, "mode", where, _p.string),
            tau=_p.optional_or_null(o, "tau", where, _p.number),
        )


@dataclass(frozen=True, kw_only=True)
class TaxonomyNode(Result):
    """One class of the tree. A class with several parents is listed once and
    appears in the `children` of each parent.

    Schema ``TaxonomyNode``.
    """

    openapi_schema: ClassVar[str] = "TaxonomyNode"

    iri: str
    name: str

    #: owl:Thing has depth 1.
    depth: int

    #: Indexes into `nodes`.
    children: List[int]

    #: The class has children below the depth limit that are not included.
    truncated: bool

    label: Optional[str] = None
    status: Optional[ClassStatus] = None

    @classmethod
    def from_json(cls, data: object, where: str = "TaxonomyNode") -> TaxonomyNode:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            iri=_p.required(o, "iri", where, _p.string),
            name=_p.required(o, "name", where, _p.string),
            depth=_p.required(o, "depth", where, _p.integer),
            children=_p.required(o, "children", where, _p.array(_p.integer)),
            truncated=_p.required(o, "truncated", where, _p.boolean),
            label=_p.optional_or_null(o, "label", where, _p.string),
            status=_p.optional_or_null(o, "status", where, ClassStatus.from_json),
        )


@dataclass(frozen=True, kw_only=True)
class Training(Result):
    """Training data of a model: how often it was executed while being learned
    and how often that succeeded.

    Schema ``Training``.
    """

    openapi_schema: ClassVar[str] = "Training"

    executions: Optional[int] = None

    #: At most `executions`.
    successes: Optional[int] = None

    @classmethod
    def from_json(cls, data: object, where: str = "Training") -> Training:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            executions=_p.optional(o, "executions", where, _p.integer),
            successes=_p.optional(o, "successes", where, _p.integer),
        )


@dataclass(frozen=True, kw_only=True)
class UploadPreview(Result):
    """What an upload would change (`dry_run=true`); nothing is stored.

    Schema ``UploadPreviewDto``.
    """

    openapi_schema: ClassVar[str] = "UploadPreviewDto"

    #: Always true: nothing was stored.
    dry_run: bool

    format: str
    classes: int
    subclass_edges: int
    max_depth: int
    multi_parent_classes: int
    sha256: str

    #: The parser's warnings, as they would be stored.
    warnings: List[str]

    #: Classes the new version has and the active one lacks.
    classes_added: int

    #: The first 20 of them, by IRI.
    classes_added_sample: List[str]

    #: Classes the active version has and the new one lacks.
    classes_removed: int

    #: The first 20 of them, by IRI.
    classes_removed_sample: List[str]

    #: Ids of active models whose class the new version lacks: they would
    #: be kept but could not be selected.
    orphaned_models: List[int]

    #: Pair-count rows (one per action, mode, object class, model class)
    #: whose object or model class the new version lacks: kept, unused.
    orphaned_pairs: int

    #: The outcomes those pairs hold.
    orphaned_outcomes: int

    #: P_t rows (holding at least one update) whose object class the new
    #: version lacks.
    orphaned_states: int

    #: The same orphans, with examples, as the 409 of an unconfirmed upload
    #: would report them.
    orphans: Orphans

    #: True when the upload would orphan something: without `orphan=allow`
    #: it would be refused with 409.
    needs_confirmation: bool

    iri_map: Optional[IriMapApplied] = None

    @classmethod
    def from_json(cls, data: object, where: str = "UploadPreview") -> UploadPreview:
        o = _p.obj(data, where)
        return cls(
            raw=o,
            dry_run=_p.required(o, "dry_run", where, _p.boolean),
            format=_p.required(o, "format", where, _p.string),
            classes=_p.required(o, "classes", where, _p.integer),
            subclass_edges=_p.required(o, "subclass_edges", where, _p.integer),
            max_depth=_p.required(o, "max_depth", where, _p.integer),
            multi_parent_classes=_p.required(o, "multi_parent_classes", where, _p.integer),
            sha256=_p.required(o, "sha256", where, _p.string),
            warnings=_p.required(o, "warnings", where, _p.array(_p.string)),
            classes_added=_p.required(o, "classes_added", where, _p.integer),
            classes_added_sample=_p.required(o, "classes_added_sample", where, _p.array(_p.string)),
            classes_removed=_p.required(o, "classes_removed", where, _p.integer),
            classes_removed_sample=_p.required(
                o, "classes_removed_sample", where, _p.array(_p.string)
            ),
            orphaned_models=_p.required(o, "orphaned_models", where, _p.array(_p.integer)),
            orphaned_pairs=_p.required(o, "orphaned_pairs", where, _p.integer),
            orphaned_outcomes=_p.required(o, "orphaned_outcomes", where, _p.integer),
            orphaned_states=_p.required(o, "orphaned_states", where, _p.integer),
            orphans=_p.required(o, "orphans", where, Orphans.from_json),
            needs_confirmation=_p.required(o, "needs_confirmation", where, _p.boolean),
            iri_map=_p.optional_or_null(o, "iri_map", where, IriMapApplied.from_json),
        )
