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
"""

from .client import Client
from .errors import ProblemError, SuitgraphError, TransportError
from .types import (
    ActionSettings,
    Candidate,
    ClassInfo,
    ClassRef,
    Cluster,
    Generalisation,
    IriMapApplied,
    IriMapping,
    Model,
    ObjectSuitability,
    OntologyVersion,
    Outcome,
    OutcomeRecord,
    PairStats,
    Promotion,
    RobotStats,
    Selection,
    SelectionSummary,
    SiblingStats,
    SimilarityResult,
    Specification,
    SpecificationCandidate,
    Suitability,
    Training,
    UploadPreview,
)

__all__ = [
    "ActionSettings",
    "Candidate",
    "ClassInfo",
    "ClassRef",
    "Client",
    "Cluster",
    "Generalisation",
    "IriMapApplied",
    "IriMapping",
    "Model",
    "ObjectSuitability",
    "OntologyVersion",
    "Outcome",
    "OutcomeRecord",
    "PairStats",
    "ProblemError",
    "Promotion",
    "RobotStats",
    "Selection",
    "SelectionSummary",
    "SiblingStats",
    "SimilarityResult",
    "Specification",
    "SpecificationCandidate",
    "Suitability",
    "SuitgraphError",
    "Training",
    "TransportError",
    "UploadPreview",
]
__version__ = "0.1.0"
