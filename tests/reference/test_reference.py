"""Speed work changes no result: fresh runs and the walking feed-forward against the stored
reference made before it (tests/reference/reference.py)."""

import json

import numpy as np
import pytest

from tests.reference.reference import (
    EXPERIMENTS,
    FEEDFORWARD,
    FF_STRIDE,
    PINNED,
    REFERENCE,
    constraint_pins,
    feedforward_arrays,
    run_snapshot,
    trace_hash,
    version_note,
)


@pytest.fixture(scope="module")
def reference() -> dict:
    return json.loads(REFERENCE.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("toml", EXPERIMENTS)
def test_same_seed_stores_bit_identical_rollouts(reference, toml):
    # JSON floats round-trip exactly, so == on the snapshot is bit-identity of every stored
    # number; traces are compared by their SHA-256.
    fresh = json.loads(json.dumps(run_snapshot(toml), sort_keys=True))
    expected = reference[toml]
    assert len(fresh["rollouts"]) == len(expected["rollouts"])
    for got, want in zip(fresh["rollouts"], expected["rollouts"]):
        assert got == want, f"rollout {want['index']} of {toml} differs; {version_note(reference['versions'])}"
    assert fresh["state"] == expected["state"], version_note(reference["versions"])
    assert fresh["reparametrizations"] == expected["reparametrizations"], version_note(reference["versions"])


@pytest.fixture(scope="module")
def feedforward():
    return feedforward_arrays()


def test_walking_feedforward_equals_the_reference_to_1e_9(reference, feedforward):
    stored = np.load(FEEDFORWARD)
    for name, value in feedforward.items():
        assert value.shape == tuple(stored[f"{name}_shape"]), name
        np.testing.assert_allclose(value[::FF_STRIDE], stored[name], rtol=0, atol=1e-9,
                                   err_msg=f"{name}; {version_note(reference['versions'])}")


def test_walking_feedforward_is_bit_identical_to_the_reference(reference, feedforward):
    assert {name: trace_hash(v) for name, v in feedforward.items()} == reference["feedforward_hashes"], \
        version_note(reference["versions"])


def test_ci_pins_the_versions_the_reference_was_made_with(reference):
    pins = constraint_pins()
    assert {name: pins.get(name) for name in PINNED} == reference["versions"]
