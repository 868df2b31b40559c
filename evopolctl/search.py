"""Runs as records, and a small filter language over them: what ``runs list --where/--sort``
and :func:`evopolctl.api.search_runs` share (as MLflow's ``search_runs(filter_string=...)``).

A filter is comparisons joined by ``and`` / ``or`` (``and`` binds tighter; parentheses group):
``energy_per_cycle < 19 and sim.spring_stiffness >= 1000``. A comparison is ``KEY OP VALUE``
with OP one of ``< <= > >= = == !=`` and VALUE a number, a quoted string or a bare word
(``status = finished``). A key is looked up, in order, among the run's fields (``status``,
``variant``, ``seed``, ``best_reward``, ``headline``, ...), the metrics of its best rollout
(``energy_per_cycle``, ``metrics.NAME``), its tags (``tags.KEY``) and its experiment's settings
(``learner.n_iter``, ``task.sim.spring_stiffness``; ``sim.`` and ``gait.`` stand for
``task.sim.`` and ``task.gait.``, as in ``--sweep-param``; ``params.PATH`` too). A run without
the key does not match. Nothing is evaluated: the text is tokenised and parsed here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

from evopolctl.errors import BadInput
from evopolctl.gcpause import paused_gc
from evopolctl.headline import Figure, Headline, headlines, headlines_of, task_figure
from evopolctl.store.domain import ListedRun, RunInfo

if TYPE_CHECKING:  # SQLAlchemy: not for Tab completion, which builds the commands that import this
    from evopolctl.store.store import RolloutStore


def run_doc(run: RunInfo, head: Headline) -> dict:
    """A run and its :class:`~evopolctl.headline.Headline` as the JSON of ``runs show``: the
    best in the task's own units first, numbers as numbers, the unit in its own field."""
    return {
        "run_id": run.run_id, "name": run.name, "task": run.task, "status": run.status.value,
        "n_rollouts": run.n_rollouts, **head.doc(), "best_reward": run.best_reward, "best_rollout": run.best_rollout,
        "resolution": run.resolution, "seed": run.seed, "config_hash": run.config_hash,
        "group": run.group, "variant": run.config.get("variant"), "study": run.config.get("study"),
        "point": run.config.get("overrides") or {}, "tags": dict(run.tags), "note": run.note,
        "source": run.config.get("source"), "task_source": run.config.get("task"),
        "task_changes": run.config.get("task_changes", []), "code_version": run.code_version, "host": run.host,
        "created_at": run.created_at, "updated_at": run.updated_at,
    }


def run_docs(store: RolloutStore, runs: Sequence[RunInfo]) -> list[dict]:
    """:func:`run_doc` of each run (the headlines read in one query)."""
    heads = headlines(store, list(runs))
    return [run_doc(run, heads[run.run_id]) for run in runs]


def listed_docs(store: RolloutStore, runs: Sequence[ListedRun]) -> list[dict]:
    """:func:`run_doc` of each listed run (the headlines from the scores listed with it)."""
    heads = headlines_of(store, runs)
    return [run_doc(listed.run, heads[listed.row.run_id]) for listed in runs]


# -- the filter language ----------------------------------------------------------------------

_TOKEN = re.compile(r"""\s*(?:(?P<op><=|>=|==|!=|<|>|=)|(?P<paren>[()])|(?P<str>'[^']*'|"[^"]*")
                        |(?P<word>[A-Za-z_][\w.\-:]*|[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?))""", re.X)
_COMPARE: dict[str, Callable[[Any, Any], bool]] = {
    "<": lambda a, b: a < b, "<=": lambda a, b: a <= b, ">": lambda a, b: a > b, ">=": lambda a, b: a >= b,
    "=": lambda a, b: a == b, "==": lambda a, b: a == b, "!=": lambda a, b: a != b,
}


@dataclass(frozen=True)
class Token:
    kind: str  # "op", "paren", "str", "word", "end"
    text: str
    at: int  # character offset in the filter, for messages


@dataclass(frozen=True)
class Comparison:
    key: str
    op: str
    value: Any

    def __call__(self, record: Record) -> bool:
        found, value = lookup(record, self.key), self.value
        if found is None:
            return False
        if isinstance(found, bool) and isinstance(value, str) and value.lower() in ("true", "false"):
            value = value.lower() == "true"
        elif isinstance(found, bool):
            found = float(found)
        if type(found) is not type(value):  # a number against text: only "not equal" holds
            return self.op == "!="
        return _COMPARE[self.op](found, value)


@dataclass(frozen=True)
class Either:
    left: Callable[[Record], bool]
    right: Callable[[Record], bool]
    both: bool  # True: and, False: or

    def __call__(self, record: Record) -> bool:
        return (self.left(record) and self.right(record)) if self.both else (self.left(record) or self.right(record))


def _tokens(text: str) -> list[Token]:
    found, at = [], 0
    while at < len(text):
        if text[at:].strip() == "":
            break
        match = _TOKEN.match(text, at)
        if match is None or match.end() == at:
            start = len(text) - len(text[at:].lstrip())
            raise BadInput(f"--where {text!r}: cannot read {text[start:start + 20]!r} (at character {start + 1}); "
                           "write comparisons KEY OP VALUE joined by and/or, e.g. 'energy_per_cycle < 19'")
        kind = match.lastgroup
        found.append(Token(kind, match.group(kind), match.start(kind)))
        at = match.end()
    return [*found, Token("end", "", len(text))]


