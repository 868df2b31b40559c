"""``evopolctl serve``: a live, read-only dashboard over the rollout store (docs/dashboard.md).

:mod:`~evopolctl.serve.queries` reads what the pages show through the store's interface;
:mod:`~evopolctl.serve.app` is the Starlette app of pages, JSON and static files. Both need the
``serve`` extra (starlette, uvicorn, jinja2, plotly).
"""
