"""`learn`, `resume` and `compare`: the commands that execute rollouts."""

from __future__ import annotations

import shlex
import signal
import time
from collections.abc import Iterator, Sequence
from contextlib import ExitStack, contextmanager
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from evopolctl import api, loop
from evopolctl.commands.common import (DbOpt, JsonOpt, err, print_json, resume_hint, say,
                                       store_at, with_db)
from evopolctl.commands.completion import complete_group, complete_run
from evopolctl.commands.progress import Pause, clock, every_s, progress
from evopolctl.comparison import default_group, parse_swept_setting, study_points
from evopolctl.groups import DEFAULT_VARIANTS, VARIANTS, headline_text
from evopolctl.config import MAX_SEED, MAX_SEEDS, MAX_SWEEP_POINTS, load_experiment
from evopolctl.errors import BadInput, Terminated, interrupt_exit_code
from evopolctl.headline import headline
from evopolctl.search import run_docs
from evopolctl.store.domain import RunStatus
from evopolctl.store.database import check_folder
from evopolctl.workers import Backend, WorkerLost, check_pool_args

if TYPE_CHECKING:
    from evopolctl.store.store import RolloutStore

WorkersOpt = Annotated[int, typer.Option("--workers", min=1, help="Workers that run a batch's rollouts (learn, resume) or the runs (compare) side by side; results do not depend on it.")]
BackendOpt = Annotated[Backend, typer.Option("--backend", help="Where workers run: local processes or a Ray cluster.")]
AddressOpt = Annotated[str | None, typer.Option("--address", help="Ray cluster address (--backend ray); unset: a local Ray instance.")]
RobotOpt = Annotated[str | None, typer.Option("--robot", help="tcp://HOST:PORT of COMAN's bridge: execute the walking task's rollouts on the robot.")]
YesOpt = Annotated[bool, typer.Option("--yes", help="With --robot: run every safe rollout without asking (a supervised batch). Without it the operator confirms each rollout; no answer (closed or empty input) aborts.")]
AllowChangedOpt = Annotated[bool, typer.Option("--allow-changed-task", help="Resume although the code of the run's task (its entry, package or version) changed since it started; the change is recorded in the run.")]
RolloutsOpt = Annotated[int | None, typer.Option("--rollouts", min=1, help="Stop after this many more rollouts (the run stays resumable).")]




@contextmanager
def stops_as_ctrl_c() -> Iterator[None]:
    """SIGTERM and SIGHUP stop learning as Ctrl-C does (:class:`Terminated` is a
    KeyboardInterrupt): every finished rollout stored, the run left interrupted, the resume
    hint printed. A signal that is ignored already (``nohup``) stays ignored."""
    def stop(signum: int, _frame: object) -> None:
        raise Terminated(signum)

    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGTERM, signal.SIGHUP)
                if signal.getsignal(sig) is signal.SIG_DFL}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def stopped_by(exc: KeyboardInterrupt) -> str:
    """What the message calls the stop: ``interrupted`` (Ctrl-C), ``stopped by SIGTERM``."""
    return f"stopped by {signal.Signals(exc.signum).name}" if isinstance(exc, Terminated) else "interrupted"


def warn(message: str) -> None:
    """A warning of the library (:func:`evopolctl.api.fit_workers`), printed as the CLI's."""
    say("warning", "yellow", message)


def pool_options(workers: int, backend: Backend, address: str | None) -> list[str]:
    """The worker options of a command line as given, for the next command to repeat."""
    words = [] if workers == 1 else ["--workers", str(workers)]
    words += [] if backend is Backend.LOCAL else ["--backend", backend.value]
    return words + ([] if address is None else ["--address", address])


def _operator(robot: str | None, yes: bool, pause: Pause):
    """The operator who confirms each robot rollout (printing through the command's console,
    ``pause`` stopping its bar while asking); None without a robot."""
    if robot is None:
        return None
    from evopolctl.robot.client.operator import operator_for

    return operator_for(yes, console=err, hold=pause)


