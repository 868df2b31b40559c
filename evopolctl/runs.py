"""Stored runs, decoded in one place: a run's config document, its versions and migrations.

A run's config (``runs.config`` in the store) is the JSON document :func:`run_config` writes:
the validated experiment, where it came from, its comparison group and variant, and versions.
The experiment files' models change (a setting is removed, a model replaces another), so a
document stored by an earlier commit is brought to today's shape by the :data:`MIGRATIONS`
here before anything reads it, as alembic brings the schema: each migration is a function of
the document, named and numbered, and the document records the version it was written at
(``doc_version``). Documents without one were written before versions were recorded (every
commit of main before this module): they go through every migration, each of which changes
only the shape it names. The store is never rewritten: a run reads the same under every
evopolctl that can read it.

Every reader of a stored experiment goes through :func:`experiment_of`; a document that no
migration makes valid is refused in one line naming the run and the field
(:class:`~evopolctl.errors.StoredRunUnreadable`), never a raw validation error.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Callable, Mapping

from pydantic import ValidationError

from evopolctl.config import Experiment, ScheduleKind, load_experiment
from evopolctl.errors import BadInput, ResumeRefused, StoredRunUnreadable
from evopolctl.kinds import TaskKind, kind_of
from evopolctl.store.domain import RunInfo, RunStatus
from evopolctl.tasks.base import Task
from evopolctl.tasks.user import source_of


def _kind(doc: Mapping[str, Any]) -> TaskKind | None:
    return kind_of(doc.get("experiment", {}).get("task", {}).get("kind"))


def _walking(doc: Mapping[str, Any]) -> bool:
    # the migrations name the shapes of one kind as it was stored then
    return doc.get("experiment", {}).get("task", {}).get("kind") == "walking"


def _model_1(doc: dict) -> dict:
    """A walking run stored without a model version was learned on model 1, whose gait had
    ``waist_above_com``; model 2 (e25e56d) puts the model's own CoM on the plan instead."""
    if not _walking(doc) or "model" in doc:
        return doc
    task = doc["experiment"]["task"]
    gait = {k: v for k, v in task.get("gait", {}).items() if k != "waist_above_com"}
    return {**doc, "model": 1, "experiment": {**doc["experiment"], "task": {**task, "gait": gait}}}


def _no_confirm(doc: dict) -> dict:
    """``task.confirm`` (runs stored before 0a447f5) is no longer a setting: on the robot the
    operator confirms every rollout unless the command line says ``--yes``."""
    task = doc.get("experiment", {}).get("task", {})
    if "confirm" not in task:
        return doc
    return {**doc, "experiment": {**doc["experiment"], "task": {k: v for k, v in task.items() if k != "confirm"}}}


@dataclass(frozen=True)
class Migration:
    """One step of a stored run document: from version ``to - 1`` to ``to``."""

    to: int
    what: str
    apply: Callable[[dict], dict]


#: The migrations of stored run documents, in order; the last one's ``to`` is what this
#: evopolctl writes (:data:`DOC_VERSION`). Add one (never edit one) when an experiment
#: setting is removed or changes its meaning, with a test in tests/eras.
MIGRATIONS = (
    Migration(1, "walking runs without a model version: model 1, without gait.waist_above_com", _model_1),
    Migration(2, "task.confirm removed (the operator confirms every robot rollout unless --yes)", _no_confirm),
)
DOC_VERSION = MIGRATIONS[-1].to


def migrate(config: Mapping[str, Any]) -> dict:
    """A stored run document in today's shape (:data:`MIGRATIONS` from its ``doc_version``;
    none recorded: 0). The argument is not changed."""
    doc, version = dict(config), config.get("doc_version", 0)
    for step in MIGRATIONS:
        if step.to > version:
            doc = step.apply(doc)
    return {**doc, "doc_version": max(version, DOC_VERSION)}


def run_config(experiment: Experiment, *, source: str | None, group: str | None = None,
               variant: str | None = None, sweep_points: int | None = None, task: Task | None = None,
               overrides: Mapping[str, Any] | None = None, study: str | None = None) -> dict:
    """What the store keeps as a run's config: the validated experiment (with ``overrides``
    applied; the overrides are kept as well, and the ``study`` they belong to) and where it came
    from (and, for a task of other code, ``task``: which entry and package version built it),
    at :data:`DOC_VERSION`."""
    doc = {"experiment": experiment.model_dump(mode="json"), "source": source, "group": group, "variant": variant,
           "doc_version": DOC_VERSION}
    if overrides:
        doc["overrides"], doc["study"] = dict(overrides), study
    model = kind_of(experiment.task.kind).model_version
    if model is not None:
        doc["model"] = model
    if sweep_points is not None:
        doc["sweep_points"] = sweep_points
    if source_of(task) is not None:
        doc["task"] = source_of(task)
    return doc


def model_version(run: RunInfo) -> int | None:
    """The version of the robot model a run was learned on (walking: COMAN's); None for a task
    kind without a model (:attr:`~evopolctl.kinds.base.TaskKind.model_version`)."""
    doc = migrate(run.config)
    kind = _kind(doc)
    # runs stored before versions were recorded were learned on model 1 (migration 1)
    return None if kind is None or kind.model_version is None else doc.get("model", 1)


