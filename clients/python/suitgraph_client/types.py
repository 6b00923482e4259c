"""Typed views of the service's JSON responses."""

from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional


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


@dataclass(frozen=True)
class Model:
    id: int
    action: str
    mode: str
    object_class: ClassRef
    name: str
    parameters: Any
    uri: Optional[str]
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    @classmethod
    def from_json(cls, d: Optional[Dict[str, Any]]) -> Optional["Model"]:
        if d is None:
            return None
        return cls(
            id=d["id"],
            action=d["action"],
            mode=d["mode"],
            object_class=ClassRef.from_json(d["object_class"]),
            name=d["name"],
            parameters=d.get("parameters"),
            uri=d.get("uri"),
            raw=d,
        )


@dataclass(frozen=True)
class Candidate:
    object_class: ClassRef
    relation: str
    similarity: float
    successes: int
    failures: int
    p_success: float
    mean: float
    interval: List[float]
    prior: Optional[float]
    posterior: Optional[float]
    chosen: bool
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Candidate":
        return cls(
            object_class=ClassRef.from_json(d["object_class"]),
            relation=d["relation"],
            similarity=d["similarity"],
            successes=d["successes"],
            failures=d["failures"],
            p_success=d["p_success"],
            mean=d["mean"],
            interval=list(d["interval"]),
            prior=d.get("prior"),
            posterior=d.get("posterior"),
            chosen=bool(d.get("chosen", False)),
            raw=d,
        )


@dataclass(frozen=True)
class Selection:
    """The answer to ``Client.select``.

    ``decision`` is ``own_model`` (the object has its own model),
    ``generalised`` (a related class's model, chosen by the recursive
    posterior) or ``none`` (nothing fits: ``model`` is None and a new model
    should be learned).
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
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Selection":
        return cls(
            selection_id=d["selection_id"],
            action=d["action"],
            mode=d["mode"],
            object_class=ClassRef.from_json(d["object_class"]),
            decision=d["decision"],
            model=Model.from_json(d.get("model")),
            t=d["t"],
            candidates=[Candidate.from_json(c) for c in d.get("candidates", [])],
            new_model_needed=bool(d["new_model_needed"]),
            raw=d,
        )


@dataclass(frozen=True)
class PairStats:
    object_class: ClassRef
    model_class: ClassRef
    successes: int
    failures: int
    alpha: float
    beta: float
    p_success: float

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "PairStats":
        return cls(
            object_class=ClassRef.from_json(d["object_class"]),
            model_class=ClassRef.from_json(d["model_class"]),
            successes=d["successes"],
            failures=d["failures"],
            alpha=d["alpha"],
            beta=d["beta"],
            p_success=d["p_success"],
        )


@dataclass(frozen=True)
class Outcome:
    outcome_id: int
    selection_id: Optional[int]
    pair: PairStats
    raw: Dict[str, Any] = field(repr=False, default_factory=dict)

    @classmethod
    def from_json(cls, d: Dict[str, Any]) -> "Outcome":
        return cls(
            outcome_id=d["outcome_id"],
            selection_id=d.get("selection_id"),
            pair=PairStats.from_json(d["pair"]),
            raw=d,
        )
