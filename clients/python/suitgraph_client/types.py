"""Typed views of the service's JSON responses.

Every result is a frozen dataclass built from the JSON answer. Fields the
service adds later are kept in ``raw`` (never lost, never an error), and a
missing optional field is None. ``result["field"]`` still reads the JSON
answer as it did when these calls returned plain dicts; it is kept for
0.x only, so new code should use the attributes.
"""

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Dict, List, Optional, Tuple


class _Typed:
    """Builds a dataclass from JSON, converting nested values per ``_nested``."""

    _nested: ClassVar[Dict[str, Callable[[Any], Any]]] = {}

    @classmethod
    def from_json(cls, d: Any):
        if d is None:
            return None
        values: Dict[str, Any] = {}
        for f in dataclasses.fields(cls):
            if f.name == "raw":
                continue
            if f.name not in d:
                if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                    values[f.name] = None
                continue
            value = d[f.name]
            convert = cls._nested.get(f.name)
            values[f.name] = convert(value) if convert is not None and value is not None else value
        return cls(raw=d, **values)

    def __getitem__(self, key: str) -> Any:
        return self.raw[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.raw.get(key, default)


def _list(of: Callable[[Any], Any]) -> Callable[[Any], List[Any]]:
    return lambda items: [of(x) for x in items]


def _interval(v: Any) -> Tuple[float, float]:
    return (float(v[0]), float(v[1]))


@dataclass(frozen=True)
class ClassRef:
    iri: str
    name: str
    label: Optional[str] = None

    @classmethod
    def from_json(cls, d: Any) -> Optional["ClassRef"]:
        if d is None:
            return None
        if isinstance(d, str):
            # Some places give a class by IRI only.
            name = d.rsplit("#", 1)[-1] if "#" in d else d.rsplit("/", 1)[-1]
            return cls(iri=d, name=name or d, label=None)
        return cls(iri=d["iri"], name=d["name"], label=d.get("label"))

    def __getitem__(self, key: str) -> Any:
        # The 0.x dict reading, like the other results.
        if key not in ("iri", "name", "label"):
            raise KeyError(key)
        return getattr(self, key)


_class = ClassRef.from_json
_classes = _list(ClassRef.from_json)


@dataclass(frozen=True)
class Training(_Typed):
    """Evidence from the model's training data. Informational only: it is
    stored and shown, and no posterior uses it (the paper's priors come from
    similarity, not training)."""

    executions: int
    successes: int
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class Model(_Typed):
    id: int
    action: str
    mode: str
    object_class: ClassRef
    name: str
    parameters: Any
    uri: Optional[str]
    training: Optional[Training] = None
    promoted_from: Optional[int] = None
    active: bool = True
    created_at: Optional[str] = None
    retired_at: Optional[str] = None
    #: Set by ``register_model(replace=True)``: the model it retired.
    retired_model_id: Optional[int] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "training": Training.from_json}


@dataclass(frozen=True)
class _CandidateCore(_Typed):
    """What every member of C_o carries, whichever endpoint lists it (the
    service's ``CandidateCore``): the class, how it is related to o, the
    similarity, and the exact Beta posterior of its model used on o.
    Subclasses add their endpoint's fields after these, so the positional
    order of the public classes is unchanged."""

    object_class: ClassRef
    relation: str
    similarity: float
    successes: int
    failures: int
    mean: float
    interval: Tuple[float, float]

    _nested = {"object_class": _class, "interval": _interval}


@dataclass(frozen=True)
class _PairCore(_Typed):
    """The Beta posterior of one (object class, model class) pair, with the
    class it is reported for."""

    object_class: ClassRef
    successes: int
    failures: int
    alpha: float
    beta: float
    mean: float
    interval: Tuple[float, float]

    _nested = {"object_class": _class, "interval": _interval}