def parse(text: str) -> Callable[[Record], bool]:
    """The predicate of a filter (module docstring); BadInput names the offending token."""
    tokens, pos = _tokens(text), 0

    def bad(token: Token, wanted: str) -> BadInput:
        seen = "the end" if token.kind == "end" else repr(token.text)
        return BadInput(f"--where {text!r}: expected {wanted} at character {token.at + 1}, got {seen}")

    def take() -> Token:
        nonlocal pos
        pos += 1
        return tokens[pos - 1]

    def joined(word: str, inner: Callable[[], Callable[[Record], bool]]) -> Callable[[Record], bool]:
        result = inner()
        while tokens[pos].kind == "word" and tokens[pos].text.lower() == word:
            take()
            result = Either(result, inner(), both=word == "and")
        return result

    def factor() -> Callable[[Record], bool]:
        token = take()
        if token.text == "(":
            inside = joined("or", lambda: joined("and", factor))
            if take().text != ")":
                raise bad(tokens[pos - 1], "')'")
            return inside
        if token.kind != "word" or token.text.lower() in ("and", "or") or _number(token.text) is not None:
            raise bad(token, "a key (a metric, a setting or a run's field)")
        op = take()
        if op.kind != "op":
            raise bad(op, "a comparison (< <= > >= = != )")
        value = take()
        if value.kind == "str":
            return Comparison(token.text, op.text, value.text[1:-1])
        if value.kind != "word" or value.text.lower() in ("and", "or"):
            raise bad(value, "a value (a number, a quoted string or a word)")
        number = _number(value.text)
        return Comparison(token.text, op.text, value.text if number is None else number)

    predicate = joined("or", lambda: joined("and", factor))
    if tokens[pos].kind != "end":
        raise bad(tokens[pos], "'and', 'or' or the end")
    return predicate


def keys_of(text: str) -> list[str]:
    """The keys a filter compares (to check each is known to some run)."""
    tokens = _tokens(text)
    return [t.text for t, after in zip(tokens, tokens[1:]) if t.kind == "word" and after.kind == "op"]


def _number(text: str) -> float | None:
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


# -- records: what a key names ----------------------------------------------------------------

#: The fields of a run's doc that its listing row holds as they are (``status`` as its text).
_ROW_FIELDS = frozenset(("run_id", "name", "task", "n_rollouts", "best_reward", "best_rollout", "group",
                         "created_at", "updated_at"))
#: The names by which a filter reads the headline's value among a doc's fields.
_HEADLINE_NAMES = ("headline", "best", "headline_value")


class Record:
    """What a filter's keys look up for one listed run (:func:`lookup`): its doc's fields (the
    headline's value as ``headline``), its best rollout's metrics, its tags and its
    experiment's settings, as ``record["fields"]``, ``["metrics"]``, ``["tags"]``,
    ``["settings"]``. Each part is read when a key first needs it, and a field from the
    cheapest source that has it (the run's row, its headline's value, else its whole doc),
    so that sorting 10 000 runs by headline decodes no config document of a built-in task.

    Parameters
    ----------
    store
        Where a run whose rollout 0 aborted finds its initial policy's figure (``doc``).
    listed
        The run, as :meth:`~evopolctl.store.store.RolloutStore.runs_with_scores` lists it.
    fields
        The names of a doc's fields with ``headline`` and ``best`` (the same for every run).
    """

    def __init__(self, store: RolloutStore, listed: ListedRun, fields: frozenset[str]) -> None:
        self.store, self.listed, self._names = store, listed, fields

    def __getitem__(self, part: str) -> Any:  # what lookup reads: "fields", "metrics", "tags", "settings"
        return getattr(self, part)

    @cached_property
    def doc(self) -> dict:
        """The run's :func:`run_doc`, what a listing shows of it."""
        return listed_docs(self.store, [self.listed])[0]

    @cached_property
    def figure(self) -> Figure:
        return task_figure(self.listed.row.task, lambda: self.listed.config)

    @property
    def fields(self) -> _Fields:  # made at each use: a cached one would point back here, a cycle
        return _Fields(self, self._names)

    @cached_property
    def metrics(self) -> Mapping[str, Any]:
        return {} if self.listed.best is None else self.listed.best.metrics

    @property
    def tags(self) -> Mapping[str, str]:
        return self.listed.tags

    @cached_property
    def settings(self) -> dict:
        return self.listed.config.get("experiment", {})

    @cached_property
    def headline_value(self) -> float | None:
        """The doc's ``headline_value`` (:func:`~evopolctl.headline.headline_of`'s best) read
        from the best rollout alone."""
        best = self.listed.best
        return None if best is None or self.listed.row.best_rollout is None else self.figure.value(best)