def _drive(learn_it, rollouts: int | None, db: str | None, as_json: bool, backend: Backend, address: str | None,
           robot: str | None, pause: Pause) -> None:
    """Call ``learn_it`` (:func:`evopolctl.api.learn` or ``resume`` with its arguments given
    but the hooks) with a progress bar, and print its end or how to resume."""
    started = time.monotonic()
    held = []  # the run, once it exists
    again = []  # what resuming needs again: the robot (a run of executor = "robot" is refused
    # without it) and the workers (the run's results do not depend on them; its speed does)

    def start(store: RolloutStore, run, workers: int, task) -> None:
        again.extend(pool_options(workers, backend, address) + ([] if robot is None else ["--robot", robot]))
        n_total = loop.planned_rollouts(run, task)
        told = len(store.rollouts(run.run_id, told=True))  # aborted attempts are not the learner's rollouts
        next_index = [len(store.rollouts(run.run_id))]  # the store index of the rollout about to run
        pause.where = lambda: f"run {run.run_id}, rollout {next_index[0]}"
        bar = stack.enter_context(progress(min(n_total - told, rollouts or n_total), f"run {run.run_id}",
                                           lambda: headline(store, run).text(), pause))
        held.append((run, next_index, bar))

    def tick(ev: loop.RolloutEvent) -> None:
        _, next_index, bar = held[0]
        next_index[0] = ev.index + 1
        bar.advance(1, f"knots {ev.resolution}")

    def end(store: RolloutStore, finished) -> None:
        stack.close()  # the bar, before the summary
        if as_json:
            print_json(run_docs(store, [finished])[0])
        print_summary(store, finished, db, time.monotonic() - started, again)

    try:
        with stops_as_ctrl_c(), ExitStack() as stack:
            learn_it(on_start=start, on_rollout=tick, on_end=end, warn=warn)
    except KeyboardInterrupt as exc:
        if not held:
            raise
        err.print(f"{stopped_by(exc)}: run {held[0][0].run_id} is stored and resumable; resume with:\n  "
                  f"{resume_hint(held[0][0].run_id, db, again)}")
        raise typer.Exit(interrupt_exit_code(exc))
    except WorkerLost as exc:
        say("stopped", "yellow", f"{exc}; every finished rollout is stored; resume with: "
            f"{resume_hint(held[0][0].run_id, db, again)}")
        raise typer.Exit(1)
    except loop.RunAborted as exc:
        say("aborted", "red", f"{exc}\nthe rollout is stored as aborted and was not learned from; "
            f"when the fault is cleared, resume with:\n  {resume_hint(held[0][0].run_id, db, again)}")
        raise typer.Exit(1)


def print_summary(store: RolloutStore, run, db: str | None, elapsed: float, again: list[str]) -> None:
    """The end of ``learn``/``resume`` on stderr: the result in the task's units and what to do next."""
    err.print(f"run {run.run_id} ({run.name}): {run.status.value}, {run.n_rollouts} rollouts, {run.resolution} knots, "
              f"{clock(elapsed)}; {headline(store, run).text()}")
    if run.status is RunStatus.FINISHED:
        err.print(f"next: {with_db(f'evopolctl report {run.run_id}', db)}")
    else:
        err.print(f"continue with: {resume_hint(run.run_id, db, again)}")


