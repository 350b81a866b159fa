"""``tf.train.Example`` parsing and serialization on the protobuf wire format, without TensorFlow.

The messages involved (from tensorflow/core/example/{example,feature}.proto)::

    Example    { Features features = 1; }
    Features   { map<string, Feature> feature = 1; }      // map entry: key = 1, value = 2
    Feature    { oneof kind { BytesList bytes_list = 1; FloatList float_list = 2;
                              Int64List int64_list = 3; } }
    BytesList  { repeated bytes value = 1; }
    FloatList  { repeated float value = 1 [packed = true]; }
    Int64List  { repeated int64 value = 1 [packed = true]; }

Why by hand rather than with the ``protobuf`` package: these are three tiny messages, and a hand
parser turns a packed float/int64 list straight into a numpy array (``np.frombuffer`` on the
payload, a vectorised varint decoder for int64) instead of materialising a Python list of
millions of floats first; it can also count values and locate JPEG bytes without decoding
anything, which is what building an index over a large dataset needs.

The parser accepts everything a protobuf parser accepts for these messages: packed and unpacked
repeated fields, negative int64 as 10-byte varints, empty lists, unknown fields (skipped by wire
type), repeated ``features`` fields and duplicate map keys (the last one wins).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

from xembody.data.episode import DataError

BYTES_LIST = "bytes_list"
FLOAT_LIST = "float_list"
INT64_LIST = "int64_list"
KINDS = (BYTES_LIST, FLOAT_LIST, INT64_LIST)
_KIND_OF_FIELD = {1: BYTES_LIST, 2: FLOAT_LIST, 3: INT64_LIST}
_FIELD_OF_KIND = {kind: field for field, kind in _KIND_OF_FIELD.items()}

_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5
_U64 = (1 << 64) - 1


@dataclass(frozen=True)
class Feature:
    """One ``tf.train.Feature``.

    Attributes:
        kind: ``"bytes_list"``, ``"float_list"`` or ``"int64_list"``.
        values: ``list[bytes]`` for bytes lists; a 1-D numpy array of float32 / int64 otherwise.
            Arrays returned by the parser may be read-only views of the payload.
    """

    kind: str
    values: list[bytes] | np.ndarray

    def __len__(self) -> int:
        return len(self.values)


def _varint(buf: memoryview, pos: int, end: int, where: str) -> tuple[int, int]:
    """Decode one varint at ``pos``; return ``(value, next_pos)``."""
    result = shift = 0
    while True:
        if pos >= end:
            raise DataError(f"{where}: malformed tf.train.Example: varint runs past its message")
        byte = buf[pos]
        pos += 1
        result |= (byte & 0x7F) << shift
        if byte < 0x80:
            return result, pos
        shift += 7
        if shift >= 70:
            raise DataError(f"{where}: malformed tf.train.Example: varint longer than 10 bytes")


def _fields(buf: memoryview, pos: int, end: int, where: str) -> Iterator[tuple[int, int, int, int]]:
    """Walk the fields of one message in ``buf[pos:end]``.

    Yields ``(field_number, wire_type, start, stop)`` where ``buf[start:stop]`` is the field's
    value: the varint bytes, the 4 or 8 fixed bytes, or the length-delimited content.
    """
    while pos < end:
        tag, pos = _varint(buf, pos, end, where)
        field, wire = tag >> 3, tag & 7
        start = pos
        if wire == _VARINT:
            _, pos = _varint(buf, pos, end, where)
        elif wire == _LEN:
            length, start = _varint(buf, pos, end, where)
            pos = start + length
        elif wire == _I32:
            pos += 4
        elif wire == _I64:
            pos += 8
        else:
            raise DataError(
                f"{where}: malformed tf.train.Example: unsupported wire type {wire} (field {field})"
            )
        if pos > end:
            raise DataError(
                f"{where}: malformed tf.train.Example: field {field} runs {pos - end} bytes past "
                "its message"
            )
        yield field, wire, start, pos


def decode_packed_varints(data: np.ndarray, where: str = "<varints>") -> np.ndarray:
    """Decode concatenated varints (uint8 array) into int64 values, vectorised.

    10-byte varints of negative int64 values wrap to the right two's-complement value.
    """
    if data.size == 0:
        return np.zeros(0, np.int64)
    last = data < 0x80
    if last.all():  # every value < 128: the common case of flags and small ids
        return data.astype(np.int64)
    if not last[-1]:
        raise DataError(f"{where}: malformed tf.train.Example: packed varints end mid-value")
    ends = np.flatnonzero(last)
    starts = np.concatenate(([0], ends[:-1] + 1))
    lengths = ends - starts + 1
    if lengths.max() > 10:
        raise DataError(f"{where}: malformed tf.train.Example: varint longer than 10 bytes")
    position = np.arange(data.size) - np.repeat(starts, lengths)
    parts = (data & 0x7F).astype(np.uint64) << (7 * position).astype(np.uint64)
    return np.bitwise_or.reduceat(parts, starts).view(np.int64)


def encode_varints(values: np.ndarray) -> bytes:
    """Encode int64 values as concatenated varints (the packed Int64List payload), vectorised."""
    u = np.ascontiguousarray(values, dtype=np.int64).view(np.uint64)
    if u.size == 0:
        return b""
    if (u < 0x80).all():
        return u.astype(np.uint8).tobytes()
    groups = ((u[:, None] >> (np.arange(10, dtype=np.uint64) * 7)) & 0x7F).astype(np.uint8)
    nonzero = groups != 0
    nbytes = np.where(nonzero.any(axis=1), 10 - np.argmax(nonzero[:, ::-1], axis=1), 1)
    column = np.arange(10)
    groups |= np.where(column < (nbytes - 1)[:, None], 0x80, 0).astype(np.uint8)
    return groups[column < nbytes[:, None]].tobytes()


def _varint_bytes(value: int) -> bytes:
    value &= _U64
    out = bytearray()
    while value >= 0x80:
        out.append((value & 0x7F) | 0x80)
        value >>= 7
    out.append(value)
    return bytes(out)


class RawFeature:
    """A feature located in a payload but not decoded yet (see :func:`parse_example_lazy`).

    ``count()`` gives the number of values without building them; ``values()`` decodes them.
    """

    __slots__ = ("kind", "_buf", "_spans", "_where")

    def __init__(self, kind: str, buf: memoryview, spans: list[tuple[int, int]], where: str):
        self.kind = kind
        self._buf = buf
        self._spans = spans  # content of each BytesList/FloatList/Int64List message (merged)
        self._where = where

    def _items(self) -> Iterator[tuple[int, int, int]]:
        """``(wire_type, start, stop)`` of every ``value`` field of the list message(s)."""
        for span_start, span_end in self._spans:
            for field, wire, start, stop in _fields(self._buf, span_start, span_end, self._where):
                if field == 1:
                    yield wire, start, stop

    def count(self) -> int:
        """Number of values (floats, ints or byte strings) without decoding them."""
        n = 0
        if self.kind == BYTES_LIST:
            for wire, _, _ in self._items():
                n += wire == _LEN
        elif self.kind == FLOAT_LIST:
            for wire, start, stop in self._items():
                if wire == _LEN:
                    n += self._check_floats(stop - start)
                elif wire == _I32:
                    n += 1
        else:
            for wire, start, stop in self._items():
                if wire == _LEN:
                    chunk = np.frombuffer(self._buf, np.uint8, stop - start, start)
                    if chunk.size and chunk[-1] >= 0x80:
                        raise DataError(
                            f"{self._where}: malformed tf.train.Example: packed varints end "
                            "mid-value"
                        )
                    n += int(np.count_nonzero(chunk < 0x80))
                elif wire == _VARINT:
                    n += 1
        return n

    def _check_floats(self, nbytes: int) -> int:
        if nbytes % 4:
            raise DataError(
                f"{self._where}: malformed tf.train.Example: packed float list of {nbytes} bytes "
                "(not a multiple of 4)"
            )
        return nbytes // 4

    def byte_spans(self) -> list[tuple[int, int]]:
        """``(start, stop)`` in the payload of each value of a bytes list, in order, so that a
        reader can later fetch one value from the file without the rest of the record."""
        if self.kind != BYTES_LIST:
            raise ValueError(f"{self._where}: byte_spans of a {self.kind}; only bytes lists")
        return [(start, stop) for wire, start, stop in self._items() if wire == _LEN]

    def values(self) -> list[bytes] | np.ndarray:
        """Decode: ``list[bytes]``, or a float32 / int64 array (possibly a read-only view)."""
        buf = self._buf
        if self.kind == BYTES_LIST:
            return [bytes(buf[start:stop]) for start, stop in self.byte_spans()]
        chunks = []
        if self.kind == FLOAT_LIST:
            for wire, start, stop in self._items():
                if wire == _LEN:
                    chunks.append(
                        np.frombuffer(buf, "<f4", self._check_floats(stop - start), start)
                    )
                elif wire == _I32:
                    chunks.append(np.frombuffer(buf, "<f4", 1, start))
            dtype = np.float32
        else:
            for wire, start, stop in self._items():
                if wire == _LEN:
                    data = np.frombuffer(buf, np.uint8, stop - start, start)
                    chunks.append(decode_packed_varints(data, self._where))
                elif wire == _VARINT:
                    value = _varint(buf, start, stop, self._where)[0] & _U64
                    chunks.append(np.array([value], np.uint64).view(np.int64))
            dtype = np.int64
        if len(chunks) == 1:
            return chunks[0]
        return np.concatenate(chunks).astype(dtype) if chunks else np.zeros(0, dtype)

    def decode(self) -> Feature:
        return Feature(self.kind, self.values())


def _parse_feature(buf, pos, end, where) -> tuple[str | None, list[tuple[int, int]]]:
    kind, spans = None, []
    for field, wire, start, stop in _fields(buf, pos, end, where):
        this = _KIND_OF_FIELD.get(field) if wire == _LEN else None
        if this is None:
            continue
        if this != kind:  # oneof: a different kind replaces, the same kind merges
            kind, spans = this, []
        spans.append((start, stop))
    return kind, spans


def parse_example_lazy(
    payload: bytes | memoryview, where: str = "<example>"
) -> dict[str, RawFeature]:
    """Locate every feature of a serialized ``tf.train.Example`` without decoding values.

    A feature whose ``kind`` is not set is left out, as TensorFlow treats it as missing.
    ``where`` names the file and record in error messages.
    """
    buf = memoryview(payload).cast("B")
    out: dict[str, RawFeature] = {}
    for field, wire, start, stop in _fields(buf, 0, len(buf), where):
        if field != 1 or wire != _LEN:
            continue
        for entry_field, entry_wire, e_start, e_stop in _fields(buf, start, stop, where):
            if entry_field != 1 or entry_wire != _LEN:
                continue
            key, kind, spans = "", None, []
            for f, w, a, b in _fields(buf, e_start, e_stop, where):
                if f == 1 and w == _LEN:
                    try:
                        key = str(buf[a:b], "utf-8")
                    except UnicodeDecodeError as exc:
                        raise DataError(f"{where}: feature key is not UTF-8: {exc}") from None
                elif f == 2 and w == _LEN:
                    value_kind, value_spans = _parse_feature(buf, a, b, where)
                    if value_kind is not None and value_kind == kind:
                        spans += value_spans
                    elif value_kind is not None:
                        kind, spans = value_kind, value_spans
            if kind is None:
                out.pop(key, None)
            else:
                out[key] = RawFeature(kind, buf, spans, f"{where}: key '{key}'")
    return out


def parse_example(payload: bytes | memoryview, where: str = "<example>") -> dict[str, Feature]:
    """Parse a serialized ``tf.train.Example`` into ``key -> Feature``."""
    return {key: raw.decode() for key, raw in parse_example_lazy(payload, where).items()}


def _len_field(field: int, content: bytes) -> bytes:
    return b"".join((_varint_bytes(field << 3 | _LEN), _varint_bytes(len(content)), content))


def _list_content(feature: Feature, key: str) -> bytes:
    if feature.kind == BYTES_LIST:
        parts = []
        for value in feature.values:
            if not isinstance(value, (bytes, bytearray, memoryview)):
                raise TypeError(
                    f"feature '{key}': bytes_list values must be bytes, got {type(value)}"
                )
            parts.append(_len_field(1, bytes(value)))
        return b"".join(parts)
    if feature.kind == FLOAT_LIST:
        packed = np.ascontiguousarray(feature.values, dtype="<f4").tobytes()
    elif feature.kind == INT64_LIST:
        values = np.asarray(feature.values)
        if values.size and not np.issubdtype(values.dtype, np.integer) and values.dtype != bool:
            raise TypeError(
                f"feature '{key}': int64_list values must be integers, got {values.dtype}"
            )
        packed = encode_varints(values.astype(np.int64))
    else:
        raise ValueError(f"feature '{key}': unknown kind {feature.kind!r}; expected one of {KINDS}")
    return _len_field(1, packed) if packed else b""  # protobuf writes nothing for an empty list


def serialize_example(features: Mapping[str, Feature]) -> bytes:
    """Serialize ``key -> Feature`` as a ``tf.train.Example`` (keys sorted: deterministic bytes).

    Lists are written packed, as TensorFlow does.
    """
    entries = []
    for key in sorted(features):
        feature = features[key]
        value = _len_field(_FIELD_OF_KIND[feature.kind], _list_content(feature, key))
        entries.append(_len_field(1, _len_field(1, key.encode()) + _len_field(2, value)))
    return _len_field(1, b"".join(entries))