@dataclass(frozen=True)
class Candidate(_CandidateCore):
    """A cluster member with a model, and its pair posterior.

    ``mean`` and ``interval`` are exact (the Beta posterior's mean and 90%
    interval). In a selection ``sampled_mean`` is the value sampled for this
    selection. ``meets_tau``: the exact mean is >= tau. ``p_success`` is the
    deprecated 0.1 name (sampled in a selection, ``mean`` elsewhere).
    """

    model_id: Optional[int] = None
    alpha: Optional[float] = None
    beta: Optional[float] = None
    sampled_mean: Optional[float] = None
    meets_tau: Optional[bool] = None
    p_success: Optional[float] = None
    prior: Optional[float] = None
    posterior: Optional[float] = None
    #: Under the ``thompson`` policy: the draw from the Beta posterior and
    #: theta * similarity ** w, the value the choice compared (else None).
    theta: Optional[float] = None
    score: Optional[float] = None
    chosen: bool = False
    excluded: bool = False
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class Selection(_Typed):
    """The answer to ``Client.select``.

    ``decision`` is ``own_model`` (the object has its own model),
    ``generalised`` (a related class's model, chosen by the recursive
    posterior) or ``none`` (nothing fits: ``model`` is None).

    ``next_step`` is the field to act on, as the server decides it by the
    paper's rules: ``execute`` the model; ``execute_and_learn`` (the model
    is still the best there is, and a model for this class should also be
    learned: ``new_model_needed`` is true together with a model); or
    ``learn`` (no model). A server older than 0.2 does not send it; it is
    then derived from ``model`` and ``new_model_needed`` the same way.
    ``explanation`` is one sentence for a person (log it, do not parse it).
    """

    selection_id: int
    action: str
    mode: str
    object_class: ClassRef
    decision: str
    model: Optional[Model]
    t: int
    candidates: List[Candidate]
    new_model_needed: bool
    #: ``execute``, ``execute_and_learn`` or ``learn``.
    next_step: Optional[str] = None
    explanation: Optional[str] = None
    new_model_reason: Optional[str] = None
    robot_id: Optional[str] = None
    seed: Optional[int] = None
    created_at: Optional[str] = None
    #: The action's policy that made this selection (``paper`` or
    #: ``thompson``) and, with ``thompson``, its similarity weight.
    policy: Optional[str] = None
    similarity_weight: Optional[float] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "model": Model.from_json, "candidates": _list(Candidate.from_json)}

    def __post_init__(self):
        if self.next_step is None:
            # Servers before 0.2 do not send it: the same rule, client side.
            step = "learn" if self.model is None else (
                "execute_and_learn" if self.new_model_needed else "execute")
            object.__setattr__(self, "next_step", step)


@dataclass(frozen=True)
class PairStats(_PairCore):
    """The (object, model class) pair's Beta posterior after the outcome."""

    model_class: ClassRef
    p_success: Optional[float] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {**_PairCore._nested, "model_class": _class}


@dataclass(frozen=True)
class Outcome(_Typed):
    """The answer to ``report`` and ``report_direct``."""

    outcome_id: int
    selection_id: Optional[int]
    pair: PairStats
    action: Optional[str] = None
    mode: Optional[str] = None
    success: Optional[bool] = None
    robot_id: Optional[str] = None
    model_id: Optional[int] = None
    created_at: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"pair": PairStats.from_json}


@dataclass(frozen=True)
class OutcomeRecord(_Typed):
    """One stored outcome, as ``outcomes()`` lists them."""

    outcome_id: int
    selection_id: Optional[int]
    action: str
    mode: str
    object_class: ClassRef
    model_class: ClassRef
    success: bool
    model_id: Optional[int] = None
    robot_id: Optional[str] = None
    details: Any = None
    created_at: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "model_class": _class}


@dataclass(frozen=True)
class SelectionSummary(_Typed):
    """One stored selection, as ``pending_selections()`` lists them."""

    selection_id: int
    action: str
    mode: str
    object_class: ClassRef
    decision: str
    t: int
    pending: bool
    robot_id: Optional[str] = None
    model_id: Optional[int] = None
    model_class: Optional[ClassRef] = None
    outcome_id: Optional[int] = None
    created_at: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "model_class": _class}


@dataclass(frozen=True)
class IriMapping(_Typed):
    """One old class IRI an upload carried to a new one."""

    old_iri: str
    new_iri: str
    #: ``map`` (the upload's ``iri_map``) or ``equivalent_class``.
    origin: str
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class IriMapApplied(_Typed):
    """What an upload's IRI mapping carried over (or, in a dry run, would)."""

    entries: int
    from_equivalent_classes: int
    sample: List[IriMapping] = field(default_factory=list)
    models_remapped: List[int] = field(default_factory=list)
    pairs_carried: int = 0
    outcomes_carried: int = 0
    pairs_merged: int = 0
    states_carried: int = 0
    states_dropped: int = 0
    states_rekeyed: int = 0
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"sample": _list(IriMapping.from_json)}


@dataclass(frozen=True)
class OntologyVersion(_Typed):
    id: int
    format: str
    classes: int
    subclass_edges: int
    max_depth: int
    multi_parent_classes: int
    sha256: str
    active: bool
    warnings: List[Any] = field(default_factory=list)
    created_at: Optional[str] = None
    #: How many IRI mapping entries this version's upload applied.
    iri_mappings: int = 0
    #: Only in the answer to an upload with a mapping.
    iri_map_applied: Optional[IriMapApplied] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"iri_map_applied": IriMapApplied.from_json}


