#!/usr/bin/env python3
"""Generates suitgraph_client/types.py from openapi/openapi.json.

    python clients/python/scripts/generate_types.py          # rewrite types.py
    python clients/python/scripts/generate_types.py --check  # exit 1 if it is stale

Every object schema that a JSON answer of an operation reaches becomes a
frozen, keyword-only dataclass with a strict ``from_json``: a required
property is a field without a default (missing is an error naming it), a
property the schema does not require is ``Optional`` with default None, a
nullable type is ``Optional``, an enum is a closed ``Literal``. ``allOf``
with one ``$ref`` becomes a subclass, as the service composes its DTOs.
Every enum schema, request-only ones included, becomes a ``Literal`` alias.

The Python names are chosen here (``NAMES``): a schema the table does not
name, or a construct this generator does not know, stops it with a message
rather than producing a loose type. The test suite regenerates the file and
compares (tests/test_contract.py), so the client cannot drift from the API.
"""

from __future__ import annotations

import argparse
import json
import keyword
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Dict, Iterable, List, Optional, Set, Tuple

HERE = Path(__file__).resolve().parent
PACKAGE = HERE.parent / "suitgraph_client"
SPEC = HERE.parents[2] / "openapi" / "openapi.json"
OUTPUT = PACKAGE / "types.py"

# Python names of the object schemas answers use. Most keep the names of
# the 0.1 client's hand-written classes.
NAMES: Dict[str, str] = {
    "ActionDto": "ActionSettings",
    "ActionSuitability": "ActionSuitability",
    "BucketDto": "Bucket",
    "CandidateCore": "Candidate",
    "CarriedDto": "IriMapApplied",
    "ClassDetail": "ClassInfo",
    "ClassDto": "ClassRef",
    "ClassStatus": "ClassStatus",
    "ClusterCandidate": "ClusterCandidate",
    "ClusterDto": "Cluster",
    "CreatedModel": "RegisteredModel",
    "GeneralisationDto": "Generalisation",
    "Health": "Health",
    "HistogramDto": "Histogram",
    "IriMappingDto": "IriMapping",
    "ModelDto": "Model",
    "ObjectSuitability": "ObjectSuitability",
    "OntologyDto": "OntologyVersion",
    "OrphanedModelDto": "OrphanedModel",
    "OrphansDto": "Orphans",
    "OutcomeCreated": "Outcome",
    "OutcomeDto": "OutcomeRecord",
    "PairDto": "PairStats",
    "PairStats": "PairPosterior",
    "PromotionDto": "Promotion",
    "Ready": "Readiness",
    "RobotDto": "RobotStats",
    "SelectionCandidate": "SelectionCandidate",
    "SelectionDto": "Selection",
    "SelectionSummary": "SelectionSummary",
    "SessionDto": "SessionInfo",
    "SiblingDto": "SiblingStats",
    "SimilarityDto": "SimilarityResult",
    "SpecificationCandidate": "SpecificationCandidate",
    "SpecificationDto": "Specification",
    "SuitabilityCandidate": "SuitabilityCandidate",
    "SuitabilityDto": "Suitability",
    "TaxonomyDto": "Taxonomy",
    "TaxonomyNode": "TaxonomyNode",
    "Training": "Training",
    "UploadPreviewDto": "UploadPreview",
}

# Enum schemas whose name would clash with a class above.
ENUM_NAMES: Dict[str, str] = {"Posterior": "PosteriorForm"}

# Enums written inline in an operation's parameters: (operationId, name).
PARAMETER_ENUMS: Dict[Tuple[str, str], str] = {
    ("histogram", "bucket"): "BucketWidth",
    ("upload_ontology", "orphan"): "OrphanPolicy",
    ("activate_ontology", "orphan"): "OrphanPolicy",
}

# Answers that are a union of schemas generated anyway: the client has one
# method per branch.
UNIONS: Dict[str, str] = {
    "SuitabilityAnswer": "Client.suitability (with an action) and "
    "Client.suitability_of_every_action (without) each read one branch",
}

PAGE_PREFIX = "Page_"

NULLABLE = "_p.nullable("

# The longest line written (the comments wrap before it).
LINE = 100

