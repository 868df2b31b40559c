"""Studies: comparisons repeated over swept settings (``compare --sweep-param``), summarised.

A study's runs are ordinary comparison runs; each records the study's name (``study``) and the
settings of its point (``overrides``) in its config, and belongs to the point's comparison
group (:func:`evopolctl.comparison.point_group`).

:func:`summarize_study` gives each point's numbers as its task kind computes them
(:attr:`~evopolctl.kinds.base.TaskKind.study`; walking: :mod:`evopolctl.walking_study`, whether
learning a *varying* CoM height beats the best *constant* height of the same robot), else the
point's comparison summary; :mod:`evopolctl.study_table` puts them in a table. docs/study.md
defines every number.
"""

from __future__ import annotations

from typing import Any

from evopolctl.errors import StudyNotFound
from evopolctl.groups import group_runs, summarize
from evopolctl.kinds import kind_of, resolve
from evopolctl.store.domain import RunInfo, RunStatus
from evopolctl.store.store import RolloutStore

def study_names(store: RolloutStore) -> list[str]:
    """The studies of the store, in the order their first runs were created (read from the
    runs of the groups that can be a study's point: :func:`~evopolctl.comparison.point_group`)."""
    return list(dict.fromkeys(run.config["study"] for group in store.groups() if ":" in group
                              for run in store.list_runs(group=group)[:1] if run.config.get("study")))


def study_runs(store: RolloutStore, study: str) -> list[RunInfo]:
    """The runs of ``study``, oldest first: those of its point groups (``STUDY:...``)."""
    return [run for run in store.list_runs(group_prefix=f"{study}:") if run.config.get("study") == study]


def study_groups(store: RolloutStore, study: str) -> list[tuple[dict, str]]:
    """The points of a study in the order their runs were created: (overrides, group).

    Raises
    ------
    StudyNotFound
        No run of the store belongs to ``study``; the message names the studies there are.
    """
    seen: dict[str, dict] = {}
    for run in study_runs(store, study):
        seen.setdefault(run.group, run.config["overrides"])
    if not seen:
        names = study_names(store)
        raise StudyNotFound(f"no study {study!r} in the store; "
                            + (f"studies: {', '.join(names)}" if names else "it has no study "
                               "(`evopolctl compare FILE --sweep-param PATH=V1,V2 --group NAME` makes one)"))
    return [(overrides, group) for group, overrides in seen.items()]


def list_studies(store: RolloutStore) -> list[dict]:
    """Each study: its name, swept settings (path -> values, in order) and run counts."""
    docs = []
    for name in study_names(store):
        runs = study_runs(store, name)
        swept: dict[str, list] = {}
        for run in runs:
            for path, value in run.config["overrides"].items():
                if value not in swept.setdefault(path, []):
                    swept[path].append(value)
        docs.append({"study": name, "swept": swept, "n_points": len({run.group for run in runs}),
                     "n_runs": len(runs), "n_finished": sum(run.status is RunStatus.FINISHED for run in runs)})
    return docs


def summarize_study(store: RolloutStore, study: str) -> dict:
    """Per point of ``study``, in creation order, what it found (JSON-ready; docs/study.md).

    Every point has ``overrides`` (setting path -> value), ``group`` and ``unfinished`` (ids of
    its runs not finished: left out of every number). A walking point also has
    (:func:`evopolctl.walking_study.point_numbers`):

    - ``best_constant``: the sweep's best constant height under each metric of :data:`~evopolctl.walking_study.METRICS`
      (``energy`` J per cycle, ``rollout``, ``height_m``), and the spring deflection
      ``max_deflection_deg`` and ``spring_energy_per_cycle`` (J) of the reward's best; None
      without a finished sweep;
    - ``variants``: per learned variant, ``per_seed`` (one dict per finished run, see
      :func:`~evopolctl.walking_study.seed_summary`) and the mean and population std over seeds of each of its numbers;
    - ``modes``: the robot's lightly damped linear modes at the point's settings
      (:func:`~evopolctl.walking_study.lightly_damped_modes`); none for a study learned on another version of the model.

    Another task's point has ``comparison``: :func:`evopolctl.groups.summarize` without the
    per-rollout curves.
    """
    return {"study": study, "points": [_point(store, overrides, group) for overrides, group in study_groups(store, study)]}


def _point(store: RolloutStore, overrides: dict, group: str) -> dict:
    runs = group_runs(store, group)
    every = [run for lst in runs.values() for run in lst]
    doc: dict[str, Any] = {"overrides": overrides, "group": group,
                           "unfinished": [run.run_id for run in every if run.status is not RunStatus.FINISHED]}
    finished = {v: [run for run in lst if run.status is RunStatus.FINISHED] for v, lst in runs.items()}
    kind = kind_of(every[0].task)
    if kind is not None and kind.study is not None:  # the kind's own numbers (walking: docs/study.md)
        doc.update(resolve(kind.study)(store, finished, every[0]))
        return doc
    doc["comparison"] = {v: {k: e[k] for k in e if k not in ("mean", "std")}
                         for v, e in summarize(store, group)["variants"].items()}
    return doc
