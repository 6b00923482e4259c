"""AsyncClient against the real server and against scripted fakes: the same
typed results and the same retry rules as Client."""

import asyncio

import httpx
import pytest

import support
from support import SELECTION_JSON, DropFirstAnswerProxy, problem_text, register_training_models
from suitgraph_client import (AsyncClient, AsyncPaginator, Client, Model, OutcomeRecord, ProblemError,
                              RegisteredModel, Selection, TransportError)


def run(coroutine):
    return asyncio.run(coroutine)


def test_the_robot_loop(server, client):
    register_training_models(client)

    async def loop():
        async with AsyncClient(server.base_url, timeout=10.0, retries=2, backoff=0.05) as c:
            sel = await c.select("grasp", "Orange", robot_id="hsr-1", seed=7)
            assert isinstance(sel, Selection) and sel.decision == "generalised"
            assert sel.model is not None and sel.model.object_class.name == "Apple"
            assert sel.candidates[0].chosen and sel.next_step in ("execute", "execute_and_learn")
            out = await c.report(sel, True, details={"grasp_height": 0.12})
            assert (out.pair.successes, out.pair.failures) == (1, 0)
            assert out.selection_id == sel.selection_id and out.robot_id == "hsr-1"
            again = await c.get_selection(sel.selection_id)
            assert again.raw == sel.raw, "a stored selection reads as it was answered"
            with pytest.raises(ProblemError) as e:
                await c.select("grasp", "Aple")
            assert e.value.status == 404 and "Apple" in e.value.suggestions
            return sel

    sel = run(loop())
    # What the async client did is what the blocking one sees.
    assert [o.selection_id for o in client.outcomes()] == [sel.selection_id]


def test_concurrent_selections_each_count_once(server, client):
    register_training_models(client)

    async def many():
        async with AsyncClient(server.base_url, timeout=10.0) as c:
            sels = await asyncio.gather(*(c.select("grasp", "Orange", robot_id=f"r{i}") for i in range(8)))
            outs = await asyncio.gather(*(c.report(s, i % 2 == 0) for i, s in enumerate(sels)))
            return sels, outs

    sels, outs = run(many())
    assert len({s.selection_id for s in sels}) == 8
    assert sorted(s.t for s in sels) == list(range(1, 9)), "P_t's t moved once per selection"
    assert len({o.outcome_id for o in outs}) == 8
    assert list(client.pending_selections()) == []
    assert client.select("grasp", "Orange").t == 9


def test_pages_and_cursors(server, client):
    register_training_models(client)
    for i in range(5):
        client.report(client.select("grasp", "Orange", robot_id="hsr-1"), i != 2)

    async def read():
        async with AsyncClient(server.base_url) as c:
            pager = c.outcomes(robot_id="hsr-1", limit=2)
            assert isinstance(pager, AsyncPaginator)
            pages = [p async for p in pager.pages()]
            items = [o async for o in c.outcomes(robot_id="hsr-1", limit=2)]
            newest = await c.outcomes(order="desc", limit=2).page()
            rest = await c.outcomes(order="desc", limit=2, cursor=newest.next_cursor).collect()
            return pages, items, newest, rest

    pages, items, newest, rest = run(read())
    assert [len(p.items) for p in pages] == [2, 2, 1]
    assert [p.next_cursor is None for p in pages] == [False, False, True]
    assert all(isinstance(o, OutcomeRecord) for o in items)
    ids = [o.outcome_id for o in items]
    assert ids == sorted(ids) and ids == [o.outcome_id for p in pages for o in p.items]
    assert [o.success for o in items] == [True, True, False, True, True]
    assert [o.outcome_id for o in newest.items + rest] == ids[::-1]


def test_models_ontologies_and_history(server, client):
    async def work():
        async with AsyncClient(server.base_url) as c:
            m = await c.register_model("grasp", "Apple", name="grasp-apple", training={"executions": 4, "successes": 3})
            assert isinstance(m, RegisteredModel) and isinstance(m, Model) and m.retired_model_id is None
            sel = await c.select("grasp", "Banana", robot_id="hsr-1")
            await c.report(sel, False)
            lines = [row async for row in c.history()]
            text = await c.export_history()
            listed = [x async for x in c.models()]
            versions = await c.ontologies()
            robots = await c.robots()
            session = await c.session()
            return m, sel, lines, text, listed, versions, robots, session

    m, sel, lines, text, listed, versions, robots, session = run(work())
    assert [(row["selection_id"], row["success"], row["model_id"]) for row in lines] == [
        (sel.selection_id, False, m.id)]
    assert text.splitlines()[0].startswith("outcome_id,created_at,robot_id,action")
    assert [x.id for x in listed] == [m.id] and versions[0].active
    assert [(r.robot_id, r.selections, r.outcomes) for r in robots] == [("hsr-1", 1, 1)]
    assert session.role == "admin" and session.tokens_required is False


# -- the retry rules, on scripted answers ---------------------------------------------------


