"""Exceptions raised by the client."""

from typing import Any, Dict, Optional


class SuitgraphError(Exception):
    """Base class of every error the client raises."""


class TransportError(SuitgraphError):
    """The service could not be reached (after the configured retries)."""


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
        self.body = body or {}

    @property
    def suggestions(self):
        return self.body.get("suggestions", [])

    @property
    def outcome_unknown(self) -> bool:
        """The write began to commit and was not answered in time (504
        ``outcome-unknown``): it may or may not be stored. A selection or
        report is retried with its key by the client; for a write without
        a key, look before sending it again."""
        return self.status == 504 and str(self.body.get("type", "")).endswith("/outcome-unknown")
