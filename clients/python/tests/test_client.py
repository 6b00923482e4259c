"""The client against a real server (no mocks of the service)."""

import http.server
from pathlib import Path
import socket
import threading

import httpx
import pytest

from suitgraph_client import Client, ProblemError, TransportError

from support import (HH, K, KITCHEN, ONTOLOGY_JSON, SELECTION_JSON, DropFirstAnswerProxy, Recorder,
                     problem_text, register_training_models)


def test_select_execute_report_loop(client):
    register_training_models(client)
    sel = client.select("grasp", "Orange", robot_id="hsr-1", seed=7)
    assert sel.decision == "generalised"
    assert sel.model is not None
    assert sel.model.object_class.name == "Apple"
    assert sel.model.parameters == {"approach": "side"}
    assert sel.model.uri == "file:///models/grasp/Apple.gp"
    assert len(sel.candidates) == 1 and sel.candidates[0].chosen
    assert sel.new_model_needed is False
    out = client.report(sel, True, details={"grasp_height": 0.12})
    assert out.pair.successes == 1 and out.pair.failures == 0
    again = client.select("grasp", "Orange", robot_id="hsr-1")
    assert again.candidates[0].successes == 1
    assert again.t == sel.t + 1


def test_a_thompson_action_reports_its_draws(client):
    register_training_models(client)
    paper = client.select("grasp", "Orange", seed=1)
    assert paper.policy == "paper" and paper.candidates[0].theta is None
    st = client.set_action("grasp", policy="thompson", similarity_weight=1)
    assert (st.policy, st.similarity_weight) == ("thompson", 1.0)
    sel = client.select("grasp", "Orange", seed=2)
    assert (sel.policy, sel.similarity_weight) == ("thompson", 1.0)
    c = sel.candidates[0]
    assert c.chosen and c.score == pytest.approx(c.theta * c.similarity)
    # One candidate: the choice is certain, and said to be.
    assert (sel.propensity, sel.propensity_method) == (1.0, "exact")
    assert sel.t == paper.t, "thompson leaves P_t alone"
    with pytest.raises(ProblemError) as bad:
        client.set_action("grasp", policy="paper", similarity_weight=1)
    assert bad.value.status == 422 and "similarity_weight" in str(bad.value)
    assert client.get_action("grasp").policy == "thompson"


def test_own_model_and_none(client):
    register_training_models(client)
    own = client.select("grasp", "Apple")
    assert own.decision == "own_model" and own.model.object_class.name == "Apple"
    # Stow has hyperparameters but no models at all: nothing to generalise from.
    client.set_action("stow")
    none = client.select("stow", "Banana")
    assert none.decision == "none" and none.model is None and none.new_model_needed
    assert none.next_step == "learn" and none.raw["next_step"] == "learn"
    assert "learn a model for banana" in none.explanation


def test_unknown_action_is_a_typed_404_with_suggestions(client):
    register_training_models(client)
    with pytest.raises(ProblemError) as e:
        client.select("graps", "Orange")
    assert e.value.status == 404
    assert "unknown action 'graps'" in e.value.detail
    assert e.value.suggestions == ["grasp"]
    assert list(client.pending_selections()) == []  # nothing was stored


def test_unknown_class_is_a_typed_404(client):
    register_training_models(client)
    with pytest.raises(ProblemError) as e:
        client.select("grasp", "Aple")
    assert e.value.status == 404
    assert "Aple" in e.value.detail
    assert "Apple" in e.value.suggestions
    assert e.value.title


class _DropFirstResponse(httpx.HTTPTransport):
    """Sends the first outcome report, then loses its response, as flaky Wi-Fi would."""

    def __init__(self):
        super().__init__()
        self.dropped = False

    def handle_request(self, request):
        response = super().handle_request(request)
        if request.url.path.startswith("/v1/outcomes") and not self.dropped:
            self.dropped = True
            response.read()
            response.close()
            raise httpx.ReadError("connection reset after the server answered", request=request)
        return response


