"""Python client for suitgraph.

A robot controller selects an execution model for an object class, executes it
and reports the outcome::

    from suitgraph_client import Client

    client = Client("http://127.0.0.1:8080", token=None, timeout=5.0)
    selection = client.select("grasp", "Orange", robot_id="hsr-1")
    if selection.model is not None:
        success = execute(selection.model.parameters)   # your robot code
        client.report(selection, success)
    if selection.new_model_needed:
        learn_a_model("grasp", "Orange")                 # and register it

:class:`AsyncClient` has the same methods for asyncio (``await
client.select(...)``). Results are the typed dataclasses of
:mod:`suitgraph_client.types`, generated from the service's OpenAPI document.
"""

from ._parse import Page, Result
from ._transport import __version__
from .aio import AsyncClient, AsyncPaginator
from .client import Client, Paginator
from .errors import InvalidResponseError, ProblemError, SuitgraphError, TransportError
from .types import (
    ActionSettings,
    ActionSuitability,
    Bucket,
    BucketWidth,
    Candidate,
    ClassInfo,
    ClassRef,
    ClassStatus,
    Cluster,
    ClusterCandidate,
    Decision,
    DocumentFormat,
    ExportFormat,
    Generalisation,
    GeneralisationReason,
    Health,
    Histogram,
    IriMapApplied,
    IriMapping,
    ListOrder,
    Model,
    NewModelReason,
    NextStep,
    ObjectSuitability,
    OntologyVersion,
    OrphanedModel,
    OrphanPolicy,
    Orphans,
    Outcome,
    OutcomeRecord,
    PairPosterior,
    PairStats,
    Policy,
    PosteriorForm,
    Promotion,
    Readiness,
    RegisteredModel,
    Relation,
    RobotStats,
    Role,
    Selection,
    SelectionCandidate,
    SelectionSummary,
    SessionInfo,
    SiblingStats,
    SimilarityResult,
    Specification,
    SpecificationCandidate,
    StatusKind,
    Suitability,
    SuitabilityCandidate,
    Taxonomy,
    TaxonomyNode,
    Training,
    UploadPreview,
)

__all__ = [
    "ActionSettings",
    "ActionSuitability",
    "AsyncClient",
    "AsyncPaginator",
    "Bucket",
    "BucketWidth",
    "Candidate",
    "ClassInfo",
    "ClassRef",
    "ClassStatus",
    "Client",
    "Cluster",
    "ClusterCandidate",
    "Decision",
    "DocumentFormat",
    "ExportFormat",
    "Generalisation",
    "GeneralisationReason",
    "Health",
    "Histogram",
    "InvalidResponseError",
    "IriMapApplied",
    "IriMapping",
    "ListOrder",
    "Model",
    "NewModelReason",
    "NextStep",
    "ObjectSuitability",
    "OntologyVersion",
    "OrphanedModel",
    "OrphanPolicy",
    "Orphans",
    "Outcome",
    "OutcomeRecord",
    "Page",
    "Paginator",
    "PairPosterior",
    "PairStats",
    "Policy",
    "PosteriorForm",
    "ProblemError",
    "Promotion",
    "Readiness",
    "RegisteredModel",
    "Relation",
    "Result",
    "RobotStats",
    "Role",
    "Selection",
    "SelectionCandidate",
    "SelectionSummary",
    "SessionInfo",
    "SiblingStats",
    "SimilarityResult",
    "Specification",
    "SpecificationCandidate",
    "StatusKind",
    "Suitability",
    "SuitabilityCandidate",
    "SuitgraphError",
    "Taxonomy",
    "TaxonomyNode",
    "Training",
    "TransportError",
    "UploadPreview",
    "__version__",
]