def learn(
    file: Annotated[Path, typer.Argument(help="Experiment file (TOML).")],
    seed: Annotated[int | None, typer.Option(min=0, max=MAX_SEED, help="Seed of the run [default: the file's seed].")] = None,
    name: Annotated[str | None, typer.Option(help="Run name (unique in the store).")] = None,
    rollouts: RolloutsOpt = None,
    workers: WorkersOpt = 1,
    backend: BackendOpt = Backend.LOCAL,
    address: AddressOpt = None,
    robot: RobotOpt = None,
    yes: YesOpt = False,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Start a learning run from an experiment file and execute its rollouts."""
    every_s()  # a bad EVOPOL_PROGRESS_EVERY is refused before the run exists, not after
    pause = Pause()
    _drive(partial(api.learn, file, db=db, seed=seed, name=name, rollouts=rollouts, workers=workers, backend=backend,
                   address=address, robot=robot, operator=_operator(robot, yes, pause)), rollouts, db, as_json,
           backend, address, robot, pause)


def resume(
    run: Annotated[str, typer.Argument(help="Run id or name.", autocompletion=complete_run)],
    rollouts: RolloutsOpt = None,
    workers: WorkersOpt = 1,
    backend: BackendOpt = Backend.LOCAL,
    address: AddressOpt = None,
    robot: RobotOpt = None,
    yes: YesOpt = False,
    allow_changed_task: AllowChangedOpt = False,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Continue an interrupted run exactly where its last stored rollout left it."""
    pause = Pause()
    _drive(partial(api.resume, run, db=db, rollouts=rollouts, workers=workers, backend=backend, address=address,
                   allow_changed_task=allow_changed_task, robot=robot, operator=_operator(robot, yes, pause)),
           rollouts, db, as_json, backend, address, robot, pause)


def compare(
    file: Annotated[Path, typer.Argument(help="Experiment file (TOML).")],
    seeds: Annotated[int, typer.Option(min=1, max=MAX_SEEDS, help="Number of seeds per variant.")] = 20,
    seed_base: Annotated[int, typer.Option(min=0, max=MAX_SEED - MAX_SEEDS, help="First seed.")] = 0,
    workers: WorkersOpt = 1,
    backend: BackendOpt = Backend.LOCAL,
    address: AddressOpt = None,
    variants: Annotated[str, typer.Option(help=f"Comma-separated variants among {', '.join(VARIANTS)}: cma = CMA-ES "
                                          "at knots_to knots, same budget; sweep = one run of constant policies.")] = ",".join(DEFAULT_VARIANTS),
    sweep_points: Annotated[int, typer.Option(min=2, max=MAX_SWEEP_POINTS, help="Constant values in [0, 1] the sweep variant tries.")] = 21,
    group: Annotated[str | None, typer.Option(help="Comparison group to add the runs to [default: a new one]; with --sweep-param, the study's name.", autocompletion=complete_group)] = None,
    sweep_param: Annotated[list[str] | None, typer.Option(
        "--sweep-param", help="PATH=V1,V2,...: repeat the comparison for each value of an experiment setting (sim. and gait. "
        "stand for the task's tables, e.g. sim.spring_stiffness=156,1000,5000); repeated: every combination. A study: "
        "`evopolctl study NAME` summarises it.")] = None,
    db: DbOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Fixed (knots_to knots) vs the file's evolving schedule over many seeds (the paper's Fig. 4, 6), and baselines; with --sweep-param, a study over settings."""
    experiment = load_experiment(file)
    every_s()  # before any run exists
    swept = [parse_swept_setting(text, experiment) for text in sweep_param or []]
    chosen = tuple(v.strip() for v in variants.split(",") if v.strip())
    unknown = sorted(set(chosen) - set(VARIANTS))
    if unknown or not chosen:
        raise BadInput(f"--variants: unknown {unknown or 'empty'}; choose from {', '.join(VARIANTS)}")
    kind = "study" if swept else "compare"
    per_run = experiment.learner.n_rollouts
    sizes = {v: (sweep_points, 1) if v == "sweep" else (per_run, seeds) for v in chosen}
    n_points = len(study_points(swept)) if swept else 1
    n_runs = n_points * sum(k for _, k in sizes.values())
    check_pool_args(workers, backend, address)
    workers = api.fit_workers(workers, n_runs, "run", f"the comparison has {n_runs}", warn)
    if group is None:  # named before any work: the interrupt hint repeats it
        check_folder(db)
        with store_at(db, create=True) as store:
            group = default_group(store, experiment, study=bool(swept))
    group_name = group
    hint = compare_hint(file, group_name, seeds, seed_base, chosen, sweep_points, db, sweep_param,
                        pool_options(workers, backend, address))
    # the bar's total is set when the runs are planned: a continued group has some done already
    with progress(n_points * sum(n * k for n, k in sizes.values()), kind) as bar:
        def tick(variant: str, seed: int, ev: loop.RolloutEvent) -> None:
            bar.advance(1, f"{variant} seed {seed}")

        try:
            with stops_as_ctrl_c():
                doc = api.compare(file, db=db, seeds=seeds, seed_base=seed_base, on_rollout=tick, workers=workers,
                                  backend=backend, address=address, variants=chosen, sweep_points=sweep_points,
                                  group=group_name, sweep_params=swept, on_plan=bar.set_total)
        except KeyboardInterrupt as exc:
            err.print(f"{stopped_by(exc)}: every finished rollout is stored; continue the comparison with:\n  {hint}",
                      highlight=False)
            raise typer.Exit(interrupt_exit_code(exc))
        except WorkerLost as exc:
            say("stopped", "yellow", f"{exc}; every finished rollout is stored; continue the comparison with: {hint}")
            raise typer.Exit(1)
    if as_json:
        print_json(doc)
        return
    if swept:
        err.print(f"study {group_name}: {len(doc['points'])} points"
                  f"\nnext: {with_db(f'evopolctl study {shlex.quote(group_name)}', db)}", highlight=False)
        return
    for variant, v in doc["variants"].items():
        goal = f", goal reached in {100 * v['goal_share']:.0f} %" if "goal_share" in v else ""
        saving = (f", energy saving {100 * v['saving_mean']:.1f} +- {100 * v['saving_std']:.1f} %"
                  if "saving_mean" in v else "")
        err.print(f"{variant:9s} {headline_text(v)} over {len(v['runs'])} seeds, final reward {v['final_mean']:.4g} "
                  f"+- {v['final_std']:.4g} (knots {v['final_resolution']}){goal}{saving}")
    shown = (doc["variants"].get("evolving") or next(iter(doc["variants"].values()), {"runs": []}))["runs"]
    err.print(f"group {doc['group']}: the report of any of its runs draws the comparison"
              + (f"\nnext: {with_db(f'evopolctl report {shown[0]}', db)}" if shown else ""))


def compare_hint(file: Path, group: str, seeds: int, seed_base: int, variants: tuple[str, ...], sweep_points: int,
                 db: str | None, sweep_param: list[str] | None = None, options: Sequence[str] = ()) -> str:
    """The command that continues an interrupted comparison (the same runs, resumed), with
    ``options`` (the worker options given) and the same --db (:func:`~evopolctl.commands.common.with_db`)."""
    words = ["evopolctl", "compare", str(file), "--group", group, "--seeds", str(seeds), "--seed-base", str(seed_base),
             "--variants", ",".join(variants)]
    if "sweep" in variants:
        words += ["--sweep-points", str(sweep_points)]
    for text in sweep_param or []:
        words += ["--sweep-param", text]
    return with_db(shlex.join([*words, *options]), db)


def register(app: typer.Typer) -> None:
    app.command()(learn)
    app.command()(resume)
    app.command()(compare)