@pytest.fixture
def slept(monkeypatch):
    waits = []

    async def no_wait(seconds):
        waits.append(seconds)

    monkeypatch.setattr("suitgraph_client.aio._sleep", no_wait)
    return waits


def test_a_keyed_write_keeps_its_key_and_honours_retry_after(fake, slept):
    support.Recorder.script = [
        (503, {"Retry-After": "2"}, problem_text(503, "overloaded")),
        (504, {"Retry-After": "1"}, problem_text(504, "outcome-unknown")),
        (200, {}, SELECTION_JSON),
    ]
    sel = run(AsyncClient(fake, retries=3, backoff=0.01).select("grasp", "O"))
    assert sel.selection_id == 7
    keys = [key for (_, _, key, _) in support.Recorder.seen]
    assert len(keys) == 3 and keys[0] and len(set(keys)) == 1, "one key on every attempt"
    assert len({body for (_, _, _, body) in support.Recorder.seen}) == 1
    assert slept[0] >= 2 and slept[1] >= 1, slept

    slept.clear()
    support.Recorder.seen = []
    support.Recorder.script = [(503, {"Retry-After": "3600"}, problem_text(503, "unavailable")),
                               (200, {}, SELECTION_JSON)]
    run(AsyncClient(fake, retries=1, backoff=0.01, max_retry_after=4).select("grasp", "O", idempotency_key="k1"))
    assert slept == [4], "a Retry-After past the bound waits the bound"
    assert [key for (_, _, key, _) in support.Recorder.seen] == ["k1", "k1"]


def test_retries_run_out_on_the_last_answer(fake, slept):
    support.Recorder.script = [(503, {}, problem_text(503, "unavailable"))] * 3
    with pytest.raises(ProblemError) as e:
        run(AsyncClient(fake, retries=2, backoff=0.01).report(3, True))
    assert e.value.status == 503 and len(support.Recorder.seen) == 3 and len(slept) == 2


def test_a_write_without_a_key_is_never_retried(fake, slept):
    support.Recorder.script = [(504, {"Retry-After": "1"}, problem_text(504, "outcome-unknown"))]
    with pytest.raises(ProblemError) as e:
        run(AsyncClient(fake, retries=3, backoff=0.01).register_model("grasp", "Apple", name="m"))
    assert e.value.status == 504 and e.value.outcome_unknown
    assert [(m, p, k) for (m, p, k, _) in support.Recorder.seen] == [("POST", "/v1/models", None)]
    assert slept == []

    support.Recorder.seen = []
    support.Recorder.script = [(503, {}, problem_text(503, "unavailable")), (200, {}, '{"items": []}')]
    assert run(AsyncClient(fake, retries=3, backoff=0.01).actions()) == [], "reads are retried"
    assert len(support.Recorder.seen) == 2


def test_a_lost_connection_is_retried_only_for_keyed_writes(slept):
    calls = []

    async def lost(request):
        calls.append((request.method, request.headers.get("Idempotency-Key")))
        raise httpx.ConnectError("connection reset", request=request)

    c = AsyncClient("http://127.0.0.1:9", retries=2, backoff=0.01, transport=httpx.MockTransport(lost))
    with pytest.raises(TransportError) as e:
        run(c.promote_model(3))
    assert "not retried" in str(e.value) and calls == [("POST", None)]
    calls.clear()
    with pytest.raises(TransportError) as e:
        run(c.report(5, True))
    assert "after 3 attempt(s)" in str(e.value)
    assert len(calls) == 3 and len({k for _, k in calls}) == 1 and calls[0][1]


def test_a_selection_whose_answer_is_lost_is_made_once(server):
    with Client(server.base_url) as direct:
        register_training_models(direct)
    proxy = DropFirstAnswerProxy(server.base_url)
    try:
        async def through_the_proxy():
            async with AsyncClient(proxy.base_url, retries=3, backoff=0.01) as c:
                return await c.select("grasp", "Orange", robot_id="hsr-1")

        sel = run(through_the_proxy())
        assert proxy.dropped == 1, "the first answer was lost and the selection retried"
        assert sel.t == 1
    finally:
        proxy.close()
    with Client(server.base_url) as direct:
        assert [s.selection_id for s in direct.selections()] == [sel.selection_id]
        assert direct.select("grasp", "Orange").t == 2, "t moved once for the retried selection"


class _BreaksOff(httpx.AsyncByteStream):
    async def __aiter__(self):
        yield b'{"outcome_id": 1}\n'
        raise httpx.ReadError("connection reset")


def test_a_history_that_breaks_off_is_a_transport_error():
    async def answer(request):
        return httpx.Response(200, stream=_BreaksOff())

    async def read():
        rows = []
        with pytest.raises(TransportError, match="broke off"):
            async for row in AsyncClient("http://127.0.0.1:9", transport=httpx.MockTransport(answer)).history():
                rows.append(row)
        return rows

    assert run(read()) == [{"outcome_id": 1}]
