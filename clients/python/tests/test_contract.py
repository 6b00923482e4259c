"""The client against openapi/openapi.json, without a server: the typed
results are what the generator makes of the document today, every request
the client builds is an operation of the document with the parameters and
body fields it documents, every operation has a method, and both clients
have the same methods."""

import copy
import importlib.util
import inspect
import json
import re
import sys
from pathlib import Path

import pytest

from suitgraph_client import AsyncClient, Client, InvalidResponseError, Selection, _api
from suitgraph_client._transport import Call

ROOT = Path(__file__).resolve().parents[1]
SPEC_PATH = ROOT.parents[1] / "openapi" / "openapi.json"
TYPES_PATH = ROOT / "suitgraph_client" / "types.py"


def _load_generator():
    spec = importlib.util.spec_from_file_location("generate_types", ROOT / "scripts" / "generate_types.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up
    spec.loader.exec_module(module)
    return module


gen = _load_generator()


@pytest.fixture(scope="module")
def spec():
    return json.loads(SPEC_PATH.read_text(encoding="utf-8"))


def _class_source(text, name):
    m = re.search(rf"^class {name}\(.*?(?=^@dataclass|\Z)", text, re.S | re.M)
    assert m, f"class {name} not generated"
    return m.group(0)


# -- the types follow the document --------------------------------------------------


def test_the_types_are_generated_from_the_openapi_document(spec):
    assert gen.generate(spec) == TYPES_PATH.read_text(encoding="utf-8"), (
        "suitgraph_client/types.py does not match openapi/openapi.json: "
        "run `python clients/python/scripts/generate_types.py` and commit the result"
    )


def _add(spec):
    s = spec["components"]["schemas"]["SelectionDto"]
    s["properties"]["propensity"] = {"type": "number", "format": "double"}
    s["required"].append("propensity")
    return "propensity: float"


def _remove(spec):
    s = spec["components"]["schemas"]["SelectionDto"]
    del s["properties"]["explanation"]
    s["required"].remove("explanation")
    return None


def _rename(spec):
    s = spec["components"]["schemas"]["SelectionDto"]
    s["properties"]["step"] = s["properties"].pop("next_step")
    s["required"][s["required"].index("next_step")] = "step"
    return "step: NextStep"


def _retype(spec):
    spec["components"]["schemas"]["SelectionDto"]["properties"]["t"] = {"type": "string"}
    return "t: str"


def _make_optional(spec):
    spec["components"]["schemas"]["SelectionDto"]["required"].remove("seed")
    return "seed: Optional[int] = None"


def _open_enum_value(spec):
    spec["components"]["schemas"]["Decision"]["enum"].append("deferred")
    return '"deferred"'


@pytest.mark.parametrize("change", [_add, _remove, _rename, _retype, _make_optional, _open_enum_value])
def test_a_change_of_the_api_changes_the_types(spec, change):
    """What the drift test above compares: each kind of change to the
    document makes a different types.py, with the change where it belongs."""
    before = gen.generate(spec)
    changed = copy.deepcopy(spec)
    expected = change(changed)
    after = gen.generate(changed)
    assert after != before
    selection = _class_source(after, "Selection")
    if expected is None:
        assert "explanation:" not in selection
    elif change is _open_enum_value:
        assert expected in after.split("\n@dataclass")[0]
    else:
        assert expected in selection


def test_the_generator_refuses_what_it_cannot_type(spec):
    unnamed = copy.deepcopy(spec)
    unnamed["components"]["schemas"]["SelectionDto"]["properties"]["lineage"] = {
        "$ref": "#/components/schemas/Lineage"}
    unnamed["components"]["schemas"]["Lineage"] = {"type": "object", "properties": {}}
    with pytest.raises(gen.SpecError, match="Lineage.*add it to NAMES"):
        gen.generate(unnamed)
    inline_enum = copy.deepcopy(spec)
    inline_enum["components"]["schemas"]["SelectionDto"]["properties"]["stage"] = {
        "type": "string", "enum": ["a", "b"]}
    with pytest.raises(gen.SpecError, match="inline enum"):
        gen.generate(inline_enum)
    union = copy.deepcopy(spec)
    union["components"]["schemas"]["SelectionDto"]["properties"]["t"] = {
        "oneOf": [{"type": "integer"}, {"type": "string"}]}
    with pytest.raises(gen.SpecError, match="oneOf"):
        gen.generate(union)


def test_the_check_mode_fails_on_a_stale_file(tmp_path, spec, capsys):
    stale = tmp_path / "types.py"
    stale.write_text(TYPES_PATH.read_text(encoding="utf-8").replace("seed: int", "seed: str"))
    assert gen.main(["--check", "--output", str(stale)]) == 1
    assert "stale" in capsys.readouterr().err
    stale.write_text(TYPES_PATH.read_text(encoding="utf-8"))
    assert gen.main(["--check", "--output", str(stale)]) == 0


# -- required fields are required ------------------------------------------------------


SELECTION = {
    "selection_id": 7, "action": "grasp", "mode": "default",
    "object_class": {"iri": "urn:x#Orange", "name": "Orange", "label": None},
    "decision": "generalised", "policy": "paper", "next_step": "execute", "explanation": "e", "t": 1,
    "candidates": [{
        "object_class": {"iri": "urn:x#Apple", "name": "Apple"}, "relation": "sibling", "similarity": 0.8,
        "model_id": 1, "successes": 0, "failures": 0, "alpha": 2, "beta": 2, "mean": 0.5,
        "interval": [0.1, 0.9], "sampled_mean": 0.5, "p_success": 0.5, "meets_tau": False, "prior": 1.0,
        "posterior": 1.0, "chosen": True, "excluded": False,
    }],
    "new_model_needed": False, "seed": 3, "created_at": "2026-01-01T00:00:00.000Z",
}


def _without(path):
    data = copy.deepcopy(SELECTION)
    *parents, last = path
    node = data
    for p in parents:
        node = node[p]
    del node[last]
    return data


def _with(path, value):
    data = copy.deepcopy(SELECTION)
    *parents, last = path
    node = data
    for p in parents:
        node = node[p]
    node[last] = value
    return data


def test_a_complete_answer_reads_with_its_optional_fields_none():
    sel = Selection.from_json({**SELECTION, "added_later": 1})
    assert sel.candidates[0].object_class.label is None  # absent, not required
    assert sel.model is None and sel.robot_id is None and sel.similarity_weight is None
    assert sel.candidates[0].theta is None
    assert sel.raw["added_later"] == 1 and sel["added_later"] == 1, "an undocumented field is kept"
    assert sel.candidates[0].similarity == 0.8 and isinstance(sel.candidates[0].alpha, float)


@pytest.mark.parametrize("path, where, problem", [
    (("next_step",), "Selection", "missing required field 'next_step'"),
    (("object_class", "iri"), "Selection.object_class", "missing required field 'iri'"),
    (("candidates", 0, "mean"), "Selection.candidates[0]", "missing required field 'mean'"),
])
def test_a_missing_required_field_is_an_error_that_names_it(path, where, problem):
    with pytest.raises(InvalidResponseError) as e:
        Selection.from_json(_without(path))
    assert (e.value.path, e.value.problem) == (where, problem)
    assert str(e.value) == f"{where}: {problem}"


@pytest.mark.parametrize("path, value, where, problem", [
    (("t",), None, "Selection.t", "expected an integer, got null"),
    (("t",), "1", "Selection.t", "expected an integer, got a string"),
    (("new_model_needed",), 0, "Selection.new_model_needed", "expected a boolean, got a number"),
    (("candidates", 0, "interval"), "0.1-0.9", "Selection.candidates[0].interval", "expected an array, got a string"),
    (("candidates", 0, "interval"), [0.1, None], "Selection.candidates[0].interval[1]", "expected a number, got null"),
    (("decision",), "maybe", "Selection.decision", "expected one of own_model, generalised, none, got 'maybe'"),
    (("candidates", 0, "relation"), "cousin", "Selection.candidates[0].relation",
     "expected one of ancestor, sibling, child, got 'cousin'"),
    (("model",), {"id": 1}, "Selection.model", "missing required field 'action'"),
])
def test_a_value_of_the_wrong_type_is_an_error_that_names_it(path, value, where, problem):
    with pytest.raises(InvalidResponseError) as e:
        Selection.from_json(_with(path, value))
    assert (e.value.path, e.value.problem) == (where, problem)


def test_an_answer_that_is_not_an_object_is_an_error():
    with pytest.raises(InvalidResponseError, match="Selection: expected an object, got an array"):
        Selection.from_json([])


def test_the_client_raises_it_for_a_short_answer(fake):
    import support

    support.Recorder.script = [(201, {}, json.dumps(_without(("next_step",))))]
    with pytest.raises(InvalidResponseError, match="missing required field 'next_step'"):
        Client(fake, retries=0).select("grasp", "Orange")


# -- the requests follow the document ------------------------------------------------------

# Every operation of _api with every argument it takes: what the client can send.
EXAMPLES = {
    "select": dict(action="grasp", object_class="Orange", mode="side", robot_id="hsr-1", seed=3,
                   exclude=["Apple"], idempotency_key="k-1"),
    "get_selection": dict(selection_id=4),
    "report": dict(selection=4, success=True, details={"h": 1}, robot_id="hsr-1", idempotency_key="k-2"),
    "report_direct": dict(action="grasp", object_class="Orange", model_class="Apple", success=False,
                          mode="side", robot_id="hsr-1", details=[1], idempotency_key="k-3"),
    "selections": dict(pending=True, action="grasp", mode="side", object_class="Orange", robot_id="hsr-1",
                       limit=10, cursor="MTA", order="desc"),
    "pending_selections": dict(robot_id="hsr-1"),
    "outcomes": dict(action="grasp", mode="side", object_class="Orange", model_class="Apple",
                     robot_id="hsr-1", since="2026-01-01T00:00:00Z", limit=10, cursor="MTA", order="asc"),
    "histogram": dict(bucket="hour", action="grasp", mode="side", limit=24),
    "export_history": dict(format="jsonl", action="grasp", mode="side"),
    "history": dict(action="grasp", mode="side"),
    "export_posteriors": dict(format="csv", action="grasp", mode="side"),
    "upload_ontology": dict(document="<rdf/>", content_type="text/turtle", iri_map={"urn:a": "urn:b"},
                            equivalent_classes=True),
    "preview_ontology": dict(document=b"<rdf/>", content_type="application/rdf+xml", equivalent_classes=True),
    "activate_ontology": dict(ontology_id=2),
    "ontologies": {},
    "active_ontology": {},
    "ontology_iri_map": dict(ontology_id=2, limit=5, cursor="YWJj"),
    "get_class": dict(class_ref="https://suitgraph.dev/ontologies/household#Orange"),
    "classes": dict(search="ball", limit=5, cursor="YWJj"),
    "similarity": dict(a="Apple", b="Orange"),
    "cluster": dict(object_class="Orange", action="grasp", mode="side"),
    "taxonomy": dict(root="Fruit", depth=2, action="grasp", mode="side"),
    "set_action": dict(action="grasp", alpha0=3.0, beta0=3.0, tau=0.6, samples=100, posterior="paper",
                       policy="thompson", similarity_weight=0.5),
    "actions": {},
    "get_action": dict(action="grasp"),
    "register_model": dict(action="grasp", object_class="Apple", name="m", parameters={"p": 1}, uri="file:///m",
                           mode="side", training={"executions": 3, "successes": 1}, replace=True),
    "models": dict(action="grasp", mode="side", object_class="Apple", include_retired=True, limit=5,
                   cursor="MTA", order="desc"),
    "get_model": dict(model_id=1),
    "retire_model": dict(model_id=1),
    "promote_model": dict(model_id=1),
    "suitability": dict(action="grasp", object_class="Orange", mode="side", include_untried=True),
    "suitability_of_every_action": dict(mode="side", object_class="Orange", include_untried=True),
    "suitability_per_action": dict(object_class="Orange"),
    "generalisation": dict(action="grasp", model_class="Apple", mode="side"),
    "specification": dict(action="grasp", object_class="Orange", mode="side"),
    "robots": dict(limit=50),
    "session": {},
    "health": {},
    "ready": {},
    "metrics": {},
}


def _operations():
    """The public functions of _api that describe a request."""
    out = {}
    for name, f in vars(_api).items():
        if name.startswith("_") or not inspect.isfunction(f) or f.__module__ != _api.__name__:
            continue
        if name == "method_of":
            continue
        out[name] = f
    return out


def _calls(name, args):
    built = _operations()[name](**args)
    if isinstance(built, _api.Pages):
        return [built.call(built.cursor), built.call("bmV4dA")]
    if isinstance(built, _api.Lines):
        return [built.call]
    assert isinstance(built, Call), name
    return [built]


def _resolve(spec, schema):
    while "$ref" in schema:
        schema = spec["components"]["schemas"][schema["$ref"].rsplit("/", 1)[-1]]
    return schema


def _enum(spec, schema):
    """The closed set of values of a parameter or field schema, if it has one."""
    if "oneOf" in schema:
        for member in schema["oneOf"]:
            if member != {"type": "null"}:
                return _enum(spec, member)
    return _resolve(spec, schema).get("enum")


def _operation(spec, method, path):
    matches = []
    for template, ops in spec["paths"].items():
        pattern = "^" + re.sub(r"\\\{[^}]+\\\}", "[^/]+", re.escape(template)) + "$"
        if re.match(pattern, path) and method.lower() in ops:
            matches.append((template.count("{"), template, ops[method.lower()]))
    assert matches, f"{method} {path} is not an operation of openapi.json"
    return min(matches)[1:]


def _body_schema(spec, schema):
    """The properties and required names of a request body (allOf parts merged)."""
    schema = _resolve(spec, schema)
    parts = schema.get("allOf", [schema])
    props, required, closed = {}, set(), False
    for part in parts:
        part = _resolve(spec, part)
        props.update(part.get("properties", {}))
        required.update(part.get("required", []))
        closed = closed or part.get("additionalProperties") is False
    return props, required, closed


def _returns(spec, op):
    out = set()
    for status, response in op["responses"].items():
        if not status.startswith("2"):
            continue
        for ctype, content in response.get("content", {}).items():
            schema = content["schema"]
            if "json" not in ctype:
                out.add("text")
            elif "$ref" in schema:
                name = schema["$ref"].rsplit("/", 1)[-1]
                members = spec["components"]["schemas"][name].get("oneOf")
                out.update(m["$ref"].rsplit("/", 1)[-1] for m in members) if members else out.add(name)
            elif schema.get("type") == "array":
                out.add("[" + schema["items"]["$ref"].rsplit("/", 1)[-1] + "]")
    return out


def test_every_operation_has_an_example_here():
    assert set(EXAMPLES) == set(_operations())


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_each_request_is_an_operation_of_the_document(spec, name):
    for call in _calls(name, EXAMPLES[name]):
        path = call.path
        template, op = _operation(spec, call.method, path)
        where = f"{name}: {call.method} {template}"
        params = {p["name"]: p for p in op.get("parameters", [])}
        query = {n: p for n, p in params.items() if p["in"] == "query"}
        for key, value in call.params.items():
            assert key in query, f"{where} sends the undocumented query parameter {key!r}"
            allowed = _enum(spec, query[key]["schema"])
            if allowed is not None:
                assert value in allowed, f"{where}: {key}={value!r} is not one of {allowed}"
            if query[key]["schema"].get("type") == "boolean":
                assert value in ("true", "false"), where
        for key, p in query.items():
            if p.get("required"):
                assert key in call.params, f"{where} lacks the required query parameter {key!r}"
        headers = {n for n, p in params.items() if p["in"] == "header"}
        if call.idempotency_key is not None:
            assert "Idempotency-Key" in headers, f"{where} sends a key the operation does not take"
        if call.method == "POST" and name in ("select", "report", "report_direct"):
            assert call.idempotency_key, f"{where}: a write the client retries carries a key"
        body = op.get("requestBody")
        if call.json is not None:
            assert body is not None, f"{where} sends a body the operation does not take"
            props, required, closed = _body_schema(spec, body["content"]["application/json"]["schema"])
            for key, value in call.json.items():
                if closed:
                    assert key in props, f"{where} sends the undocumented field {key!r}"
                allowed = _enum(spec, props.get(key, {}))
                if allowed is not None:
                    assert value in allowed, f"{where}: {key}={value!r} is not one of {allowed}"
            missing = required - set(call.json)
            assert not missing, f"{where} lacks the required fields {sorted(missing)}"
        elif call.content is not None:
            ctype = call.headers.get("Content-Type")
            assert body is not None and ctype in body["content"], f"{where} sends {ctype}"
        else:
            assert body is None or not body.get("required"), f"{where} sends no body"
        assert call.returns in _returns(spec, op), (
            f"{where} reads its answer as {call.returns}, the document answers {_returns(spec, op)}")


def test_every_operation_of_the_document_has_a_method(spec):
    reached = set()
    for name, args in EXAMPLES.items():
        for call in _calls(name, args):
            reached.add((call.method, _operation(spec, call.method, call.path)[0]))
    documented = {(m.upper(), path) for path, ops in spec["paths"].items() for m in ops
                  if m in ("get", "post", "put", "delete", "patch")}
    assert documented - reached == set(), "operations without a client method"


def test_both_clients_have_every_operation_with_one_signature():
    for name, operation in _operations().items():
        sync, aio = getattr(Client, name), getattr(AsyncClient, name)
        expected = list(inspect.signature(operation).parameters)
        assert list(inspect.signature(sync).parameters) == ["self", *expected], name
        assert list(inspect.signature(aio).parameters) == ["self", *expected], name
        assert sync.__doc__ == aio.__doc__ == operation.__doc__ and operation.__doc__, name
    public = {n for n in vars(Client) if not n.startswith("_")} - {"close", "base_url"}
    assert public == set(_operations())
    assert {n for n in vars(AsyncClient) if not n.startswith("_")} - {"aclose", "base_url"} == public


def test_a_one_page_list_with_more_pages_is_an_error_not_a_short_list(fake):
    import support

    support.Recorder.script = [(200, {}, '{"items": [], "next_cursor": "MTA"}')]
    with pytest.raises(InvalidResponseError, match="Page\\[ActionSettings\\].next_cursor"):
        Client(fake, retries=0).actions()


def test_the_token_is_sent_and_never_shown(fake):
    import support

    support.Recorder.script = [(200, {}, '{"tokens_required": true, "role": "robot"}')]
    c = Client(fake, token="s3cret", retries=0)
    assert c.session().role == "robot"
    assert support.Recorder.headers[-1]["Authorization"] == "Bearer s3cret"
    assert "s3cret" not in repr(c.settings)
