"""A study as a table of text (``evopolctl study NAME``, a study point's report): one row per
point and variant, from :func:`evopolctl.study.summarize_study`'s document."""

from __future__ import annotations


def _pm(spread: dict | None, scale: float = 1.0, unit: str = "", digits: int = 1) -> str:
    """``mean +- std`` of a spread (times ``scale``), or ``-`` where there is none."""
    if spread is None:
        return "-"
    return f"{scale * spread['mean']:.{digits}f} +- {scale * spread['std']:.{digits}f}{unit}"


#: The columns of :func:`study_rows` that give way on a narrow terminal (highest first; the
#: others, the swept settings among them, never do: their cells wrap instead).
GIVES_WAY = {"modes Hz": 5, "CoM z Hz": 4, "deflection deg": 3, "vs initial %": 2}


def study_rows(doc: dict) -> list[dict]:
    """The table of ``study NAME``: one row per point and learned variant (of another task:
    per variant, its final reward), cells as text. The energies are the reward's metric, J per
    walk cycle: the initial gait's, the best constant height's and the learned best's; the
    other metrics, the springs' energy and every per-seed number are in the summary
    (``--json``)."""
    rows = []
    for point in doc["points"]:
        settings = {path.rsplit(".", 1)[-1]: value for path, value in point["overrides"].items()}
        constant = point.get("best_constant")
        unfinished = len(point["unfinished"]) or ""
        modes = ", ".join(f"{m['frequency_hz']:.2f} {m['label']}" for m in point.get("modes", []))
        for variant, v in point.get("variants", {}).items():
            rows.append({
                **settings, "variant": variant, "seeds": len(v["seeds"]),
                "initial J": f"{v['baseline_energy']['mean']:.2f}",
                "constant J": f"{constant['reward']['energy']:.2f}" if constant else "-",
                "learned J": _pm(v["best_energy"], digits=2),
                "vs constant %": _pm((v["saving_vs_best_constant"] or {}).get("reward"), 100),
                "vs initial %": _pm(v["saving_vs_initial"], 100),
                "deflection deg": _pm(v["max_deflection_deg"], digits=2),
                "CoM z Hz": _pm(v["com_dominant_hz"]["vertical"], digits=2),
                "modes Hz": modes or "-",
                "unfinished": unfinished,
            })
        for variant, v in point.get("comparison", {}).items():  # another task than walking
            rows.append({**settings, "variant": variant, "seeds": len(v["seeds"]),
                         "final reward": f"{v['final_mean']:.4g} +- {v['final_std']:.4g}", "unfinished": unfinished})
        if not point.get("variants") and not point.get("comparison"):
            # finished runs and no number: every learned run's rollouts failed (or there are none)
            rows.append({**settings, "variant": "(not finished)" if point["unfinished"] else "(none walked)",
                         "unfinished": unfinished})
    return rows