HEADER = '''"""Typed results of the service's JSON answers.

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

'''


class SpecError(Exception):
    """The document has something this generator does not translate."""


@dataclass
class Prop:
    name: str
    required: bool
    annotation: str
    reader: str
    description: str
    deprecated: bool


@dataclass
class Klass:
    schema: str
    name: str
    base: Optional[str]  # schema name of the base class
    description: str
    own: List[Prop]


def _ref(schema: Dict[str, Any]) -> Optional[str]:
    ref = schema.get("$ref")
    if ref is None:
        return None
    prefix = "#/components/schemas/"
    if not isinstance(ref, str) or not ref.startswith(prefix):
        raise SpecError(f"unsupported $ref {ref!r}")
    return ref[len(prefix):]


def _refs(node: Any, found: Set[str]) -> None:
    if isinstance(node, dict):
        ref = node.get("$ref")
        if isinstance(ref, str):
            found.add(ref.rsplit("/", 1)[-1])
        for v in node.values():
            _refs(v, found)
    elif isinstance(node, list):
        for v in node:
            _refs(v, found)


def _camel(words: Iterable[str]) -> str:
    return "".join(w[:1].upper() + w[1:] for w in words)


def _values_name(alias: str) -> str:
    """``NewModelReason`` -> ``NEW_MODEL_REASON_VALUES``."""
    out = []
    for i, ch in enumerate(alias):
        if ch.isupper() and i and not alias[i - 1].isupper():
            out.append("_")
        out.append(ch.upper())
    return "".join(out) + "_VALUES"


