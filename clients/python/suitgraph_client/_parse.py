"""Strict readers of JSON values, used by the generated ``types`` module.

Each reader takes the value and ``where`` (the path of the value in the
answer, such as ``Selection.candidates[0].mean``) and returns it typed, or
raises :class:`~suitgraph_client.errors.InvalidResponseError` naming that
path. A field the service does not document is kept in ``raw`` and is never
an error; a documented one that is missing, null where it may not be, of
another JSON type or outside its enum is.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, ClassVar, Dict, Generic, List, Optional, Tuple, Type, TypeVar

from .errors import InvalidResponseError

T = TypeVar("T")
S = TypeVar("S", bound=str)
R = TypeVar("R", bound="Result")

#: Reads one JSON value found at a path.
Reader = Callable[[object, str], T]


def _kind(value: object) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return type(value).__name__


def obj(value: object, where: str) -> Dict[str, Any]:
    if not isinstance(value, dict):
        raise InvalidResponseError(where, f"expected an object, got {_kind(value)}")
    return value


def required(o: Dict[str, Any], key: str, where: str, read: Reader[T]) -> T:
    """A field the schema lists as required: present (null only if its type allows it)."""
    if key not in o:
        raise InvalidResponseError(where, f"missing required field {key!r}")
    return read(o[key], f"{where}.{key}")


def optional(o: Dict[str, Any], key: str, where: str, read: Reader[T]) -> Optional[T]:
    """A field the schema does not require: None when absent."""
    if key not in o:
        return None
    return read(o[key], f"{where}.{key}")


def optional_or_null(o: Dict[str, Any], key: str, where: str, read: Reader[T]) -> Optional[T]:
    """A nullable field the schema does not require: None when absent or null."""
    value = o.get(key)
    if value is None:
        return None
    return read(value, f"{where}.{key}")


def string(value: object, where: str) -> str:
    if not isinstance(value, str):
        raise InvalidResponseError(where, f"expected a string, got {_kind(value)}")
    return value


def integer(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InvalidResponseError(where, f"expected an integer, got {_kind(value)}")
    return value


def number(value: object, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InvalidResponseError(where, f"expected a number, got {_kind(value)}")
    return float(value)


def boolean(value: object, where: str) -> bool:
    if not isinstance(value, bool):
        raise InvalidResponseError(where, f"expected a boolean, got {_kind(value)}")
    return value


def anything(value: object, where: str) -> Any:
    """A field the schema leaves open (any JSON, null included)."""
    return value


def nullable(read: Reader[T]) -> Reader[Optional[T]]:
    def read_nullable(value: object, where: str) -> Optional[T]:
        return None if value is None else read(value, where)

    return read_nullable


def array(read: Reader[T]) -> Reader[List[T]]:
    def read_array(value: object, where: str) -> List[T]:
        if not isinstance(value, list):
            raise InvalidResponseError(where, f"expected an array, got {_kind(value)}")
        return [read(v, f"{where}[{i}]") for i, v in enumerate(value)]

    return read_array


def mapping(read: Reader[T]) -> Reader[Dict[str, T]]:
    def read_mapping(value: object, where: str) -> Dict[str, T]:
        return {k: read(v, f"{where}[{k!r}]") for k, v in obj(value, where).items()}

    return read_mapping


def enum(values: Tuple[S, ...]) -> Reader[S]:
    """A closed enum: a value outside ``values`` is an error, so a client
    that does not know a new value says so instead of passing it on."""

    def read_enum(value: object, where: str) -> S:
        for v in values:
            if value == v:
                return v
        raise InvalidResponseError(where, f"expected one of {', '.join(values)}, got {value!r}")

    return read_enum


@dataclass(frozen=True, kw_only=True)
class Result:
    """Base of every typed result: the JSON answer it was read from is kept
    in ``raw`` (fields the service added later are there), and
    ``result["field"]`` reads it as the 0.1 client's dicts did (kept for 0.x
    only; use the attributes)."""

    #: The schema in openapi/openapi.json's ``components.schemas`` that
    #: this class is generated from.
    openapi_schema: ClassVar[str] = ""

    raw: Dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    def from_json(cls: Type[R], data: object, where: str = "") -> R:
        """Reads the class from a JSON value (each generated class defines it)."""
        raise NotImplementedError

    def __getitem__(self, key: str) -> Any:
        return self.raw[key]

    def get(self, key: str, default: Any = None) -> Any:
        return self.raw.get(key, default)


@dataclass(frozen=True, kw_only=True)
class Page(Generic[T]):
    """One page of a list: its items and the cursor of the next page (None on
    the last). Every ``Page_*`` schema of the service has this shape."""

    items: List[T]
    next_cursor: Optional[str] = None

    @classmethod
    def reader(cls, item: Reader[T], name: str) -> Reader["Page[T]"]:
        def read_page(value: object, where: str) -> "Page[T]":
            o = obj(value, where)
            return cls(
                items=required(o, "items", where, array(item)),
                next_cursor=optional(o, "next_cursor", where, nullable(string)),
            )

        read_page.__name__ = f"read_page_of_{name}"
        return read_page
