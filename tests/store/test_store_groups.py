"""Groups have one source of truth, the indexed ``group_name`` column: the store's queries by
group, group-name prefix and experiment hash, and what compare, study and report read with them."""

from __future__ import annotations

from evopolctl.groups import group_runs
from evopolctl.study import study_groups, study_names


def _run(store, name, group=None, config_hash="h", **config):
    return store.create_run(name=name, task="function", config={"group": group, **config},
                            config_hash=config_hash, seed=0)


def test_runs_of_a_group_a_group_prefix_and_an_experiment_hash(store):
    _run(store, "a", "g", variant="fixed")
    _run(store, "b", "g2", variant="evolving")
    _run(store, "c", "G:1", config_hash="other")
    _run(store, "d", "g:1")
    _run(store, "e", "g_1")   # _ and % are no wildcards of the prefix
    _run(store, "f")
    assert [r.name for r in store.list_runs(group="g")] == ["a"]
    assert [r.name for r in store.list_runs(group_prefix="g:")] == ["d"]  # case-sensitive on SQLite too
    assert [r.name for r in store.list_runs(group_prefix="g_")] == ["e"]
    assert [r.name for r in store.list_runs(group_prefix="g")] == ["a", "b", "d", "e"]
    assert [r.name for r in store.list_runs(config_hash="other")] == ["c"]
    assert store.groups() == ["g", "g2", "G:1", "g:1", "g_1"]


def test_compare_and_study_find_their_runs_through_the_column(store):
    _run(store, "g-fixed-0", "g", variant="fixed")
    _run(store, "g-evolving-0", "g", variant="evolving")
    _run(store, "other", "g-not", variant="fixed")
    for point, value in (("s:k=1", 1), ("s:k=2", 2), ("s:k=1", 1)):
        _run(store, f"{point}-{len(store.list_runs())}", point, variant="fixed", study="s",
             overrides={"task.k": value})
    _run(store, "lookalike", "s:k=3", variant="fixed")  # a group named like a point, of no study
    runs = group_runs(store, "g")
    assert ([r.name for r in runs["fixed"]], [r.name for r in runs["evolving"]]) == (["g-fixed-0"], ["g-evolving-0"])
    assert study_groups(store, "s") == [({"task.k": 1}, "s:k=1"), ({"task.k": 2}, "s:k=2")]
    assert study_names(store) == ["s"]