class Generator:
    def __init__(self, spec: Dict[str, Any]):
        self.spec = spec
        self.schemas: Dict[str, Any] = spec["components"]["schemas"]
        self.enums: Dict[str, Tuple[str, List[str]]] = {}  # schema -> (alias, values)
        self.inline_enums: Dict[str, List[str]] = {}  # alias -> values
        self.inline_docs: Dict[str, str] = {}
        self.classes: Dict[str, Klass] = {}
        self.pages: Dict[str, str] = {}  # Page_X -> X

    # -- what to generate ------------------------------------------------

    def response_roots(self) -> Set[str]:
        roots: Set[str] = set()
        for path, ops in sorted(self.spec["paths"].items()):
            for method, op in sorted(ops.items()):
                if not isinstance(op, dict) or "responses" not in op:
                    continue
                for status, response in op["responses"].items():
                    if not status.startswith("2"):
                        continue
                    for ctype, content in response.get("content", {}).items():
                        if "json" in ctype:
                            _refs(content.get("schema", {}), roots)
                for p in op.get("parameters", []):
                    if "enum" in p.get("schema", {}):
                        key = (op.get("operationId", ""), p["name"])
                        if key not in PARAMETER_ENUMS:
                            raise SpecError(
                                f"{method.upper()} {path}: parameter {p['name']!r} has an inline enum; "
                                f"name it in PARAMETER_ENUMS"
                            )
                        self._enum_values(p["schema"], f"{path} {p['name']}")
                        alias = PARAMETER_ENUMS[key]
                        self.inline_enums[alias] = list(p["schema"]["enum"])
                        self.inline_docs[alias] = p["schema"].get("description", p.get("description", ""))
        return roots

    def collect(self) -> None:
        for name, schema in self.schemas.items():
            if "enum" in schema:
                alias = ENUM_NAMES.get(name, name)
                self.enums[name] = (alias, self._enum_values(schema, name))
        todo = sorted(self.response_roots())
        seen: Set[str] = set()
        while todo:
            name = todo.pop()
            if name in seen:
                continue
            seen.add(name)
            if name not in self.schemas:
                raise SpecError(f"$ref to an undefined schema {name!r}")
            found: Set[str] = set()
            _refs(self.schemas[name], found)
            todo.extend(sorted(found))
            if name in self.enums:
                continue
            if name in UNIONS:
                self._check_union(name)
            elif name.startswith(PAGE_PREFIX):
                item = self._page_item(name)
                self.pages[name] = item
                todo.append(item)
            else:
                self.classes[name] = self._klass(name)
        taken: Dict[str, str] = {}
        for schema, klass in self.classes.items():
            for other in (taken.get(klass.name),):
                if other is not None:
                    raise SpecError(f"{schema} and {other} would both be {klass.name}")
            taken[klass.name] = schema
        for alias, _ in self.enums.values():
            if alias in taken:
                raise SpecError(f"enum {alias} clashes with class {alias}; rename it in ENUM_NAMES")

    @staticmethod
    def _enum_values(schema: Dict[str, Any], where: str) -> List[str]:
        values = schema["enum"]
        if schema.get("type") != "string" or not all(isinstance(v, str) for v in values):
            raise SpecError(f"{where}: only string enums are translated")
        return list(values)

    def _check_union(self, name: str) -> None:
        for member in self.schemas[name].get("oneOf", []):
            ref = _ref(member)
            if ref is None:
                raise SpecError(f"{name}: a union member without $ref")

    def _page_item(self, name: str) -> str:
        """Checks that ``Page_X`` is the common page envelope of ``X``."""
        item = name[len(PAGE_PREFIX):]
        schema = self.schemas[name]
        props = schema.get("properties", {})
        if set(props) != {"items", "next_cursor"} or schema.get("required") != ["items"]:
            raise SpecError(f"{name} is not an {{items, next_cursor}} page")
        if props["next_cursor"].get("type") != ["string", "null"]:
            raise SpecError(f"{name}.next_cursor is not a nullable string")
        items = props["items"]
        if items.get("type") != "array":
            raise SpecError(f"{name}.items is not an array")
        inner = items.get("items", {})
        ref = _ref(inner)
        # utoipa writes some pages' items inline: they must be the schema itself.
        if ref != item and inner != self.schemas.get(item):
            raise SpecError(f"{name}.items are not {item}")
        return item

    # -- one class ----------------------------------------------------------

    def _klass(self, name: str) -> Klass:
        if name not in NAMES:
            raise SpecError(f"schema {name!r} is part of an answer and has no Python name: add it to NAMES")
        schema = self.schemas[name]
        description = schema.get("description", "")
        base: Optional[str] = None
        parts = [schema]
        if "allOf" in schema:
            parts = []
            for part in schema["allOf"]:
                ref = _ref(part)
                if ref is not None:
                    if base is not None:
                        raise SpecError(f"{name}: allOf with more than one $ref")
                    base = ref
                else:
                    parts.append(part)
        own: List[Prop] = []
        for part in parts:
            unknown = set(part) - {"type", "properties", "required", "description", "additionalProperties"}
            if unknown or part.get("type", "object") != "object":
                raise SpecError(f"{name}: an object part with {sorted(unknown) or part.get('type')}")
            required = list(part.get("required", []))
            props = part.get("properties", {})
            for r in required:
                if r not in props:
                    raise SpecError(f"{name}: required {r!r} is not a property")
            # Required fields in the service's declaration order, then the others.
            order = required + sorted(p for p in props if p not in required)
            for prop in order:
                own.append(self._prop(name, prop, props[prop], prop in required))
        return Klass(name, NAMES[name], base, description, own)

    def _prop(self, klass: str, name: str, schema: Dict[str, Any], required: bool) -> Prop:
        if not name.isidentifier() or keyword.iskeyword(name) or name in ("raw", "openapi_schema"):
            raise SpecError(f"{klass}.{name} cannot be a Python field name")
        annotation, reader = self._type(schema, f"{klass}.{name}")
        if not required and not annotation.startswith("Optional["):
            annotation = f"Optional[{annotation}]" if annotation != "Any" else annotation
        return Prop(
            name=name,
            required=required,
            annotation=annotation,
            reader=reader,
            description=schema.get("description", ""),
            deprecated=bool(schema.get("deprecated")),
        )

    def _type(self, schema: Dict[str, Any], where: str) -> Tuple[str, str]:
        """The annotation and the reader expression of one value."""
        ref = _ref(schema)
        if ref is not None:
            if ref in self.enums:
                alias = self.enums[ref][0]
                return alias, _reader_name(alias)
            if ref.startswith(PAGE_PREFIX) or ref in UNIONS:
                raise SpecError(f"{where}: a page or union as a field")
            if ref not in NAMES:
                raise SpecError(f"{where}: schema {ref!r} has no Python name: add it to NAMES")
            return NAMES[ref], f"{NAMES[ref]}.from_json"
        if "oneOf" in schema:
            members = schema["oneOf"]
            nulls = [m for m in members if m == {"type": "null"}]
            others = [m for m in members if m != {"type": "null"}]
            if len(nulls) != 1 or len(others) != 1:
                raise SpecError(f"{where}: only oneOf [X, null] is translated")
            annotation, reader = self._type(others[0], where)
            return f"Optional[{annotation}]", f"_p.nullable({reader})"
        if "allOf" in schema or "anyOf" in schema:
            raise SpecError(f"{where}: allOf/anyOf in a property")
        kind = schema.get("type")
        if kind is None:
            if set(schema) - {"description", "deprecated", "default", "examples"}:
                raise SpecError(f"{where}: a schema without a type: {sorted(schema)}")
            return "Any", "_p.anything"
        nullable = False
        if isinstance(kind, list):
            kinds = [k for k in kind if k != "null"]
            if len(kinds) != 1 or len(kind) != 2:
                raise SpecError(f"{where}: type {kind}")
            nullable, kind = True, kinds[0]
        if "enum" in schema:
            raise SpecError(f"{where}: an inline enum in an answer; make it a schema of its own")
        if kind in ("string", "integer", "number", "boolean"):
            annotation, reader = {
                "string": ("str", "_p.string"),
                "integer": ("int", "_p.integer"),
                "number": ("float", "_p.number"),
                "boolean": ("bool", "_p.boolean"),
            }[kind]
        elif kind == "array":
            item, read_item = self._type(schema.get("items", {}), f"{where}[]")
            annotation, reader = f"List[{item}]", f"_p.array({read_item})"
        elif kind == "object":
            extra = schema.get("additionalProperties")
            if not isinstance(extra, dict) or "properties" in schema:
                raise SpecError(f"{where}: an inline object; make it a schema of its own")
            value, read_value = self._type(extra, f"{where}{{}}")
            annotation, reader = f"Dict[str, {value}]", f"_p.mapping({read_value})"
        else:
            raise SpecError(f"{where}: type {kind!r}")
        if nullable:
            return f"Optional[{annotation}]", f"_p.nullable({reader})"
        return annotation, reader

    # -- output ---------------------------------------------------------------

    def fields(self, schema: str) -> List[Prop]:
        klass = self.classes[schema]
        inherited = self.fields(klass.base) if klass.base else []
        names = {p.name for p in inherited}
        for p in klass.own:
            if p.name in names:
                raise SpecError(f"{schema}.{p.name} redefines a field of {klass.base}")
        return inherited + klass.own

    def ordered(self) -> List[str]:
        """Classes with their bases first, otherwise by Python name."""
        done: List[str] = []

        def visit(schema: str) -> None:
            if schema in done:
                return
            base = self.classes[schema].base
            if base is not None:
                if base not in self.classes:
                    raise SpecError(f"{schema} extends {base}, which is not an object schema")
                visit(base)
            done.append(schema)

        for schema in sorted(self.classes, key=lambda s: self.classes[s].name):
            visit(schema)
        return done

    def render(self) -> str:
        self.collect()
        out = [HEADER]
        out.append("# -- enums (closed: a value outside them is an InvalidResponseError)")
        aliases = sorted([(a, v, s) for s, (a, v) in self.enums.items()] +
                         [(a, v, None) for a, v in self.inline_enums.items()])
        for alias, values, schema in aliases:
            description = self.schemas[schema].get("description", "") if schema else self.inline_docs[alias]
            out.append("")
            out.extend(_comment(description or f"Values of {alias}.", "#: "))
            quoted = [json.dumps(v) for v in values]
            out.extend(_wrapped(f"{alias} = Literal[", quoted, "]"))
            names = _values_name(alias)
            out.extend(_wrapped(f"{names}: Tuple[{alias}, ...] = (", quoted, ")"))
            out.append(f"{_reader_name(alias)} = _p.enum({names})")
        out.append("")
        for schema in self.ordered():
            out.append(self._render_class(schema))
        return "\n".join(out).rstrip("\n") + "\n"

    def _render_class(self, schema: str) -> str:
        klass = self.classes[schema]
        base = self.classes[klass.base].name if klass.base else "Result"
        lines = ["", "@dataclass(frozen=True, kw_only=True)", f"class {klass.name}({base}):"]
        doc = klass.description.strip() or f"Schema {schema}."
        lines.append(_docstring(doc + f"\n\nSchema ``{schema}``.", "    "))
        lines.append("")
        lines.append(f'    openapi_schema: ClassVar[str] = "{schema}"')
        previous_documented = True
        for p in klass.own:
            text = p.description.strip()
            if p.deprecated and not text.lower().startswith("deprecated"):
                text = "Deprecated. " + text
            if text or previous_documented:
                lines.append("")
            if text:
                lines.extend(_comment(text, "    #: "))
            previous_documented = bool(text)
            default = "" if p.required else " = None"
            lines.append(f"    {p.name}: {p.annotation}{default}")
        lines.append("")
        lines.append("    @classmethod")
        head = f'    def from_json(cls, data: object, where: str = "{klass.name}") -> {klass.name}:'
        if len(head) > LINE:
            head = f'    def from_json(\n        cls, data: object, where: str = "{klass.name}"\n    ) -> {klass.name}:'
        lines.append(head)
        lines.append("        o = _p.obj(data, where)")
        lines.append("        return cls(")
        lines.append("            raw=o,")
        for p in self.fields(schema):
            read, reader = ("_p.required" if p.required else "_p.optional"), p.reader
            if not p.required and reader.startswith(NULLABLE) and reader.endswith(")"):
                # Absent or null: None (mypy infers the reader's type
                # better without the nullable wrapper).
                read, reader = "_p.optional_or_null", reader[len(NULLABLE):-1]
            args = f'o, "{p.name}", where, {reader}'
            line = f"            {p.name}={read}({args}),"
            if len(line) <= LINE:
                lines.append(line)
            else:
                lines.extend([f"            {p.name}={read}(", f"                {args}", "            ),"])
        lines.append("        )")
        lines.append("")
        return "\n".join(lines)