def test_a_retried_report_is_counted_once(server):
    adapter = _DropFirstResponse()
    with Client(server.base_url, retries=3, backoff=0.01, transport=adapter) as c:
        register_training_models(c)
        sel = c.select("grasp", "Orange", seed=1)
        out = c.report(sel, False)
        assert adapter.dropped, "the first response was lost and the report retried"
        assert out.pair.failures == 1 and out.pair.successes == 0
        stats = c.suitability("grasp", object_class="Orange")
        cand = stats["objects"][0]["candidates"][0]
        assert (cand["successes"], cand["failures"]) == (0, 1)


def test_explicit_idempotency_key_counts_once(client):
    register_training_models(client)
    sel = client.select("grasp", "Strawberry", seed=3)
    a = client.report(sel, True, idempotency_key="report-1")
    b = client.report(sel, True, idempotency_key="report-1")
    assert a.outcome_id == b.outcome_id
    assert b.pair.successes == 1


def test_dashboards_and_heuristics(client):
    register_training_models(client)
    for _ in range(8):
        sel = client.select("grasp", "Orange")
        client.report(sel, True)
    s = client.suitability("grasp", object_class="Orange")
    assert s["objects"][0]["best"]["name"] == "Apple"
    spec = client.specification("grasp", "Orange")
    assert spec["new_model_needed"] is False
    gen = client.generalisation("grasp", "Apple")
    assert gen["general"] is False  # Banana and Strawberry are untried
    assert any(cls["name"] == "Apple" for cls in client.classes(search="apple"))
    assert client.similarity("Apple", "Orange")["similarity"] == pytest.approx(0.8)


class _Flaky(http.server.BaseHTTPRequestHandler):
    failures_left = 2
    calls = 0

    def do_GET(self):
        type(self).calls += 1
        if type(self).failures_left > 0:
            type(self).failures_left -= 1
            self.send_response(503)
            self.send_header("Content-Type", "application/problem+json")
            self.end_headers()
            self.wfile.write(b'{"type":"x","title":"Service Unavailable","status":503,"detail":"busy"}')
            return
        self.send_response(200)
        self.send_header("Content-Type", "application/json")
        self.end_headers()
        self.wfile.write(ONTOLOGY_JSON.encode())

    def log_message(self, *args):
        pass


def test_5xx_is_retried_with_backoff_then_raised():
    srv = http.server.HTTPServer(("127.0.0.1", 0), _Flaky)
    threading.Thread(target=srv.serve_forever, daemon=True).start()
    try:
        base = f"http://127.0.0.1:{srv.server_address[1]}"
        assert Client(base, retries=3, backoff=0.01).active_ontology().id == 1
        assert _Flaky.calls == 3
        _Flaky.failures_left, _Flaky.calls = 5, 0
        with pytest.raises(ProblemError) as e:
            Client(base, retries=1, backoff=0.01).active_ontology()
        assert e.value.status == 503 and _Flaky.calls == 2
    finally:
        srv.shutdown()


def test_unreachable_service_raises_transport_error():
    # A listening socket that never answers: every attempt times out.
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)
    try:
        c = Client(f"http://127.0.0.1:{sock.getsockname()[1]}", timeout=0.2, retries=1, backoff=0.01)
        with pytest.raises(TransportError):
            c.active_ontology()
    finally:
        sock.close()


def test_example_grasp_loop_runs(server, client):
    import subprocess
    import sys
    from pathlib import Path

    register_training_models(client)
    example = Path(__file__).resolve().parents[1] / "examples" / "hsr_grasp_loop.py"
    run = subprocess.run(
        [sys.executable, str(example), "--url", server.base_url, "--objects", "Orange", "Aple"],
        capture_output=True, text=True, timeout=60,
    )
    assert run.returncode == 0, run.stderr
    assert "decision generalised" in run.stdout
    assert "404" in run.stdout  # the unknown class is reported, not a crash


