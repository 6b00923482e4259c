"""The operator's methods against the real server: lists with their filters
and cursors, the history export and histogram, ontology versions, models,
promotion, the session and the probes."""

import json
from datetime import datetime, timedelta, timezone

import pytest

from conftest import Server
from support import KITCHEN, register_training_models
from suitgraph_client import (ActionSuitability, Client, Histogram, Model, Paginator, ProblemError,
                              Promotion, Readiness, RegisteredModel, SelectionSummary, Taxonomy)


def _loop(client, objects, robot_id="hsr-1", successes=lambda i: True):
    """One selection and report per object; the selections, in order."""
    sels = []
    for i, obj in enumerate(objects):
        sel = client.select("grasp", obj, robot_id=robot_id)
        client.report(sel, successes(i))
        sels.append(sel)
    return sels


def test_selections_with_filters_and_cursors(client):
    register_training_models(client)
    first = _loop(client, ["Orange", "Banana", "Orange"], robot_id="hsr-1")
    waiting = client.select("grasp", "Baseball", robot_id="hsr-2")

    every = client.selections(limit=1)
    assert isinstance(every, Paginator)
    pages = list(every.pages())
    assert [len(p.items) for p in pages] == [1, 1, 1, 1] and pages[-1].next_cursor is None
    ids = [s.selection_id for s in every]
    assert ids == [s.selection_id for s in first] + [waiting.selection_id], "oldest first, all pages"
    assert list(every) == list(every), "each iteration starts again from the first page"
    assert all(isinstance(s, SelectionSummary) for s in every)

    assert [s.selection_id for s in client.selections(order="desc")] == ids[::-1]
    resumed = client.selections(limit=2, cursor=client.selections(limit=2).page().next_cursor)
    assert [s.selection_id for s in resumed] == ids[2:]
    oranges = client.selections(object_class="Orange", robot_id="hsr-1")
    assert [s.selection_id for s in oranges] == [first[0].selection_id, first[2].selection_id]
    pending = list(client.selections(pending=True))
    assert [(s.selection_id, s.pending, s.robot_id) for s in pending] == [(waiting.selection_id, True, "hsr-2")]
    assert [s.selection_id for s in client.pending_selections(robot_id="hsr-2")] == [waiting.selection_id]
    assert list(client.pending_selections(robot_id="hsr-1")) == []
    done = client.get_selection(first[1].selection_id)
    assert done.raw == first[1].raw and done.object_class.name == "Banana"
    with pytest.raises(ProblemError) as e:
        client.get_selection(10_000)
    assert e.value.status == 404


def test_outcomes_with_filters_and_since(client):
    register_training_models(client)
    before = datetime.now(timezone.utc) - timedelta(minutes=1)
    _loop(client, ["Orange", "Banana", "Orange", "Strawberry"], successes=lambda i: i % 2 == 0)
    _loop(client, ["Baseball"], robot_id="hsr-2")

    records = list(client.outcomes(limit=2))
    assert len(records) == 5 and [r.outcome_id for r in records] == sorted(r.outcome_id for r in records)
    assert [r.object_class.name for r in client.outcomes(object_class="Orange")] == ["Orange", "Orange"]
    assert {r.robot_id for r in client.outcomes(robot_id="hsr-2")} == {"hsr-2"}
    by_tennis = list(client.outcomes(model_class="TennisBall"))
    assert [r.object_class.name for r in by_tennis] == ["Baseball"]
    assert len(list(client.outcomes(since=before))) == 5
    assert list(client.outcomes(since=datetime.now(timezone.utc) + timedelta(hours=1))) == []
    assert len(list(client.outcomes(since=before.isoformat().replace("+00:00", "Z"), action="grasp"))) == 5
    newest = client.outcomes(order="desc", limit=1).page()
    assert newest.items[0].object_class.name == "Baseball" and newest.next_cursor


def test_histogram_and_history_export(client):
    register_training_models(client)
    sels = _loop(client, ["Orange", "Banana", "Orange"], successes=lambda i: i != 1)

    h = client.histogram(bucket="minute", action="grasp")
    assert isinstance(h, Histogram) and h.bucket == "minute" and h.action == "grasp"
    assert sum(b.successes for b in h.buckets) == 2 and sum(b.failures for b in h.buckets) == 1
    assert len(h.buckets[0].bucket) == len("2026-12-14T17:51")
    assert client.histogram(bucket="day", action="stow").buckets == []

    rows = list(client.history())
    assert [(r["selection_id"], r["success"], r["object_class"].rsplit("#", 1)[-1]) for r in rows] == [
        (s.selection_id, i != 1, obj) for i, (s, obj) in enumerate(zip(sels, ["Orange", "Banana", "Orange"]))]
    assert all(r["decision"] == "generalised" and r["selection_t"] >= 1 for r in rows)
    assert list(client.history(action="stow")) == []

    header, *lines = client.export_history().strip().splitlines()
    assert header.split(",")[:3] == ["outcome_id", "created_at", "robot_id"] and len(lines) == 3
    jsonl = client.export_history(format="jsonl").strip().splitlines()
    assert [json.loads(line)["outcome_id"] for line in jsonl] == [r["outcome_id"] for r in rows]