def _reader_name(alias: str) -> str:
    """``NewModelReason`` -> ``_read_new_model_reason``."""
    return "_read_" + _values_name(alias)[: -len("_VALUES")].lower()


def _wrapped(head: str, items: List[str], tail: str) -> List[str]:
    """``head`` + items + ``tail`` on one line, or one item per line when too long."""
    line = head + ", ".join(items) + tail
    if len(line) <= LINE:
        return [line]
    return [head] + [f"    {item}," for item in items] + [tail]


def _comment(text: str, prefix: str) -> List[str]:
    lines: List[str] = []
    for paragraph in text.strip().split("\n"):
        wrapped = textwrap.wrap(paragraph, width=LINE - len(prefix)) or [""]
        lines.extend((prefix + w).rstrip() for w in wrapped)
    return lines


def _docstring(text: str, indent: str) -> str:
    text = text.replace("\\", "\\\\").replace('"""', '\\"\\"\\"')
    body = "\n".join((indent + line).rstrip() for line in text.strip().split("\n"))
    return f'{indent}"""{body.lstrip()}\n{indent}"""'


def generate(spec: Dict[str, Any]) -> str:
    return Generator(spec).render()


def main(argv: Optional[List[str]] = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spec", type=Path, default=SPEC)
    parser.add_argument("--output", type=Path, default=OUTPUT)
    parser.add_argument("--check", action="store_true", help="exit 1 when the output is not up to date")
    args = parser.parse_args(argv)
    try:
        text = generate(json.loads(args.spec.read_text(encoding="utf-8")))
    except SpecError as e:
        print(f"{args.spec}: {e}", file=sys.stderr)
        return 2
    current = args.output.read_text(encoding="utf-8") if args.output.exists() else ""
    if args.check:
        if current != text:
            print(f"{args.output} is stale: run {Path(__file__).name} to regenerate it", file=sys.stderr)
            return 1
        return 0
    if current != text:
        args.output.write_text(text, encoding="utf-8")
        print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