def test_every_call_returns_a_typed_result(client):
    from suitgraph_client import (ActionSettings, ClassInfo, ClassRef, Cluster, Generalisation, Model,
                                  OntologyVersion, OutcomeRecord, RobotStats, SelectionSummary,
                                  SimilarityResult, Specification, Suitability)

    # From an empty database, as the README starts: no action is in use yet,
    # so a selection is a 404 until a model is registered.
    with pytest.raises(ProblemError) as unknown:
        client.select("grasp", "Baseball", robot_id="hsr-1")
    assert unknown.value.status == 404
    m = client.register_model("grasp", "TennisBall", name="grasp-tennis-ball", uri="file:///m.gp",
                              training={"executions": 25, "successes": 17})
    first = client.select("grasp", "WineGlass", robot_id="hsr-1")
    assert first.model is None and first.next_step == "learn"
    assert isinstance(m, Model) and m.object_class.name == "TennisBall"
    assert m.training.executions == 25 and m.training.successes == 17 and m.active
    assert m["id"] == m.id  # the 0.x dict reading still works

    sel = client.select("grasp", "Baseball", robot_id="hsr-1", seed=3)
    assert sel.decision == "generalised" and sel.next_step == "execute"
    assert sel.explanation.startswith("Tennis ball's model: sibling of baseball")
    assert sel.robot_id == "hsr-1" and sel.seed == 3
    c = sel.candidates[0]
    assert c.model_id == m.id and c.alpha == 2.0 and len(c.interval) == 2
    assert c.sampled_mean == c.p_success and c.meets_tau is False
    out = client.report(sel, False)
    # The pair posterior after one failure: Beta(2, 3), mean 0.4.
    assert out.pair.mean == pytest.approx(0.4)
    lo, hi = out.pair.interval
    assert 0 < lo < out.pair.mean < hi < 1
    assert out.success is False and out.robot_id == "hsr-1" and out.model_id == m.id
    # Below tau after a failure: still the best model, and a new one is needed.
    again = client.select("grasp", "Baseball", robot_id="hsr-1")
    assert again.model is not None and again.new_model_needed
    assert again.next_step == "execute_and_learn"

    assert isinstance(client.active_ontology(), OntologyVersion)
    versions = client.ontologies()
    assert len(versions) == 1 and versions[0].active and versions[0].classes > 100
    info = client.get_class("tennis ball")
    assert isinstance(info, ClassInfo) and info.name == "TennisBall"
    assert info.parents and info.ancestors[-1].name == "Thing" and info.label == "tennis ball"
    names = [cls.name for cls in client.classes(search="tennis")]
    assert "TennisBall" in names and all(isinstance(x, ClassRef) for x in client.classes(search="ball"))
    sim = client.similarity("Baseball", "TennisBall")
    assert isinstance(sim, SimilarityResult) and sim.depth_lcs < sim.depth_a
    cl = client.cluster("Baseball", "grasp")
    assert isinstance(cl, Cluster) and cl.candidates[0].object_class.name == "TennisBall"
    assert cl.candidates[0].failures == 1
    assert isinstance(client.get_action("grasp"), ActionSettings)
    st = client.set_action("stow", tau=0.7)
    assert st.tau == 0.7 and st.stored
    in_use = client.actions()
    assert [(a.action, a.stored, a.models) for a in in_use] == [("grasp", False, 1), ("stow", True, 0)]
    listed = list(client.models())
    assert [x.id for x in listed] == [m.id] and isinstance(listed[0], Model)
    assert client.get_model(m.id).name == "grasp-tennis-ball"
    s = client.suitability("grasp")
    assert isinstance(s, Suitability) and s.tau == 0.6
    row = next(o for o in s.objects if o.object_class.name == "Baseball")
    assert row.new_model_needed and row.candidates[0].mean == pytest.approx(0.4)
    spec = client.specification("grasp", "Baseball")
    assert isinstance(spec, Specification) and spec.new_model_needed
    assert spec.explanation.endswith("learn a model for baseball")
    assert spec.candidates[0].p_failure == pytest.approx(0.6) and spec.candidates[0].unsuitable
    gen = client.generalisation("grasp", "TennisBall")
    assert isinstance(gen, Generalisation) and gen.general is False and gen.siblings
    assert "does not generalise" in gen.explanation
    assert gen.meets_tau is False and all(s.meets_tau == (s.mean >= 0.6) for s in gen.siblings)
    assert row.meets_tau is False and row.explanation
    pending = list(client.pending_selections(robot_id="hsr-1"))
    assert [p.selection_id for p in pending] == [again.selection_id]
    assert isinstance(pending[0], SelectionSummary) and pending[0].pending
    records = list(client.outcomes())
    assert len(records) == 1 and isinstance(records[0], OutcomeRecord)
    assert records[0].model_class.name == "TennisBall" and records[0].success is False
    robots = client.robots()
    assert [(r.robot_id, r.selections, r.outcomes) for r in robots] == [("hsr-1", 3, 1)]
    assert isinstance(robots[0], RobotStats)
    every = client.suitability_of_every_action(include_untried=True)
    assert [(x.action, x.mode) for x in every] == [("grasp", "default")]
    assert isinstance(every[0], Suitability)
    assert "TennisBall" in [o.object_class.name for o in every[0].objects]
    csv_text = client.export_posteriors()
    header, *rows = csv_text.strip().splitlines()
    assert header.startswith("action,mode,object_class,model_class,successes,failures,alpha,beta")
    assert len(rows) >= 1 and all(r.startswith("grasp,default,") for r in rows)
    jsonl = client.export_posteriors(format="jsonl")
    assert len(jsonl.strip().splitlines()) == len(rows)
    retired = client.retire_model(m.id)
    assert isinstance(retired, Model) and not retired.active and retired.retired_at


