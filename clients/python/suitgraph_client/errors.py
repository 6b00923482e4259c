"""Exceptions raised by the client."""

from __future__ import annotations

from typing import Any, Dict, List, Optional


class SuitgraphError(Exception):
    """Base class of every error the client raises."""


class TransportError(SuitgraphError):
    """The service could not be reached (after the configured retries)."""


class InvalidResponseError(SuitgraphError):
    """A successful answer does not have the shape openapi/openapi.json
    documents: ``path`` names the value (``Selection.candidates[0].mean``),
    ``problem`` says what is wrong with it (a missing required field, a
    wrong JSON type, a value outside a closed enum). The client and the
    service disagree about the API: update one of them."""

    def __init__(self, path: str, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path = path
        self.problem = problem


class ProblemError(SuitgraphError):
    """The service answered with an RFC 9457 problem document.

    ``status``, ``title`` and ``detail`` are the problem's members; ``body``
    holds the whole document (for example ``suggestions`` for an unknown class).
    """

    def __init__(self, status: int, title: str, detail: str, body: Optional[Dict[str, Any]] = None):
        super().__init__(f"{status} {title}: {detail}")
        self.status = status
        self.title = title
        self.detail = detail
        self.body: Dict[str, Any] = body or {}

    @property
    def suggestions(self) -> List[str]:
        """For an unknown action or class: the names the service suggests."""
        found = self.body.get("suggestions", [])
        return [str(s) for s in found] if isinstance(found, list) else []

    @property
    def outcome_unknown(self) -> bool:
        """The write began to commit and was not answered in time (504
        ``outcome-unknown``): it may or may not be stored. A selection or
        report is retried with its key by the client; for a write without
        a key, look before sending it again."""
        return self.status == 504 and str(self.body.get("type", "")).endswith("/outcome-unknown")