@dataclass(frozen=True)
class UploadPreview(_Typed):
    """What an upload would change (``dry_run``); nothing was stored."""

    format: str
    classes: int
    sha256: str
    classes_added: int
    classes_removed: int
    classes_added_sample: List[str] = field(default_factory=list)
    classes_removed_sample: List[str] = field(default_factory=list)
    warnings: List[Any] = field(default_factory=list)
    orphaned_models: List[int] = field(default_factory=list)
    orphaned_pairs: int = 0
    orphaned_outcomes: int = 0
    orphaned_states: int = 0
    #: With a mapping: what it would carry over.
    iri_map: Optional[IriMapApplied] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"iri_map": IriMapApplied.from_json}


@dataclass(frozen=True)
class ClassInfo(_Typed):
    iri: str
    name: str
    depth: int
    label: Optional[str] = None
    parents: List[ClassRef] = field(default_factory=list)
    children: List[ClassRef] = field(default_factory=list)
    ancestors: List[ClassRef] = field(default_factory=list)
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"parents": _classes, "children": _classes, "ancestors": _classes}


@dataclass(frozen=True)
class SimilarityResult(_Typed):
    """Wu-Palmer similarity with the depths it was computed from."""

    a: ClassRef
    b: ClassRef
    similarity: float
    lcs: ClassRef
    depth_a: int
    depth_b: int
    depth_lcs: int
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"a": _class, "b": _class, "lcs": _class}


@dataclass(frozen=True)
class Cluster(_Typed):
    """The object cluster C_o: related classes with a model for the action."""

    object_class: ClassRef
    action: str
    mode: str
    candidates: List[Candidate]
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "candidates": _list(Candidate.from_json)}


@dataclass(frozen=True)
class ActionSettings(_Typed):
    """An action's hyperparameters (``stored`` is False for the defaults)."""

    action: str
    alpha0: float
    beta0: float
    tau: float
    samples: int
    posterior: str
    #: ``paper`` or ``thompson``; ``similarity_weight`` only with ``thompson``.
    policy: str = "paper"
    similarity_weight: Optional[float] = None
    stored: bool = False
    updated_at: Optional[str] = None
    #: Active models registered for the action, over every mode.
    models: Optional[int] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class ObjectSuitability(_Typed):
    """``meets_tau``: some candidate's exact mean is >= tau (``best`` is set);
    ``generalises`` is its deprecated 0.1 name."""

    object_class: ClassRef
    t: int
    new_model_needed: bool
    candidates: List[Candidate]
    meets_tau: Optional[bool] = None
    generalises: Optional[bool] = None
    own_model: Optional[Any] = None
    best: Optional[ClassRef] = None
    new_model_reason: Optional[str] = None
    explanation: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "best": _class, "candidates": _list(Candidate.from_json)}


@dataclass(frozen=True)
class Suitability(_Typed):
    action: str
    mode: str
    tau: float
    objects: List[ObjectSuitability]
    #: IRIs with experience that the active ontology does not contain.
    unresolved: List[str] = field(default_factory=list)
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"objects": _list(ObjectSuitability.from_json)}


@dataclass(frozen=True)
class SiblingStats(_PairCore):
    meets_tau: Optional[bool] = None
    #: Deprecated 0.1 names of ``meets_tau`` and ``mean``.
    meets: Optional[bool] = None
    p_success: Optional[float] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class Generalisation(_Typed):
    """The paper's generalisation heuristic for one model."""

    action: str
    mode: str
    model_class: ClassRef
    tau: float
    siblings: List[SiblingStats]
    #: The heuristic holds: every sibling meets tau (``general`` in 0.1).
    meets_tau: Optional[bool] = None
    general: Optional[bool] = None
    model_id: Optional[int] = None
    parents: List[ClassRef] = field(default_factory=list)
    reason: Optional[str] = None
    #: One sentence for a person: the verdict and the sibling that decides.
    explanation: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"model_class": _class, "parents": _classes, "siblings": _list(SiblingStats.from_json)}


@dataclass(frozen=True)
class SpecificationCandidate(_CandidateCore):
    p_failure: float
    unsuitable: bool
    model_id: Optional[int] = None
    alpha: Optional[float] = None
    beta: Optional[float] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)


@dataclass(frozen=True)
class Specification(_Typed):
    """The paper's specification heuristic: whether a new model is needed."""

    action: str
    mode: str
    object_class: ClassRef
    tau: float
    new_model_needed: bool
    candidates: List[SpecificationCandidate]
    own_model: Optional[Any] = None
    reason: Optional[str] = None
    #: One sentence for a person: the verdict and the candidate that decides.
    explanation: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"object_class": _class, "candidates": _list(SpecificationCandidate.from_json)}


@dataclass(frozen=True)
class Promotion(_Typed):
    promoted_from: int
    models: List[Model]
    generalisation: Generalisation
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    _nested = {"models": _list(Model.from_json), "generalisation": Generalisation.from_json}


@dataclass(frozen=True)
class RobotStats(_Typed):
    robot_id: str
    selections: int
    outcomes: int
    successes: int
    failures: int
    last_seen: Optional[str] = None
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)
