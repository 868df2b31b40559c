"""Fixed vs evolving parametrization over many seeds (the paper's Fig. 4 and 6), and baselines.

Each (variant, seed) is an ordinary run in the store, tagged with a comparison group, so the
comparison can be summarised, reported and extended from the store alone. Variants:

- ``fixed``: PoWER at ``knots_to`` knots throughout; ``evolving``: the file's own schedule;
- ``cma``: CMA-ES (:mod:`evopolctl.learners.cmaes`) on the same policy at ``knots_to`` knots,
  with the same budget (n_iter + 1 rollouts, the first the initial policy, the last the best);
- ``sweep``: one run (not per seed: it is deterministic) of constant policies at
  ``sweep_points`` evenly spaced values in [0, 1]. For walking, the best constant height:
  what a learned gait must beat to show that *varying* the height saves energy.

"Sweep" means that baseline here and everywhere inside evopolctl (the variant, ``sweep_points``,
:mod:`evopolctl.learners.sweep`). The settings ``compare --sweep-param`` varies over a study's
points are its *swept settings* (:data:`SweptSetting`; the API keeps the argument name
``sweep_params``), and the resonance test's force is a *chirp* (:mod:`evopolctl.sim.resonance`).
"""

from __future__ import annotations

import itertools
import math
import time
import tomllib
from datetime import datetime, timezone
from typing import Any, Callable

from evopolctl.config import Experiment
from evopolctl.errors import BadInput
from evopolctl.groups import DEFAULT_VARIANTS, VARIANTS, summarize
from evopolctl.learners.factory import SWEEP_POINTS
from evopolctl.loop import RolloutEvent, check_knots, learn, planned_rollouts, start_run
from evopolctl.runs import setting_table, variant_experiment, with_overrides
from evopolctl.store.domain import RunInfo, RunStatus
from evopolctl.store.errors import DuplicateRunName, RunLeased
from evopolctl.store.store import RolloutStore
from evopolctl.tasks import Task, make_task
from evopolctl.tasks.user import check_source
from evopolctl.workers import Backend, check_pool_args, learn_runs, make_pool, warm

#: Most points (combinations of swept values) of one study.
MAX_STUDY_POINTS = 1_000


def run_name(group: str, variant: str, seed: int) -> str:
    """The name of a comparison's run: what finds it again when the comparison is continued."""
    return f"{group}-{variant}-s{seed}"


def default_group(store: RolloutStore, experiment: Experiment, *, study: bool, now: datetime | None = None) -> str:
    """The name of a new comparison group (or study) that is not given one: the experiment's
    name (else its task), ``study`` for a study, and the UTC minute, ``walking-sim-2026-12-17-1714``;
    ``-2``, ``-3`` ... where the store has a group (or a study's point group) of that name."""
    moment = (now or datetime.now(timezone.utc)).strftime("%Y-%m-%d-%H%M")
    stem = "-".join([experiment.name or experiment.task.kind, *(["study"] if study else []), moment])
    taken = set(store.groups())

    def free(name: str) -> bool:
        return name not in taken and not any(g.startswith(f"{name}:") for g in taken)

    return next(c for c in itertools.chain([stem], (f"{stem}-{k}" for k in itertools.count(2))) if free(c))


#: A setting swept by a study, and its values: ``("task.sim.spring_stiffness", [156.0, 1000.0])``.
SweptSetting = tuple[str, list[Any]]


def parse_swept_setting(text: str, experiment: Experiment) -> SweptSetting:
    """``PATH=V1,V2,...`` as given to ``compare --sweep-param``: the dotted path into the
    experiment (``sim.`` and ``gait.`` stand for the task's tables) and its values, each read as
    a TOML value (numbers, true/false, quoted strings; a bare word is a string).

    Raises
    ------
    BadInput
        No ``=``, no values, a repeated value, or a path that names no setting of the experiment.
    """
    path, sep, raw = text.partition("=")
    path = path.strip()
    if not sep or not path or not raw.strip():
        raise BadInput(f"--sweep-param {text!r}: expected PATH=V1,V2,... (e.g. sim.spring_stiffness=156,1000,5000)")
    doc = experiment.model_dump(mode="json")
    if path.split(".")[0] not in doc and isinstance(doc.get("task"), dict) and path.split(".")[0] in doc["task"]:
        path = f"task.{path}"
    values = [_toml_value(v.strip()) for v in raw.split(",") if v.strip()]
    if len(set(map(repr, values))) != len(values):
        raise BadInput(f"--sweep-param {text!r}: a value is repeated")
    try:
        table, leaf = setting_table(doc, path)
        setting = not isinstance(table[leaf], dict)
    except BadInput:
        setting = False
    if not setting:
        raise BadInput(f"--sweep-param {text!r}: {path} is not a setting of the experiment")
    # the values are checked per point, together with the other swept settings
    return path, values