def test_ontology_versions_activate(client):
    register_training_models(client)
    first = client.active_ontology()
    # The kitchen ontology lacks the models' classes: orphaning them needs
    # the confirmation.
    with pytest.raises(ProblemError) as orphaning:
        client.upload_ontology(KITCHEN.read_bytes(), "text/turtle")
    assert orphaning.value.status == 409 and orphaning.value.body["orphans"]["models"] == 5
    kitchen = client.upload_ontology(KITCHEN.read_bytes(), "text/turtle", allow_orphans=True)
    assert kitchen.active and kitchen.id != first.id and kitchen.format == "turtle"
    assert [(v.id, v.active) for v in client.ontologies()] == [(kitchen.id, True), (first.id, False)]
    back = client.activate_ontology(first.id)
    assert back.id == first.id and back.active
    assert client.active_ontology().id == first.id
    assert client.get_class("Orange").name == "Orange", "the household classes are back"
    with pytest.raises(ProblemError) as e:
        client.activate_ontology(999)
    assert e.value.status == 404


def test_models_replace_retire_list_and_promote(client):
    first = client.register_model("grasp", "Mug", name="grasp-mug-1", parameters={"v": 1})
    assert isinstance(first, RegisteredModel) and first.retired_model_id is None
    with pytest.raises(ProblemError) as taken:
        client.register_model("grasp", "Mug", name="grasp-mug-2")
    assert taken.value.status == 409
    second = client.register_model("grasp", "Mug", name="grasp-mug-2", parameters={"v": 2}, replace=True)
    assert second.retired_model_id == first.id and second.active
    assert client.get_model(first.id).retired_at is not None

    assert [m.id for m in client.models(action="grasp")] == [second.id]
    assert [m.id for m in client.models(include_retired=True)] == [first.id, second.id]
    assert [m.id for m in client.models(include_retired=True, order="desc", limit=1)] == [second.id, first.id]
    assert all(isinstance(m, Model) for m in client.models(object_class="Mug"))

    # The generalisation heuristic holds once every sibling of Mug meets tau:
    # one success each gives Beta(3, 2), mean 0.6 under the paper's posterior.
    gen = client.generalisation("grasp", "Mug")
    assert not gen.meets_tau and gen.siblings
    for sibling in gen.siblings:
        client.report_direct("grasp", sibling.object_class.iri, "Mug", True, robot_id="hsr-1")
    assert client.generalisation("grasp", "Mug").meets_tau
    promotion = client.promote_model(second.id)
    assert isinstance(promotion, Promotion) and promotion.promoted_from == second.id
    assert [p.name for p in gen.parents] == [m.object_class.name for m in promotion.models]
    assert all(m.promoted_from == second.id for m in promotion.models)
    assert promotion.generalisation.reason == "all_siblings_meet_tau"

    retired = client.retire_model(second.id)
    assert not retired.active and [m.id for m in client.models(object_class="Mug")] == []


def test_taxonomy_and_standing_per_action(client):
    register_training_models(client)
    client.register_model("stow", "Apple", name="stow-apple")
    _loop(client, ["Orange"])

    t = client.taxonomy(root="Fruit", depth=1, action="grasp")
    assert isinstance(t, Taxonomy) and t.nodes[t.root].name == "Fruit"
    children = {t.nodes[i].name: t.nodes[i] for i in t.nodes[t.root].children}
    assert children["Apple"].status is not None and children["Apple"].status.kind == "own_model"
    assert children["Orange"].status.kind in ("generalised", "undecided")
    assert t.tau == 0.6 and t.action == "grasp"
    assert client.taxonomy(depth=0).nodes[0].truncated

    per_action = client.suitability_per_action("Orange")
    assert [(s.action, s.mode) for s in per_action] == [("grasp", "default"), ("stow", "default")]
    assert all(isinstance(s, ActionSuitability) and s.object_class.name == "Orange" for s in per_action)
    grasp = per_action[0]
    assert grasp.tau == 0.6 and grasp.candidates[0].object_class.name == "Apple"
    assert grasp.candidates[0].successes == 1

    conjugate = client.set_action("stow", posterior="conjugate", alpha0=1.0, beta0=1.0)
    assert (conjugate.posterior, conjugate.alpha0, conjugate.stored) == ("conjugate", 1.0, True)
    assert client.suitability("stow", include_untried=True).objects


def test_session_probes_and_metrics(server, client):
    assert client.session().role == "admin" and not client.session().tokens_required
    assert client.health().status == "ok"
    ready = client.ready()
    assert isinstance(ready, Readiness) and ready.database and ready.classes > 100
    assert ready.ontology_id == client.active_ontology().id
    assert "suitgraph_http_requests_total" in client.metrics()


def test_a_token_is_sent_and_its_role_read():
    s = Server(["--tokens", "robot:r-secret,admin:a-secret"])
    try:
        with Client(s.base_url, token="r-secret") as robot:
            session = robot.session()
            assert (session.role, session.tokens_required) == ("robot", True)
            with pytest.raises(ProblemError) as e:
                robot.set_action("grasp", tau=0.5)
            assert e.value.status == 403
        with Client(s.base_url, token="a-secret") as admin:
            assert admin.session().role == "admin"
            assert admin.set_action("grasp", tau=0.5).tau == 0.5
        with Client(s.base_url) as nobody, pytest.raises(ProblemError) as e:
            nobody.actions()
        assert e.value.status == 401
    finally:
        s.stop()
