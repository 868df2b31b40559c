"""Trace codec: exact round trips of any numeric array, old stores' traces read, and corruption detected."""

from __future__ import annotations

import base64

import numpy as np
import sqlalchemy as sa
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from evopolctl.store import TraceCorrupted
from evopolctl.store.codec import BLOSC_DELTA, RAW, SHUFFLE_ZLIB, decode_trace, encode_trace

DTYPES = st.sampled_from(["<f8", "<f4", ">f8", "<i8", "<i4", "<i2", "<u1", "|b1", "<c16"])
SHAPES = hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=40)


def _round_trip(array: np.ndarray) -> np.ndarray:
    t = encode_trace("trace 'x'", array)
    return decode_trace("trace 'x'", t.dtype, t.shape, t.codec, t.data, t.checksum)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.dtype == b.dtype.newbyteorder(a.dtype.byteorder) and \
        a.tobytes() == b.astype(a.dtype).tobytes()


@settings(max_examples=200, deadline=None)
@given(hnp.arrays(DTYPES, SHAPES))
def test_round_trip_any_array(array):
    assert _same(array, _round_trip(array))


@settings(max_examples=60, deadline=None)
@given(DTYPES, st.integers(256, 5000), st.integers(0, 2**32 - 1))
def test_round_trip_random_walks(dtype, n, seed):
    # Slowly varying values, whose second differences compress (and wrap around for small ints).
    values = np.cumsum(np.random.default_rng(seed).integers(-1, 2, n)).astype(dtype)
    assert _same(values, _round_trip(values))


def test_noise_is_stored_raw_and_readable_with_numpy():
    noise = np.random.default_rng(0).standard_normal(16000)
    t = encode_trace("trace 'x'", noise)
    assert t.codec == RAW and np.array_equal(np.frombuffer(t.data, t.dtype), noise)


def test_smooth_signals_are_compressed_by_their_second_differences():
    t = np.linspace(0, 10, 1100)
    smooth = np.column_stack([np.sin(t), np.cos(3 * t), t**2]).astype(np.float32)
    encoded = encode_trace("trace 'x'", smooth)
    assert encoded.codec == BLOSC_DELTA and len(encoded.data) < 0.5 * smooth.nbytes


def test_a_trace_written_by_evopolctl_0_1_is_read():
    # the shuffle-zlib bytes that evopolctl 0.1's encoder wrote for this array
    data = base64.b64decode(
        "egAAAA4AAAAOAAAADgAAAHgBJcGHVgEAAABAK9mSUVFoyB6lYWRG8f8/5D13FwicBQkRJsIFUS6JESdBkhRpMmS5Isc1eQoU"
        "KXHDLXeUqXDPA1Vq1HnkiWdeaPBKkxZtOnTp0WfAkBFvvDPmg0+++GbClBlzfliwZMWaDVt+2bHnj38OHE/tCkgmeAFjYBgF"
        "IzkEAAIAAAF4AWNgGAUjOQQAAgAAAXgBY2AYBSM5BAACAAAB")
    decoded = decode_trace("trace 'x'", "<i4", (512,), SHUFFLE_ZLIB, data, "crc32:edccf542")
    assert np.array_equal(decoded, np.arange(512) // 7)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from([np.random.default_rng(1).standard_normal(2000),
                        np.sin(np.linspace(0, 10, 2000)), np.arange(3000) % 7]),
       st.integers(0, 10**9), st.integers(1, 255))
def test_corrupt_byte_never_passes_as_data(array, position, flip):
    t = encode_trace("trace 'x'", array)
    data = bytearray(t.data)
    data[position % len(data)] ^= flip
    try:
        decoded = decode_trace("trace 'x'", t.dtype, t.shape, t.codec, bytes(data), t.checksum)
    except TraceCorrupted as exc:
        assert "trace 'x'" in str(exc)
    else:  # only a flip of bits that no decoder reads (in a compressed stream's header) passes
        assert t.codec != RAW and np.array_equal(decoded, array)


def test_corrupted_trace_in_database_is_detected(store, store_url, run, make_record):
    traces = {"current": np.random.default_rng(0).random(1000), "voltage": np.ones(1000)}
    store.record(run.run_id, make_record(0, traces=traces), {})
    engine = sa.create_engine(store_url if "://" in store_url else f"sqlite:///{store_url}")
    with engine.begin() as c:
        data = c.execute(sa.text("SELECT data FROM traces WHERE name = 'current'")).scalar_one()
        corrupt = data[:100] + bytes([data[100] ^ 0x10]) + data[101:]
        c.execute(sa.text("UPDATE traces SET data = :d WHERE name = 'current'"), {"d": corrupt})
    engine.dispose()
    assert np.array_equal(store.traces(run.run_id, 0, ["voltage"])["voltage"], traces["voltage"])
    with pytest.raises(TraceCorrupted, match="trace 'current' of rollout 0 of run 1 fails its checksum"):
        store.traces(run.run_id, 0)