def _toml_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def study_points(params: list[SweptSetting]) -> list[dict[str, Any]]:
    """Every combination of the swept values, in order (the last parameter varies fastest).

    Raises
    ------
    BadInput
        More than :data:`MAX_STUDY_POINTS` combinations (counted before any is made: each is
        an experiment built and checked, and a million of them took minutes for nothing).
    """
    n = math.prod(len(values) for _, values in params)
    if n > MAX_STUDY_POINTS:
        sizes = " x ".join(str(len(values)) for _, values in params)
        raise BadInput(f"--sweep-param: {sizes} values make {n} points; a study has at most {MAX_STUDY_POINTS}")
    return [dict(zip([p for p, _ in params], combo)) for combo in itertools.product(*[v for _, v in params])]


def point_group(study: str, overrides: dict[str, Any]) -> str:
    """The comparison group of one point of a study: ``STUDY:spring_stiffness=156``."""
    return f"{study}:" + ",".join(f"{path.rsplit('.', 1)[-1]}={value}" for path, value in overrides.items())


def plan_runs(store: RolloutStore, experiment: Experiment, *, group: str, variants: tuple[str, ...], seeds: int,
              seed_base: int, source: str | None, sweep_points: int,
              task: Task | None = None, overrides: dict[str, Any] | None = None,
              study: str | None = None) -> list[tuple[str, int, RunInfo]]:
    """The comparison's runs, (variant, seed, run) in order: those the group has already, the
    others created ``pending``. Checked before any is created: a run of the group learned from
    another experiment, or from other code of its task than ``task``'s, is bad input.
    ``experiment`` has the point's ``overrides`` of ``study`` applied already."""
    jobs = [(variant, seed) for variant in variants
            for seed in range(seed_base, seed_base + (1 if variant == "sweep" else seeds))]
    existing = {run.name: run for run in store.list_runs(group=group)}
    for variant, seed in jobs:
        if task is not None:
            check_knots(variant_experiment(experiment, variant), task)
        run = existing.get(run_name(group, variant, seed))
        if run is not None and run.config_hash != variant_experiment(experiment, variant).config_hash():
            raise BadInput(f"group {group!r}: run {run.run_id} ({run.name}) was learned from another experiment; "
                           "continue the group with the file it was started from, or choose another --group")
        if run is not None:
            check_source(f"{run.run_id} ({run.name})", run.config.get("task"), task, allow_changed=False,
                         remedy="choose another --group")
    planned = []
    for variant, seed in jobs:
        name = run_name(group, variant, seed)
        try:
            run = existing.get(name) or start_run(
                store, variant_experiment(experiment, variant), seed=seed, name=name, source=source, group=group,
                variant=variant, sweep_points=sweep_points if variant == "sweep" else None, task=task,
                overrides=overrides, study=study)
        except DuplicateRunName:  # made since the group was read: another compare of the group started too
            raise _learned_elsewhere(store, group) from None
        planned.append((variant, seed, run))
    return planned


#: Seconds a comparison that finds its group being made by another process waits to learn which.
GROUP_HOLDER_WAIT_S = 5.0


def _learned_elsewhere(store: RolloutStore, group: str) -> BadInput:
    """The refusal of a comparison whose group another process is creating and learning: it
    names that process once it holds one of the group's runs (it creates them all first)."""
    deadline = time.monotonic() + GROUP_HOLDER_WAIT_S
    while True:
        runs = store.list_runs(group=group)
        holder = next((r.holder for r in runs if r.holder is not None), None)
        if holder is not None or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    who = f"pid {holder[1]} on host {holder[0]}" if holder else f"a process on host {runs[0].host}"
    return BadInput(f"group {group!r} is being learned by another process ({who}): wait for it to finish, or "
                    "continue the group with the same command once it has stopped")


