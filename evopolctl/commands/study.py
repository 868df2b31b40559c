"""`study [NAME]`: a study's summary, one row per point and learned variant; or the store's studies."""

from __future__ import annotations

from typing import Annotated

import typer

from evopolctl.commands.common import DbOpt, JsonOpt, OutputFormat, err, print_json, print_listing
from evopolctl.store.store import RolloutStore


def _pm(spread: dict | None, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
    """``mean +- std`` of a spread (times ``scale``), or ``-`` where there is none."""
    if spread is None:
        return "-"
    return f"{scale * spread['mean']:.{digits}f} +- {scale * spread['std']:.{digits}f}{unit}"


def study_rows(doc: dict) -> list[dict]:
    """The table of ``study NAME``: one row per point and learned variant, cells as text."""
    rows = []
    for point in doc["points"]:
        settings = {path.rsplit(".", 1)[-1]: value for path, value in point["overrides"].items()}
        constant = point.get("best_constant")
        modes = ", ".join(f"{m['frequency_hz']:.2f} {m['label']}" for m in point.get("modes", []))
        for variant, v in point.get("variants", {}).items():
            vs = v["saving_vs_best_constant"] or {}
            rows.append({
                **settings, "variant": variant, "seeds": len(v["seeds"]),
                "vs initial %": _pm(v["saving_vs_initial"], 100),
                "vs constant % (reward)": _pm(vs.get("reward"), 100),
                "(paper's signed)": _pm(vs.get("ideal"), 100),
                "(12 drives)": _pm(vs.get("all_drives"), 100),
                "peak deflection deg (constant)": f"{_pm(v['max_deflection_deg'], digits=2)}"
                                                  + (f" ({constant['max_deflection_deg']:.2f})" if constant else ""),
                "spring J/cycle (constant)": f"{_pm(v['spring_energy_per_cycle'], digits=3)}"
                                             + (f" ({constant['spring_energy_per_cycle']:.3f})" if constant else ""),
                "CoM z / x Hz": f"{_pm(v['com_dominant_hz']['vertical'], digits=2)} / "
                                f"{_pm(v['com_dominant_hz']['fore_aft'], digits=2)}",
                "modes Hz (damping < 0.3)": modes or "-",
                "unfinished runs": len(point["unfinished"]),
            })
        if not point.get("variants"):
            rows.append({**settings, "variant": "-", "unfinished runs": len(point["unfinished"])})
    return rows


def study(
    name: Annotated[str | None, typer.Argument(help="The study (compare --sweep-param ... --group NAME) [default: list the studies].")] = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """A study's result per point: saving vs the initial gait and vs the same robot's best constant
    height (three energy metrics), spring deflection and energy, the learned CoM's dominant
    frequencies against the robot's modes (docs/study.md). Without NAME: the store's studies."""
    from evopolctl.study import list_studies, summarize_study

    with RolloutStore(db, create=False) as store:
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
    print_listing(rows, [(c, lambda d, c=c: d.get(c)) for c in columns], OutputFormat.TABLE)
    err.print("mean +- std over seeds of each learned run's best rollout; (constant): the best constant height's. "
              "docs/study.md defines every column.", highlight=False)


def register(app: typer.Typer) -> None:
    app.command()(study)