class _Fields:
    """A :class:`Record`'s fields: ``in`` and ``[]`` of the dict ``{**doc, "headline": value,
    "best": value}``, each value from the cheapest source that holds it."""

    def __init__(self, record: Record, names: frozenset[str]) -> None:
        self._record, self._names = record, names

    def __contains__(self, key: str) -> bool:
        return key in self._names

    def __getitem__(self, key: str) -> Any:
        row = self._record.listed.row
        if key in _HEADLINE_NAMES:
            return self._record.headline_value
        if key == "status":
            return row.status.value
        return getattr(row, key) if key in _ROW_FIELDS else self._record.doc[key]


def lookup(rec: Record, key: str) -> Any:
    """The value ``key`` names in a :class:`Record`, or None."""
    for prefix, where in (("metrics.", "metrics"), ("tags.", "tags"), ("params.", "settings")):
        if key.startswith(prefix):
            return _scalar(_setting(rec[where], key[len(prefix):]) if where == "settings" else rec[where].get(key[len(prefix):]))
    for where in ("fields", "metrics"):
        if key in rec[where]:
            return _scalar(rec[where][key])
    return _scalar(_setting(rec["settings"], key))


def _setting(doc: dict, path: str) -> Any:
    if path.startswith(("sim.", "gait.")):
        path = f"task.{path}"
    for part in path.split("."):
        if not isinstance(doc, dict) or part not in doc:
            return None
        doc = doc[part]
    return doc


def _scalar(value: Any) -> Any:
    """Numbers as floats, text as text; anything else (lists, tables) is not comparable: None."""
    if isinstance(value, bool) or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value) if math.isfinite(value) else None
    return None


# -- searching --------------------------------------------------------------------------------

def search(store: RolloutStore, runs: Sequence[ListedRun], where: str | None = None,
           sort: str | None = None) -> list[dict]:
    """The :func:`run_doc` of each of ``runs`` that ``where`` admits, in ``sort``'s order
    (:func:`matches`' docs)."""
    with paused_gc():  # thousands of docs, no cycles among them
        return [match.doc for match in matches(store, runs, where, sort)]  # a doc a key needed is built once


def matches(store: RolloutStore, runs: Sequence[ListedRun], where: str | None = None,
            sort: str | None = None) -> list[Record]:
    """The :class:`Record` of each of ``runs`` that ``where`` admits, in ``sort``'s order. Only
    what the keys of ``where`` and ``sort`` name is read of each run; a record's ``doc`` is
    built when asked for (a page asks for its own runs' alone).

    Parameters
    ----------
    runs
        The runs with their best and first rollouts' scores
        (:meth:`~evopolctl.store.store.RolloutStore.runs_with_scores`): their headlines and
        best metrics are read from these, not from the store run by run.
    where
        A filter (module docstring); None admits every run.
    sort
        A key, optionally followed by ``asc`` or ``desc`` (``"energy_per_cycle desc"``);
        ``headline`` alone sorts best first (lower first where lower is better). Runs without
        the key come last. None keeps the store's order (oldest first).

    Raises
    ------
    BadInput
        A filter that does not parse, or a key (in ``where`` or ``sort``) that no listed run has.
    """
    predicate = None if where is None else parse(where)
    key, descending = _sort_key(sort)
    with paused_gc():  # thousands of records, no cycles among them
        # every doc has the same fields: the first run's names them
        names = frozenset(Record(store, runs[0], frozenset()).doc) | {"headline", "best"} if runs else frozenset()
        records = [Record(store, listed, names) for listed in runs]
        if predicate is None and key is None:
            return records
        for option, wanted in (("--where", keys_of(where) if where else []), ("--sort", [key] if key else [])):
            unknown = next((n for n in wanted if records and all(lookup(rec, n) is None for rec in records)), None)
            if unknown is not None:
                raise BadInput(f"{option} {unknown!r}: no listed run has it (a run's field, a metric of its best rollout, "
                               "tags.KEY, or a setting such as learner.n_iter, sim.spring_stiffness)")
        chosen = [rec for rec in records if predicate is None or predicate(rec)]
        if key is not None:
            if descending is None:  # headline alone: best first
                descending = bool(chosen) and not chosen[0].figure.lower_is_better
            keyed = [(lookup(rec, key), rec) for rec in chosen]
            present = sorted(((v, rec) for v, rec in keyed if v is not None), key=lambda vr: _order(vr[0]),
                             reverse=descending)
            chosen = [rec for _, rec in present] + [rec for v, rec in keyed if v is None]
        return chosen


def _sort_key(sort: str | None) -> tuple[str | None, bool | None]:
    if sort is None:
        return None, False
    words = sort.split()
    if not words or len(words) > 2 or (len(words) == 2 and words[1].lower() not in ("asc", "desc")):
        raise BadInput(f"--sort {sort!r}: give a key, optionally followed by asc or desc ('energy_per_cycle desc')")
    if len(words) == 1:
        return words[0], (None if words[0] == "headline" else False)
    return words[0], words[1].lower() == "desc"


def _order(value: Any) -> tuple[int, Any]:
    """Numbers before text, each in its own order (a mixed column still sorts)."""
    return (0, value) if isinstance(value, float) else (1, str(value))