def run_comparison(store: RolloutStore, experiment: Experiment, *, seeds: int, seed_base: int = 0,
                   source: str | None = None, group: str | None = None,
                   on_rollout: Callable[[str, int, RolloutEvent], None] | None = None,
                   workers: int = 1, backend: Backend = Backend.LOCAL, address: str | None = None,
                   variants: tuple[str, ...] = DEFAULT_VARIANTS, sweep_points: int = SWEEP_POINTS,
                   task: Task | None = None, swept: list[SweptSetting] | None = None,
                   on_plan: Callable[[int], None] | None = None) -> dict:
    """Learn every variant for seeds ``seed_base .. seed_base + seeds - 1``; return :func:`summarize`.

    With ``swept`` settings (``--sweep-param``) it is a study: one comparison per combination of the swept values
    (:func:`study_points`), each on the experiment with those values, in the group
    :func:`point_group` of ``group`` (the study's name); it returns
    :func:`evopolctl.study.summarize_study`.

    All runs are created first (``pending``), so their ids do not depend on the worker count;
    each is then learned through :func:`evopolctl.loop.learn`, the one learning loop. With one
    worker they are learned here, one after another; with more, each run is learned by a
    worker, which streams its steps here to be committed (this process is the store's only
    writer: :func:`evopolctl.workers.learn_runs`). ``on_rollout(variant, seed, event)``
    follows every stored rollout; ``on_plan(n)`` is told, before the first, how many rollouts
    this call will run (those of the runs a continued group has finished not among them).
    ``sweep`` has one run (seed ``seed_base``) of ``sweep_points`` rollouts.

    A ``group`` that exists is continued: its finished runs are kept, its unfinished ones
    (interrupted, pending) are resumed where they stopped, the missing ones created, so an
    interrupted comparison finishes with the same runs as an uninterrupted one.

    ``task`` (default: the experiment's) is learned by the runs done here; worker processes
    build their own from the stored experiment.
    """
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        raise BadInput(f"--variants: unknown {unknown}; choose from {', '.join(VARIANTS)}")
    if len(set(variants)) != len(variants):
        raise BadInput(f"--variants {','.join(variants)}: a variant is named twice")
    group = group or default_group(store, experiment, study=bool(swept))
    # Everything that can refuse the comparison does so before any run is created.
    check_pool_args(workers, backend, address)
    points = study_points(swept) if swept else [{}]
    # every point's experiment and task first: a bad value refuses the study before any run exists
    setups = []
    for overrides in points:
        point = with_overrides(experiment, overrides)
        setups.append((overrides, point, task if not overrides and task else make_task(point)))
    planned = []
    for overrides, point, point_task in setups:
        for variant, seed, run in plan_runs(
                store, point, group=point_group(group, overrides) if overrides else group, variants=variants,
                seeds=seeds, seed_base=seed_base, source=source, sweep_points=sweep_points, task=point_task,
                overrides=overrides or None, study=group if overrides else None):
            planned.append((variant, seed, run, point_task))
    todo = [(variant, seed, run, t) for variant, seed, run, t in planned if run.status is not RunStatus.FINISHED]
    if on_plan is not None:  # the rollouts this call will run: what a progress bar counts to
        on_plan(sum(planned_rollouts(run, t) - len(store.rollouts(run.run_id, told=True)) for _, _, run, t in todo))
    if workers == 1 and backend is Backend.LOCAL:
        for variant, seed, run, point_task in todo:
            callback = None if on_rollout is None else (lambda ev, v=variant, s=seed: on_rollout(v, s, ev))
            try:
                learn(store, run, task=point_task, on_rollout=callback)
            except RunLeased:  # another compare of the group learns it now
                raise _learned_elsewhere(store, run.group) from None
    elif todo:
        with make_pool(workers, backend, address, warm, (experiment.model_dump(mode="json"),)) as pool:
            learn_runs(store, [run for _, _, run, _ in todo], pool, None if on_rollout is None else (
                lambda run, ev: on_rollout(run.config["variant"], run.seed, ev)))
    if swept:
        from evopolctl.study import summarize_study

        return summarize_study(store, group)
    return summarize(store, group)
