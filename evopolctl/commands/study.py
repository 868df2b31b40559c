"""`study [NAME]`: a study's summary, one row per point and learned variant; or the store's studies."""

from __future__ import annotations

from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, JsonOpt, OutputFormat, err, print_json, print_listing, store_at
from evopolctl.commands.completion import complete_study


def study(
    name: Annotated[str | None, typer.Argument(help="The study (compare --sweep-param ... --group NAME) [default: list the studies].",
                                               autocompletion=complete_study)] = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """A study's result per point: saving vs the initial gait and vs the same robot's best constant
    height (three energy metrics), spring deflection and energy, the learned CoM's dominant
    frequencies against the robot's modes (docs/study.md). Without NAME: the store's studies."""
    from evopolctl.study import list_studies, summarize_study
    from evopolctl.study_table import GIVES_WAY, study_rows

    with store_at(db) as store:
        if name is None:
            studies = list_studies(store)
            print_listing(studies, [("study", lambda d: d["study"]),
                                    ("swept", lambda d: "; ".join(f"{p}={','.join(map(str, v))}"
                                                                  for p, v in d["swept"].items())),
                                    ("points", lambda d: d["n_points"]),
                                    ("runs (finished)", lambda d: f"{d['n_runs']} ({d['n_finished']})")],
                          OutputFormat.JSON if as_json else OutputFormat.TABLE)
            return
        doc = summarize_study(store, name)
    if as_json:
        print_json(doc)
        return
    rows = study_rows(doc)
    columns = list(dict.fromkeys(k for row in rows for k in row))
    print_listing(rows, [(c, lambda d, c=c: d.get(c), GIVES_WAY.get(c, 0)) for c in columns], OutputFormat.TABLE)
    if any(point.get("variants") for point in doc["points"]):
        err.print("J: energy per walk cycle (the reward's metric) of the initial gait, the best constant height "
                  "and each learned run's best, mean +- std over seeds; --json has every number (the other "
                  "metrics, the springs, per seed). docs/study.md defines every column.", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(study)
