"""The dashboard's HTTP side, through Starlette's TestClient over real stores: the token gate,
read-only routes, the JSON API's shapes, paging and sorting, bad input, and the PostgreSQL
password kept out of every page."""

from __future__ import annotations

import html

import pytest
from starlette.testclient import TestClient

from evopolctl.search import run_doc
from evopolctl.serve.app import TOKEN_COOKIE, create_app
from evopolctl.store import RolloutStore

from .conftest import cli


@pytest.fixture
def client(function_store):
    with RolloutStore(str(function_store), create=False) as store:
        yield TestClient(create_app(store))


def test_every_request_without_the_token_is_refused(function_store):
    with RolloutStore(str(function_store), create=False) as store:
        client = TestClient(create_app(store, token="s3cret"))
        for path in ("/", "/api/runs", "/runs/1", "/api/runs/1/rollouts", "/static/plotly.min.js", "/compare?runs=1,2"):
            assert client.get(path).status_code == 401, path
            assert client.get(path, headers={"Authorization": "Bearer wrong"}).status_code == 401, path
        assert client.get("/api/runs", headers={"Authorization": "Bearer s3cret"}).status_code == 200
        opened = client.get("/?token=s3cret&sort=name")
        assert opened.status_code == 200 and client.cookies.get(TOKEN_COOKIE) == "s3cret"
        assert "s3cret" not in opened.text and "sort=name" in opened.text  # its links keep the filters, not the token
        assert client.get("/api/runs/1/rollouts").status_code == 200  # the page's polls carry the cookie
        client.cookies.clear()
        assert client.get("/api/runs/1/rollouts?token=s3cre").status_code == 401


def test_no_route_writes(client):
    for path in ("/", "/api/runs", "/runs/1", "/api/runs/1/rollouts", "/api/runs/1/rollouts/0/policy", "/compare"):
        for method in ("post", "put", "patch", "delete"):
            assert getattr(client, method)(path).status_code == 405, (method, path)


def test_the_runs_api_gives_the_runs_pages_rows_as_runs_show_does(client, function_store):
    doc = client.get("/api/runs").json()
    assert (doc["total"], doc["page"], doc["per_page"]) == (3, 1, 50)
    assert [r["run_id"] for r in doc["runs"]] == [3, 2, 1]  # newest first
    with RolloutStore(str(function_store), create=False) as store:
        from evopolctl.headline import headlines

        run = store.get_run(2)
        expected = run_doc(run, headlines(store, [run])[2])
    listed = doc["runs"][1]
    assert set(listed) == set(expected) | {"live", "duration_s"}
    assert (listed["n_rollouts"], listed["headline"], listed["headline_value"], listed["live"]) == \
        (31, "squared error", expected["headline_value"], False)
    assert listed["duration_s"] > 0 and listed["created_at"] == expected["created_at"].isoformat()


def test_the_runs_api_pages_sorts_and_filters(client):
    ids = lambda query: [r["run_id"] for r in client.get(f"/api/runs?{query}").json()["runs"]]  # noqa: E731
    assert ids("per_page=2") == [3, 2] and ids("per_page=2&page=2") == [1] and ids("per_page=2&page=3") == []
    assert ids("sort=rollouts&order=desc") == [2, 1, 3] or ids("sort=rollouts&order=desc") == [2, 3, 1]
    assert ids("sort=rollouts&order=asc")[-1] == 2 and ids("sort=id&order=asc") == [1, 2, 3]
    assert ids("sort=headline&order=asc")[0] == ids("sort=headline&order=desc")[-1]
    assert ids("tag=lab=b") == [3] and ids("task=obstacles") == [] and ids("status=finished") == [3, 2, 1]
    assert ids("where=learner.n_iter+>+25") == [2]
    assert ids("where=learner.n_iter+<+25&sort=id&order=asc") == [1, 3]
    assert client.get("/api/runs?where=learner.n_iter+<+25&per_page=1").json()["total"] == 2
    # the page's form sends its empty fields too
    assert ids("status=&task=&group=&tag=&where=learner.n_iter+<+25&sort=id&order=asc") == [1, 3]


def test_the_rollouts_api_gives_a_runs_rollouts_after_an_index(client):
    every = client.get("/api/runs/2/rollouts").json()
    assert every["index"] == list(range(31)) and len(every["reward"]) == len(every["headline"]) == 31
    assert every["resolution"][0] == 4 and every["resolution"][-1] == 30 and every["status"] == "finished"
    after = client.get("/api/runs/2/rollouts?after=27").json()
    assert after["index"] == [28, 29, 30] and after["reward"] == every["reward"][28:]
    assert client.get("/api/runs/2/rollouts?after=30").json()["index"] == []