def test_an_upload_with_an_iri_map_carries_experience(client):
    from suitgraph_client import IriMapApplied, IriMapping, OntologyVersion, UploadPreview

    apple = client.register_model("grasp", "Apple", name="grasp-apple")
    sel = client.select("grasp", "Banana", robot_id="hsr-1", seed=1)
    client.report(sel, True)
    document = KITCHEN.read_text()

    preview = client.preview_ontology(document, "text/turtle", iri_map={HH + "Banana": K + "Citrus"},
                                      equivalent_classes=True)
    assert isinstance(preview, UploadPreview) and isinstance(preview.iri_map, IriMapApplied)
    assert preview.iri_map.models_remapped == [apple.id] and preview.orphaned_models == []
    assert preview.iri_map.pairs_carried == 1 and preview.iri_map.outcomes_carried == 1
    assert len(client.ontologies()) == 1, "a dry run stores nothing"

    with pytest.raises(ProblemError) as bad:
        client.upload_ontology(document, "text/turtle", iri_map={HH + "Apple": K + "Nope"})
    assert bad.value.status == 422 and K + "Nope" in bad.value.detail
    assert len(client.ontologies()) == 1

    up = client.upload_ontology(document, "text/turtle", iri_map={HH + "Banana": K + "Citrus"},
                                equivalent_classes=True)
    assert isinstance(up, OntologyVersion) and up.iri_mappings == 10
    applied = up.iri_map_applied
    assert isinstance(applied, IriMapApplied)
    assert applied.entries == 10 and applied.from_equivalent_classes == 9
    assert applied.models_remapped == [apple.id] and applied.states_carried == 1
    assert all(isinstance(m, IriMapping) for m in applied.sample)
    entries = list(client.ontology_iri_map(up.id, limit=3))
    assert len(entries) == 10
    banana = next(m for m in entries if m.old_iri == HH + "Banana")
    assert (banana.new_iri, banana.origin) == (K + "Citrus", "map")
    assert client.get_model(apple.id).object_class.iri == K + "Apple"
    again = client.select("grasp", K + "Citrus", robot_id="hsr-1")
    assert again.t == sel.t + 1
    assert [(c.model_id, c.successes, c.failures) for c in again.candidates] == [(apple.id, 1, 0)]

    # A raw body with the equivalence switch as a query parameter.
    raw = client.preview_ontology(KITCHEN.read_bytes(), "text/turtle", equivalent_classes=True)
    assert raw.iri_map is not None and raw.iri_map.entries == 0


