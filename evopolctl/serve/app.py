"""The dashboard's routes (Starlette): pages rendered from Jinja2 templates, the JSON they poll,
and the plotly.js that ships in the plotly package. Read-only: every route is a GET.

The store is opened once per app; each request reads in its own short transactions (on SQLite
in WAL mode a reader never blocks the learn that writes, nor it the reader).
"""

from __future__ import annotations

import hmac
from importlib.resources import files
from pathlib import Path
from urllib.parse import parse_qsl, urlencode

from markupsafe import Markup

from starlette.applications import Starlette
from starlette.exceptions import HTTPException
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles
from starlette.templating import Jinja2Templates

from evopolctl.errors import BadInput, RunNotFound, StudyNotFound
from evopolctl.jsondoc import dumps
from evopolctl.serve import queries
from evopolctl.store.errors import RolloutNotFound
from evopolctl.store.store import RolloutStore

PACKAGE = files("evopolctl.serve")
#: The cookie a browser keeps the token in once it has opened a page with ``?token=``.
TOKEN_COOKIE = "evopolctl_token"
#: How often the pages poll for new rollouts, ms: the issue's 2 s, with room for the request.
POLL_MS = 1000


def create_app(store: RolloutStore, *, token: str | None = None, reports: Path = Path("reports")) -> Starlette:
    """The dashboard over ``store``.

    Parameters
    ----------
    token
        When given, every request must carry it (``?token=``, the cookie that sets, or
        ``Authorization: Bearer``); any other is refused with 401.
    reports
        The folder ``evopolctl report`` draws into (``reports/RUN``): a run's figures shown.
    """
    templates = Jinja2Templates(directory=str(PACKAGE / "templates"))
    templates.env.globals.update(store_location=store.location, poll_ms=POLL_MS)
    templates.env.filters.update(tojson_doc=_script_json, sort_link=_sort_link, page_link=_page_link,
                                 duration=_duration)

    def page(request: Request, name: str, **context) -> HTMLResponse:
        return templates.TemplateResponse(request, name, context)

    def json(doc) -> Response:
        return Response(dumps(doc), media_type="application/json")

    def runs_index(request: Request) -> Response:
        q = _runs_query(request)
        docs, total = queries.runs_page(store, q)
        context = {"runs": docs, "total": total, "q": q, "pages": max(1, -(-total // q.per_page)),
                   "query": _with(request.url.query)}  # the links and polls carry the filters, not the token
        if request.query_params.get("fragment") == "rows":  # what the page polls to refresh its table
            return page(request, "_rows.html", **context)
        return page(request, "runs.html", **context)

    def api_runs(request: Request) -> Response:
        q = _runs_query(request)
        docs, total = queries.runs_page(store, q)
        return json({"total": total, "page": q.page, "per_page": q.per_page, "runs": docs})

    def run_page(request: Request) -> Response:
        run = store.get_run(request.path_params["run_id"])
        folder = reports / str(run.run_id)
        figures = sorted(p.name for p in folder.glob("*.png")) if folder.is_dir() else []
        return page(request, "run.html", run=queries.run_summary(store, run), figures=figures)

    def api_rollouts(request: Request) -> Response:
        run = store.get_run(request.path_params["run_id"])
        return json(queries.rollout_points(store, run, after=_int(request, "after", -1, least=-1)))

    def api_policy(request: Request) -> Response:
        run = store.get_run(request.path_params["run_id"])
        return json(queries.policy_curves(run, store.rollout(run.run_id, request.path_params["index"])))

    def api_traces(request: Request) -> Response:
        run = store.get_run(request.path_params["run_id"])
        return json(queries.trace_plots(run, store.traces(run.run_id, request.path_params["index"])))

    def figure(request: Request) -> Response:
        run = store.get_run(request.path_params["run_id"])
        name = request.path_params["name"]
        path = reports / str(run.run_id) / name
        if "/" in name or not name.endswith(".png") or not path.is_file():
            raise HTTPException(404, f"run {run.run_id} has no report figure {name!r} in {reports / str(run.run_id)}")
        return FileResponse(path)

    def compare(request: Request) -> Response:
        text = request.query_params.get("runs", "")
        try:
            ids = [int(part) for part in text.split(",") if part.strip()]
        except ValueError:
            raise BadInput(f"runs={text!r}: give run ids separated by commas, e.g. runs=1,2,3") from None
        if not ids:
            raise BadInput("runs=: give run ids separated by commas, e.g. /compare?runs=1,2,3")
        return page(request, "compare.html", doc=queries.compared(store, ids))

    def study(request: Request) -> Response:
        return page(request, "study.html", doc=queries.study_view(store, request.path_params["name"]))

    def plotly_js(request: Request) -> Response:
        import plotly

        return FileResponse(Path(plotly.__file__).parent / "package_data" / "plotly.min.js",
                            media_type="text/javascript")

    def refused(status: int):
        def handler(request: Request, exc: Exception) -> Response:
            message = str(getattr(exc, "detail", None) or exc)
            if request.url.path.startswith("/api/"):
                return Response(dumps({"error": message}), status_code=status, media_type="application/json")
            return templates.TemplateResponse(request, "error.html", {"status": status, "message": message},
                                              status_code=status)
        return handler

    routes = [
        Route("/", runs_index), Route("/api/runs", api_runs),
        Route("/runs/{run_id:int}", run_page), Route("/api/runs/{run_id:int}/rollouts", api_rollouts),
        Route("/api/runs/{run_id:int}/rollouts/{index:int}/policy", api_policy),
        Route("/api/runs/{run_id:int}/rollouts/{index:int}/traces", api_traces),
        Route("/runs/{run_id:int}/figures/{name}", figure),
        Route("/compare", compare), Route("/studies/{name:path}", study),
        Route("/static/plotly.min.js", plotly_js),
        Mount("/static", StaticFiles(directory=str(PACKAGE / "static")), name="static"),
    ]
    app = Starlette(routes=routes, exception_handlers={
        RunNotFound: refused(404), RolloutNotFound: refused(404), StudyNotFound: refused(404),
        BadInput: refused(400), HTTPException: lambda r, e: refused(e.status_code)(r, e)})
    if token is not None:
        app.add_middleware(TokenGate, token=token)
    return app


class TokenGate:
    """Refuses (401) every request without the token; a page opened with ``?token=`` keeps it
    in a cookie, so its links and polls need not repeat it."""

    def __init__(self, app, token: str) -> None:
        self.app, self.token = app, token

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        request = Request(scope)
        given = (request.query_params.get("token") or request.cookies.get(TOKEN_COOKIE)
                 or request.headers.get("authorization", "").removeprefix("Bearer ").strip())
        if not given or not hmac.compare_digest(given.encode(), self.token.encode()):
            refusal = PlainTextResponse("401: this dashboard needs its token (?token=... or Authorization: Bearer ...)",
                                        status_code=401)
            return await refusal(scope, receive, send)

        async def with_cookie(message) -> None:
            if message["type"] == "http.response.start" and request.query_params.get("token"):
                message.setdefault("headers", []).append(
                    (b"set-cookie", f"{TOKEN_COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/".encode()))
            await send(message)

        await self.app(scope, receive, with_cookie)


def _script_json(doc) -> Markup:
    """JSON safe inside ``<script>`` and in HTML text: no ``<``, ``>`` or ``&`` left as such."""
    text = dumps(doc).replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")
    return Markup(text)


def _with(query: str, **changes: str) -> str:
    """``query`` (a query string) with these parameters set, the page's own and the token dropped."""
    kept = [(k, v) for k, v in parse_qsl(query, keep_blank_values=True) if k not in (*changes, "fragment", "token")]
    return urlencode(kept + list(changes.items()))


def _sort_link(query: str, key: str, q: queries.RunsQuery) -> str:
    """The runs page sorted by ``key``: descending first, a second click ascending."""
    return _with(query, sort=key, order="asc" if q.sort == key and q.descending else "desc", page="1")


def _page_link(query: str, page: int) -> str:
    return _with(query, page=str(page))


def _duration(seconds: float) -> str:
    """``1:02:03``: hours, minutes, seconds."""
    whole = int(round(seconds))
    return f"{whole // 3600}:{whole // 60 % 60:02d}:{whole % 60:02d}"


def _runs_query(request: Request) -> queries.RunsQuery:
    params = request.query_params
    tags = {}
    for tag in filter(None, params.getlist("tag")):  # the form sends an empty field as tag=
        key, sep, value = tag.partition("=")
        if not sep or not key:
            raise BadInput(f"tag={tag!r}: give KEY=VALUE")
        tags[key] = value
    return queries.RunsQuery(
        status=tuple(s for s in params.getlist("status") if s), task=params.get("task") or None,
        group=params.get("group") or None, tags=tags, where=params.get("where") or None,
        sort=params.get("sort") or "id", descending=params.get("order", "desc") != "asc",
        page=_int(request, "page", 1, least=1), per_page=min(_int(request, "per_page", 50, least=1), 500))


def _int(request: Request, name: str, default: int, least: int) -> int:
    text = request.query_params.get(name)
    if text is None or text == "":
        return default
    try:
        value = int(text)
    except ValueError:
        raise BadInput(f"{name}={text!r}: give a whole number") from None
    if value < least:
        raise BadInput(f"{name}={text!r}: give a whole number of at least {least}")
    return value
