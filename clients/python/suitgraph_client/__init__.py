"""Python client for suitgraph.

A robot controller selects an execution model for an object class, executes it
and reports the outcome::

    from suitgraph_client import Client

    client = Client("http://127.0.0.1:8080", token=None, timeout=5.0)
    selection = client.select("grasp", "Orange", robot_id="hsr-1")
    if selection.model is not None:
        success = execute(selection.model.parameters)   # your robot code
        client.report(selection, success)
"""

from .client import Client
from .errors import ProblemError, SuitgraphError, TransportError
from .types import Candidate, ClassRef, Model, Outcome, PairStats, Selection

__all__ = [
    "Candidate",
    "ClassRef",
    "Client",
    "Model",
    "Outcome",
    "PairStats",
    "ProblemError",
    "Selection",
    "SuitgraphError",
    "TransportError",
]
__version__ = "0.1.0"