def test_a_selection_whose_answer_is_lost_is_made_once(server):
    """Issue 18's scenario: the first answer to a selection is lost between
    the server and the robot; the client's retry carries the same key, so
    the server answers the selection it stored instead of making a second
    (which would stay pending for ever while P_t's t moved twice)."""
    with Client(server.base_url) as direct:
        register_training_models(direct)
    proxy = DropFirstAnswerProxy(server.base_url)
    try:
        with Client(proxy.base_url, retries=3, backoff=0.01) as c:
            sel = c.select("grasp", "Orange", robot_id="hsr-1")  # unseeded
            assert proxy.dropped == 1, "the first answer was lost and the selection retried"
            assert sel.t == 1
            out = c.report(sel, True)
            assert out.selection_id == sel.selection_id
    finally:
        proxy.close()
    with Client(server.base_url) as direct:
        stored = list(direct.outcomes())
        assert [o.selection_id for o in stored] == [sel.selection_id]
        assert list(direct.pending_selections()) == [], "no selection was left behind"
        assert direct.select("grasp", "Orange").t == 2, "t moved once for the retried selection"
        assert len(list(direct.selections())) == 2


def test_a_keyed_write_keeps_its_key_and_honours_retry_after(fake, monkeypatch):
    slept = []
    monkeypatch.setattr("suitgraph_client.client.time.sleep", slept.append)
    Recorder.script = [
        (503, {"Retry-After": "2"}, problem_text(503, "overloaded")),
        (504, {"Retry-After": "1"}, problem_text(504, "outcome-unknown")),
        (200, {}, SELECTION_JSON),
    ]
    sel = Client(fake, retries=3, backoff=0.01).select("grasp", "O")
    assert sel.selection_id == 7
    keys = [key for (_, _, key, _) in Recorder.seen]
    assert len(keys) == 3 and keys[0] and len(set(keys)) == 1, "one key on every attempt"
    bodies = {body for (_, _, _, body) in Recorder.seen}
    assert len(bodies) == 1, "the same body on every attempt"
    # Never sooner than the server asked; the backoff alone would be ~0.01 s.
    assert slept[0] >= 2 and slept[1] >= 1, slept

    # A Retry-After past the bound waits the bound, not an hour.
    slept.clear()
    Recorder.seen = []
    Recorder.script = [(503, {"Retry-After": "3600"}, problem_text(503, "unavailable")),
                        (200, {}, SELECTION_JSON)]
    Client(fake, retries=1, backoff=0.01, max_retry_after=4).select("grasp", "O", idempotency_key="k1")
    assert slept == [4]
    assert [key for (_, _, key, _) in Recorder.seen] == ["k1", "k1"]


def test_a_write_without_a_key_is_never_retried(fake, monkeypatch):
    monkeypatch.setattr("suitgraph_client.client.time.sleep", lambda s: None)
    Recorder.script = [(504, {"Retry-After": "1"}, problem_text(504, "outcome-unknown"))]
    with pytest.raises(ProblemError) as e:
        Client(fake, retries=3, backoff=0.01).register_model("grasp", "Apple", name="m")
    assert e.value.status == 504 and e.value.outcome_unknown
    assert [(m, p, k) for (m, p, k, _) in Recorder.seen] == [("POST", "/v1/models", None)]

    Recorder.seen = []
    Recorder.script = [(503, {"Retry-After": "1"}, problem_text(503, "unavailable"))]
    with pytest.raises(ProblemError) as e:
        Client(fake, retries=3, backoff=0.01).set_action("grasp", tau=0.5)
    assert e.value.status == 503 and not e.value.outcome_unknown
    assert len(Recorder.seen) == 1

    # Reads are retried as before.
    Recorder.seen = []
    Recorder.script = [(503, {}, problem_text(503, "unavailable")), (200, {}, '{"items": []}')]
    assert Client(fake, retries=3, backoff=0.01).actions() == []
    assert len(Recorder.seen) == 2


