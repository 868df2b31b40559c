"""How values become column values: traces to checksummed bytes, everything else to JSON.

Traces
------
A trace is stored as its little-endian, C-ordered bytes under one of these codecs:

``raw``
    The array's bytes as they are: ``np.frombuffer(data, dtype).reshape(shape)``.
``blosc``
    The bytes compressed by Blosc (numcodecs' ``Blosc``, zstd at level 1, byte shuffle of the
    item size): ``np.frombuffer(Blosc().decode(data), dtype).reshape(shape)``.
``blosc-delta``
    For an integer or float trace of shape ``(n, ...)``: its values' bit patterns as
    little-endian signed integers of the same size, channel by channel (shape ``(m, n)``, ``m``
    the product of ``shape[1:]``), each channel's differences along its ``n`` samples taken
    twice (each time keeping the first value as it is, and wrapping around on overflow), then
    compressed as ``blosc``. Decoding sums each channel twice (``np.cumsum`` in the integer type).
``shuffle-zlib``
    Written by evopolctl 0.1, read only: the bytes split into ``itemsize`` planes (byte 0 of
    every element, then byte 1, ...), each either zlib-compressed or kept raw; the payload is
    ``itemsize`` little-endian uint32 plane lengths, then the planes in order; a plane whose
    length equals the number of elements is raw, a shorter one is zlib.

Sampled signals change little from one sample to the next, so their second differences have
mostly zero high-order bytes, which the byte shuffle lines up for the compressor: a walking
rollout's float32 traces shrink 2.6 times (to 93 kB), against 1.6 times for ``shuffle-zlib``.
Where a trace's first samples do not compress (noise), it is stored ``raw`` without trying the
rest, as compressing costs about as much as writing the bytes.

Every codec is lossless: a trace reads back bit for bit in its recorded dtype; its precision
is the task's choice (the walking task records float32, ``tasks.walking.kept_traces``).

The checksum (``crc32:`` and 8 hex digits) covers the logical little-endian bytes, before any
codec, so a read verifies the whole path from ``record()`` to ``traces()``. CRC-32 is meant
for accidental corruption, and is 5x faster than BLAKE2b here.
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numcodecs import Blosc

from evopolctl.errors import StoreError, StoreInputError
from evopolctl.store.errors import TraceCorrupted

RAW = "raw"
BLOSC = "blosc"
BLOSC_DELTA = "blosc-delta"
SHUFFLE_ZLIB = "shuffle-zlib"

#: Numeric dtype kinds a trace may have: bool, signed and unsigned int, float, complex.
TRACE_KINDS = "biufc"
#: Kinds whose second differences compress (as integers of the same size).
_DELTA_KINDS = "iuf"
# json.loads' scanner called directly: the same reading of a document without the layers above
# it, which cost as much as scanning a run's metrics (a listing of 10 000 runs decodes 20 000)
_scan = json.JSONDecoder().scan_once

_COMPRESSOR = Blosc(cname="zstd", clevel=1, shuffle=Blosc.SHUFFLE)
#: Judges whether a trace compresses: lz4 takes 8 us on 4 kB, zstd 26 us.
_PROBE_COMPRESSOR = Blosc(cname="lz4", clevel=1, shuffle=Blosc.SHUFFLE)
#: Traces of fewer bytes are stored raw: compression cannot pay for its header.
_SMALL = 256
#: A trace is compressed when its first samples, this many bytes, shrink below this fraction
#: under the probe's lz4 (random samples: 0.96 to 1.0; a walking rollout's traces: 0.88 at most).
_PROBE, _PAYS = 4096, 0.92


@dataclass(frozen=True)
class EncodedTrace:
    """Column values of one trace."""

    dtype: str
    shape: tuple[int, ...]
    codec: str
    data: bytes
    checksum: str


def encode_trace(label: str, value: Any) -> EncodedTrace:
    """Encode one trace.

    Parameters
    ----------
    label
        How error messages name the trace: ``"trace 'current'"``.
    value
        A numeric array (or anything ``np.asarray`` makes one of).

    Raises
    ------
    StoreInputError
        When the value is not a numeric array (an object or string array, say).
    """
    array = np.asarray(value)
    if array.dtype.kind not in TRACE_KINDS:
        raise StoreInputError(
            f"{label}: dtype {array.dtype} cannot be stored; "
            "traces are bool, int, uint, float or complex arrays"
        )
    array = array.astype(array.dtype.newbyteorder("<"), order="C", copy=False)  # keeps 0-d
    codec, data = _compress(array)
    return EncodedTrace(array.dtype.str, array.shape, codec, data, _checksum(array))


def decode_trace(
    label: str, dtype: str, shape: tuple[int, ...], codec: str, data: bytes, checksum: str
) -> np.ndarray:
    """Decode one trace and verify its checksum; ``label`` names it in error messages.

    Raises
    ------
    TraceCorrupted
        When the bytes do not decode to the stored dtype and shape, or the checksum differs.
    """
    try:
        dt = np.dtype(dtype)
        if dt.kind not in TRACE_KINDS:
            raise ValueError(f"dtype {dtype} is not numeric")
        n = math.prod(shape)
        if codec == RAW:
            array = np.frombuffer(data, dt)
        elif codec == BLOSC:
            array = _decompress(data, n * dt.itemsize).view(dt)
        elif codec == BLOSC_DELTA:
            array = _undo_differences(_decompress(data, n * dt.itemsize).view(_as_int(dt)), dt, shape)
        elif codec == SHUFFLE_ZLIB:
            array = _unshuffle_zlib(data, dt, n)
        else:
            raise ValueError(f"unknown codec {codec!r}")
        array = array.reshape(shape)
    except (ValueError, TypeError, RuntimeError, struct.error, zlib.error) as exc:
        raise TraceCorrupted(f"{label} does not decode: {exc}") from exc
    if _checksum(array) != checksum:
        raise TraceCorrupted(f"{label} fails its checksum: the stored bytes are corrupt")
    return array


def _checksum(array: np.ndarray) -> str:
    return f"crc32:{zlib.crc32(array.data if array.size else b''):08x}"


def _as_int(dt: np.dtype) -> np.dtype:
    return np.dtype(f"<i{dt.itemsize}")


def _compress(array: np.ndarray) -> tuple[str, bytes]:
    """The codec and payload of a contiguous little-endian array (see the module doc)."""
    if array.nbytes < _SMALL:
        return RAW, array.tobytes()
    delta = array.dtype.kind in _DELTA_KINDS and array.ndim >= 1
    transform = _differences if delta else np.ascontiguousarray
    # the probe: the first samples that fill _PROBE bytes, transformed as the whole would be
    probe = transform(array[:-(-_PROBE // array[0].nbytes)] if array.ndim else array)
    if len(_PROBE_COMPRESSOR.encode(probe)) >= _PAYS * probe.nbytes:
        return RAW, array.tobytes()
    data = _COMPRESSOR.encode(transform(array))
    return ((BLOSC_DELTA if delta else BLOSC), data) if len(data) < array.nbytes else (RAW, array.tobytes())


def _decompress(data: bytes, nbytes: int) -> np.ndarray:
    """The ``nbytes`` bytes a Blosc frame holds, as uint8.

    The header (16 bytes: version, format, flags, type size, then little-endian uint32 sizes:
    uncompressed, block, compressed) must agree with the trace's size and the frame's length
    before it is decoded into an array of that size: a damaged size made numcodecs fail with a
    SystemError instead of an error of the codec.
    """
    if len(data) < 16:
        raise ValueError("the Blosc frame is shorter than its header")
    size, _, compressed = struct.unpack_from("<3I", data, 4)
    if size != nbytes or compressed != len(data):
        raise ValueError(f"the Blosc header says {size} bytes in {compressed}, the trace has "
                         f"{nbytes} in {len(data)}")
    out = np.empty(nbytes, np.uint8)
    _COMPRESSOR.decode(data, out=out)
    return out


def _differences(array: np.ndarray) -> np.ndarray:
    """``blosc-delta``'s integers of an array of shape (n, ...): shape (m, n), each channel's
    differences taken twice."""
    # a copy always (for one channel the transpose is contiguous already): the diffs are in place
    channels = np.array(array.view(_as_int(array.dtype)).reshape(array.shape[0], -1).T, order="C")
    for _ in range(2):
        channels[:, 1:] = np.diff(channels, axis=1)  # wraps around, so the sums restore the bits
    return channels


def _undo_differences(flat: np.ndarray, dt: np.dtype, shape: tuple[int, ...]) -> np.ndarray:
    """The array of dtype ``dt`` and ``shape`` (n, ...) whose :func:`_differences` are ``flat``
    (signed integers, shape (m * n,)); returned with shape (n, m)."""
    n = shape[0]
    channels = flat.reshape(-1, n)
    for _ in range(2):
        channels = np.cumsum(channels, axis=1, dtype=flat.dtype)
    return np.ascontiguousarray(channels.T).view(dt)


def _unshuffle_zlib(data: bytes, dt: np.dtype, n: int) -> np.ndarray:
    itemsize = dt.itemsize
    lengths = struct.unpack_from(f"<{itemsize}I", data)
    planes = np.empty((itemsize, n), np.uint8)
    offset = 4 * itemsize
    for k, length in enumerate(lengths):
        chunk = data[offset:offset + length]
        offset += length
        planes[k] = np.frombuffer(zlib.decompress(chunk) if length < n else chunk, np.uint8)
    if offset != len(data):
        raise ValueError(f"{len(data) - offset} bytes after the last plane")
    return np.ascontiguousarray(planes.T).view(dt).reshape(n)


def to_json(value: Any, what: str) -> str:
    """JSON text of ``value``, with numpy arrays as lists and numpy scalars as numbers.

    Floats round-trip exactly (``json`` writes them by ``repr``); NaN and infinities are
    written as ``NaN`` and ``Infinity``, which Python reads back but strict JSON parsers
    (SQLite's ``json_extract``) do not. As in any JSON, dict keys become strings.

    Raises
    ------
    StoreInputError
        When ``value`` holds something JSON cannot represent; the message names ``what``.
    """
    try:
        return json.dumps(value, default=_jsonable, separators=(",", ":"))
    except (TypeError, ValueError) as exc:
        raise StoreInputError(f"{what} cannot be stored as JSON: {exc}") from exc


def from_json(text: str, what: str) -> Any:
    """The value of JSON text written by :func:`to_json`.

    Raises
    ------
    StoreError
        When the stored text is not JSON (a row edited or damaged outside evopolctl); the
        message names ``what``.
    """
    try:
        value, end = _scan(text, 0)
        if end == len(text):
            return value
    except (StopIteration, TypeError, ValueError):
        pass  # not plain JSON text: json.loads says what is wrong, or reads what surrounds it
    try:
        return json.loads(text)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{what} in the store is not valid JSON ({exc}): the row was damaged "
                         "or edited outside evopolctl") from None


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in TRACE_KINDS:
            raise TypeError(f"a numpy array of dtype {value.dtype}")
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"an object of type {type(value).__name__}")


def knots_to_json(knots: Any, resolution: int, what: str) -> str:
    """Validated JSON text of a policy's knot values: finite, shape ``(K,)`` or ``(D, K)``.

    Raises
    ------
    StoreInputError
        When the knots are not finite numbers of that shape with ``K == resolution``.
    """
    try:
        values = np.asarray(knots, dtype=float)
    except (TypeError, ValueError) as exc:
        raise StoreInputError(f"{what}: knots are not numbers: {exc}") from exc
    if values.ndim not in (1, 2) or values.shape[-1] == 0:
        raise StoreInputError(f"{what}: knots must have shape (K,) or (D, K), got {values.shape}")
    if values.shape[-1] != resolution:
        raise StoreInputError(
            f"{what}: resolution {resolution} but {values.shape[-1]} knots {values.shape}"
        )
    if not np.isfinite(values).all():
        raise StoreInputError(f"{what}: knots must be finite")
    return json.dumps(values.tolist(), separators=(",", ":"))


def knots_from_json(text: str, what: str) -> np.ndarray:
    """Read-only float array of knot values from :func:`knots_to_json`'s text.

    Raises
    ------
    StoreError
        The text is not JSON, or not numbers (``what`` names the row).
    """
    try:
        values = np.array(from_json(text, what), dtype=float)
    except (TypeError, ValueError) as exc:
        raise StoreError(f"{what} in the store are not numbers ({exc})") from None
    values.flags.writeable = False
    return values