def test_a_rollouts_policy_is_its_splines_through_its_knots(client):
    policy = client.get("/api/runs/1/rollouts/20/policy").json()
    [curve] = policy["curves"]
    assert len(curve["knots_x"]) == len(curve["knots_y"]) == client.get("/api/runs/1/rollouts").json()["resolution"][20]
    # the spline passes through its knots: its value at each knot's abscissa is the knot
    for x, y in zip(curve["knots_x"], curve["knots_y"]):
        assert curve["y"][curve["x"].index(x)] == pytest.approx(y, abs=1e-12)


def test_an_unknown_run_or_rollout_is_404_naming_it(client):
    page = client.get("/runs/999")
    assert page.status_code == 404 and "no run with id 999" in page.text
    api = client.get("/api/runs/999/rollouts")
    assert api.status_code == 404 and list(api.json()) == ["error"] and "no run with id 999" in api.json()["error"]
    missing = client.get("/api/runs/1/rollouts/50/policy")
    assert missing.status_code == 404 and "run 1 has no rollout 50; its rollouts are 0 to 20" in missing.json()["error"]
    study = client.get("/studies/none")
    assert study.status_code == 404 and "no study 'none'" in html.unescape(study.text)


def test_a_bad_filter_is_400_naming_the_token(client):
    bad = client.get("/api/runs", params={"where": "best_reward < 1 andd seed > 0"})
    assert bad.status_code == 400 and "got 'andd'" in bad.json()["error"]
    page = client.get("/", params={"where": "best_reward <"})
    assert page.status_code == 400 and "expected a value" in page.text and "got the end" in html.unescape(page.text)
    unknown = client.get("/api/runs", params={"where": "nonesuch > 1"})
    assert unknown.status_code == 400 and "'nonesuch': no listed run has it" in unknown.json()["error"]
    for query, named in (("page=0", "page='0'"), ("per_page=x", "per_page='x'"), ("status=done", "status 'done'"),
                         ("tag=novalue", "tag='novalue'")):
        bad = client.get(f"/api/runs?{query}")
        assert bad.status_code == 400 and named in bad.json()["error"], query
    assert "runs='1,x'" in html.unescape(client.get("/compare?runs=1,x").text) and client.get("/compare?runs=1,x").status_code == 400


def test_compare_lists_only_the_settings_that_differ(client):
    page = client.get("/compare?runs=1,2")
    assert page.status_code == 200
    differences = page.text.split('id="differences"')[1].split("</table>")[0]
    assert "<td>learner.n_iter</td><td>20</td><td>30</td>" in differences
    assert "learner.sigma" not in differences  # shared: not a difference


def test_the_run_page_shows_the_report_figures_and_no_other_file(function_store, tmp_path):
    cli("report", "1", "--db", str(function_store), "--out", str(tmp_path / "reports" / "1"))
    (tmp_path / "secret.png").write_bytes(b"not to be served")
    with RolloutStore(str(function_store), create=False) as store:
        client = TestClient(create_app(store, reports=tmp_path / "reports"))
        figures = sorted(p.name for p in (tmp_path / "reports" / "1").glob("*.png"))
        page = client.get("/runs/1").text
        assert figures and all(f'src="/runs/1/figures/{name}"' in page for name in figures)
        image = client.get(f"/runs/1/figures/{figures[0]}")
        assert image.status_code == 200 and image.content[:4] == b"\x89PNG"
        for name in ("..%2F..%2Fsecret.png", "index.html", "nothing.png"):
            assert client.get(f"/runs/1/figures/{name}").status_code == 404, name
        assert "Report figures" not in client.get("/runs/2").text


def test_the_postgres_password_appears_in_no_page_and_no_log(postgres_user_url, tmp_path):
    from .conftest import experiment, serving

    url, password = postgres_user_url
    url = url.render_as_string(hide_password=False)
    cli("learn", str(experiment(tmp_path, 5)), "--db", url)
    with RolloutStore(url, create=False) as store:
        run = store.get_run(1)
        client = TestClient(create_app(store))
        bodies = [client.get(path).text for path in ("/", "/api/runs", f"/runs/{run.run_id}", "/runs/999",
                                                     f"/api/runs/{run.run_id}/rollouts", "/studies/x",
                                                     f"/compare?runs={run.run_id}", "/?where=x+<")]
    assert all(password not in body for body in bodies)
    assert "***" in bodies[0] and run.name in bodies[0]
    with serving(url) as (address, lines):
        pass
    assert password not in "".join(lines) and "***" in lines[-1]