def on_this_model(run: RunInfo) -> bool:
    """Whether ``run``'s robot is the one this evopolctl simulates (every run of another
    task is): only then may a report or a study compute from today's model what a run's
    rollouts did not store (its standing modes, its resonance)."""
    return model_version(run) in (None, _today(run))


def _today(run: RunInfo) -> int | None:
    """The model version this evopolctl simulates for ``run``'s task kind."""
    kind = kind_of(run.task)
    return None if kind is None else kind.model_version


def controller_of(experiment: Mapping[str, Any]) -> str | None:
    """The controller a stored (JSON) experiment document drives the MuJoCo model with (runs from
    before the setting existed had ``ideal``); None for a task without one."""
    task = experiment.get("task", {})
    kind = kind_of(task.get("kind"))
    # a kind whose table has a [sim] table (walking) drives the MuJoCo model unless it runs elsewhere
    if kind is None or "sim" not in kind.params.model_fields or task.get("executor", "mujoco") != "mujoco":
        return None
    return task.get("sim", {}).get("controller", "ideal")


def experiment_of(run: RunInfo) -> Experiment:
    """The experiment a run was started with, as stored, in today's shape (:func:`migrate`).

    Raises
    ------
    StoredRunUnreadable
        No migration makes the stored experiment valid today (the message names the run and
        each field).
    """
    try:
        return Experiment.model_validate(migrate(run.config)["experiment"])
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise StoredRunUnreadable(
            f"run {run.run_id} ({run.name}) stored an experiment this evopolctl cannot read: {problems}; "
            "read its rollouts with `evopolctl rollouts list` or `export`, or use the evopolctl that learned it "
            f"(code version {run.code_version})") from None


def setting_table(doc: dict, path: str) -> tuple[dict, str]:
    """The table of an experiment document that holds the setting at dotted ``path``, and the
    setting's key in it: ``setting_table(doc, "task.sim.kp")`` is ``(doc["task"]["sim"], "kp")``.

    Raises
    ------
    BadInput
        A part of the path is not a table, or the last part names nothing there.
    """
    *parents, leaf = path.split(".")
    table = doc
    for key in parents:
        table = table.get(key) if isinstance(table, dict) else None
        if not isinstance(table, dict):
            raise BadInput(f"{path}: {key!r} is not a table of the experiment")
    if leaf not in table:
        raise BadInput(f"{path}: the experiment has no setting {leaf!r} there")
    return table, leaf


def with_overrides(experiment: Experiment, overrides: Mapping[str, Any] | None) -> Experiment:
    """``experiment`` with settings replaced: ``{"task.sim.spring_stiffness": 1000.0, ...}``,
    dotted paths into the experiment's document, validated as a file would be.

    Raises
    ------
    BadInput
        A path that names no setting, or a value the setting does not take (naming both).
    """
    if not overrides:
        return experiment
    doc = experiment.model_dump(mode="json")
    for path, value in overrides.items():
        table, leaf = setting_table(doc, path)
        table[leaf] = value
    try:
        return Experiment.model_validate(doc)
    except ValidationError as exc:
        problems = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise BadInput(f"{', '.join(f'{k}={v!r}' for k, v in overrides.items())}: {problems}") from None


def fixed_variant(experiment: Experiment) -> Experiment:
    """The same experiment with a fixed resolution of ``knots_to`` knots (the paper's baseline)."""
    schedule = experiment.schedule.model_copy(update={"kind": ScheduleKind.FIXED})
    return experiment.model_copy(update={"schedule": schedule})


def variant_experiment(experiment: Experiment, variant: str | None) -> Experiment:
    """What a comparison's ``variant`` learns of ``experiment``: ``fixed`` at ``knots_to``
    knots throughout; every other variant (and a plain run, None) the file as it is."""
    return fixed_variant(experiment) if variant == "fixed" else experiment


def check_resumable(run: RunInfo) -> None:
    """Refuse to resume a finished run, a walking run of another version of the COMAN model, one
    whose stored experiment cannot be read, or one whose experiment file has changed since (for
    a comparison's run: the file as that run's variant reads it)."""
    if run.status is RunStatus.FINISHED:
        raise ResumeRefused(f"run {run.run_id} ({run.name}) is finished: all {run.n_rollouts} rollouts are stored")
    model, today = model_version(run), _today(run)
    if model not in (None, today):
        raise ResumeRefused(
            f"run {run.run_id} ({run.name}) was learned on version {model} of the COMAN model; this evopolctl "
            f"simulates version {today} (docs/coman-model.md, 'Model versions'), so its rollouts would not "
            "continue the same robot; start a new run with `evopolctl learn`")
    experiment_of(run)
    source = run.config.get("source")
    if source and os.path.exists(source):
        experiment = variant_experiment(with_overrides(load_experiment(source), run.config.get("overrides")),
                                        run.config.get("variant"))
        stored, now = controller_of(run.config["experiment"]), controller_of(experiment.model_dump(mode="json"))
        if stored != now:
            raise ResumeRefused(
                f"run {run.run_id} ({run.name}) ran its rollouts under controller = {stored!r}; {source} now asks "
                f"for {now!r}: a run is learned under one controller; start a new run with `evopolctl learn`")
        current = experiment.config_hash()
        if current != run.config_hash:
            raise ResumeRefused(
                f"run {run.run_id} ({run.name}) was started from {source}, which has changed since; "
                "start a new run with `evopolctl learn` or restore the file")