def test_a_lost_connection_is_retried_only_for_keyed_writes(monkeypatch):
    monkeypatch.setattr("suitgraph_client.client.time.sleep", lambda s: None)
    calls = []

    def lost(request):
        calls.append((request.method, request.headers.get("Idempotency-Key")))
        raise httpx.ConnectError("connection reset", request=request)

    c = Client("http://127.0.0.1:9", retries=2, backoff=0.01, transport=httpx.MockTransport(lost))
    with pytest.raises(TransportError) as e:
        c.promote_model(3)
    assert "not retried" in str(e.value)
    assert calls == [("POST", None)]
    calls.clear()
    with pytest.raises(TransportError):
        c.report(5, True)
    assert len(calls) == 3 and len({k for _, k in calls}) == 1 and calls[0][1]


class _BreaksOff(httpx.SyncByteStream):
    def __iter__(self):
        yield b'{"outcome_id": 1}\n'
        raise httpx.ReadError("connection reset")


def test_a_history_that_breaks_off_is_a_transport_error():
    def answer(request):
        return httpx.Response(200, stream=_BreaksOff())

    rows = Client("http://127.0.0.1:9", transport=httpx.MockTransport(answer)).history()
    assert next(rows) == {"outcome_id": 1}
    with pytest.raises(TransportError, match="broke off"):
        next(rows)


def test_a_replacement_starts_from_the_prior_unless_it_carries_the_evidence(client):
    old = client.register_model("grasp", "Apple", name="v1")
    assert old.lineage == old.id
    sel = client.select("grasp", "Orange", seed=1)
    client.report(sel, False)
    new = client.register_model("grasp", "Apple", name="v2", replace=True)
    assert new.retired_model_id == old.id and new.lineage == new.id
    fresh = client.select("grasp", "Orange", seed=2)
    assert [(c.successes, c.failures) for c in fresh.candidates] == [(0, 0)]
    client.report(fresh, True)
    carried = client.register_model("grasp", "Apple", name="v3", replace=True, carry_evidence=True)
    assert carried.lineage == new.id and carried.states_reset == 0
    kept = client.select("grasp", "Orange", seed=3)
    assert [(c.successes, c.failures) for c in kept.candidates] == [(1, 0)]
    # The retired first model keeps its own record.
    gen = client.generalisation("grasp", "Apple", model_id=old.id)
    orange = next(s for s in gen.siblings if s.object_class.name == "Orange")
    assert gen.model_id == old.id and (orange.successes, orange.failures) == (0, 1)
    with pytest.raises(ProblemError) as bad:
        client.register_model("grasp", "Pear", name="p", carry_evidence=True)
    assert bad.value.status == 422 and "replace" in bad.value.detail


def test_an_upload_that_orphans_models_needs_confirmation(client):
    from suitgraph_client import Orphans

    client.register_model("grasp", "Apple", name="grasp-apple")
    tiny = (
        "@prefix owl: <http://www.w3.org/2002/07/owl#> .\n"
        "<urn:t#Thing2> a owl:Class .\n"
    )
    preview = client.preview_ontology(tiny, "text/turtle")
    assert preview.needs_confirmation and isinstance(preview.orphans, Orphans)
    assert preview.orphans.models == 1 and preview.orphans.model_examples[0].object_class == HH + "Apple"
    with pytest.raises(ProblemError) as refused:
        client.upload_ontology(tiny, "text/turtle")
    assert refused.value.status == 409 and refused.value.body["orphans"]["models"] == 1
    assert len(client.ontologies()) == 1, "nothing stored"
    up = client.upload_ontology(tiny, "text/turtle", allow_orphans=True)
    assert up.active and len(client.ontologies()) == 2
    # Back to the household ontology orphans nothing; forward again needs
    # the confirmation like the upload did.
    household = client.ontologies()[-1]
    assert client.activate_ontology(household.id).active
    with pytest.raises(ProblemError) as again:
        client.activate_ontology(up.id)
    assert again.value.status == 409
    assert client.activate_ontology(up.id, allow_orphans=True).id == up.id
