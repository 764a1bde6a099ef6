"""Zero-copy decoding of SynthesizeResponse messages (proto/rtdiff/v1/synthesis.proto).

The batches are decoded straight from the wire bytes: a packed ``repeated float`` field is one
length-delimited run of little-endian float32, so ``np.frombuffer`` views it without a copy or a
Python loop, where the generated protobuf class would build a Python float per value. Only the
small fields (varints, strings, the per-trajectory records) are parsed in Python; the summary goes
through the generated class. ``tests/python/test_wire.py`` checks this decoder against protobuf's
own parser on the same bytes.
"""
from __future__ import annotations

import numpy as np

_F32 = np.dtype("<f4")


class WireError(ValueError):
    """The bytes are not a well-formed SynthesizeResponse."""


def _varint(buf, pos):
    result = 0
    shift = 0
    while True:
        if pos >= len(buf):
            raise WireError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            return result, pos
        shift += 7
        if shift > 63:
            raise WireError("varint longer than 10 bytes")


def _signed(v):
    return v - (1 << 64) if v >= 1 << 63 else v


def _fields(buf, start, end):
    """Yields (field number, wire type, value) for the fields in buf[start:end]; a
    length-delimited value is a (start, end) pair into buf."""
    pos = start
    while pos < end:
        key, pos = _varint(buf, pos)
        number, wire_type = key >> 3, key & 7
        if wire_type == 0:
            value, pos = _varint(buf, pos)
        elif wire_type == 2:
            length, pos = _varint(buf, pos)
            if pos + length > end:
                raise WireError("field %d runs past the end of its message" % number)
            value = (pos, pos + length)
            pos += length
        elif wire_type == 5:
            if pos + 4 > end:
                raise WireError("truncated fixed32 field %d" % number)
            value = (pos, pos + 4)
            pos += 4
        elif wire_type == 1:
            if pos + 8 > end:
                raise WireError("truncated fixed64 field %d" % number)
            value = (pos, pos + 8)
            pos += 8
        else:
            raise WireError("unsupported wire type %d (field %d)" % (wire_type, number))
        yield number, wire_type, value


_TRAJECTORY_FIELDS = {1: "job", 2: "job_seed", 3: "state_index", 4: "noise_index", 5: "length",
                      6: "first_transition"}


def _trajectory(buf, start, end):
    t = {"job": 0, "job_seed": 0, "state_index": 0, "noise_index": 0, "length": 0,
         "first_transition": 0, "cut_distance": 0.0}
    for number, wire_type, value in _fields(buf, start, end):
        if number in _TRAJECTORY_FIELDS and wire_type == 0:
            t[_TRAJECTORY_FIELDS[number]] = value if number == 2 else _signed(value)
        elif number == 7 and wire_type == 5:
            t["cut_distance"] = float(np.frombuffer(buf, _F32, 1, value[0])[0])
    return t


_INT_FIELDS = {1: "first_transition", 2: "rows", 3: "obs_dim", 4: "action_dim", 12: "job",
               13: "job_first_transition"}
_FLOAT_FIELDS = {5: "observations", 6: "actions", 7: "rewards", 8: "next_observations"}
_BYTE_FIELDS = {9: "terminals", 10: "timeouts"}


def decode_batch(buf, start, end):
    """A TransitionBatch as a dict: the int fields, 'model', 'trajectories' (a list of dicts) and
    the arrays as flat numpy views into `buf` (float32; terminals/timeouts uint8)."""
    out = {"first_transition": 0, "rows": 0, "obs_dim": 0, "action_dim": 0, "job": 0,
           "job_first_transition": 0, "model": "", "trajectories": []}
    floats = {k: [] for k in _FLOAT_FIELDS.values()}
    for number, wire_type, value in _fields(buf, start, end):
        if number in _INT_FIELDS and wire_type == 0:
            out[_INT_FIELDS[number]] = _signed(value)
        elif number in _FLOAT_FIELDS:
            a, b = value
            if wire_type == 2 and (b - a) % 4 != 0:
                raise WireError("packed float field %d of %d bytes" % (number, b - a))
            floats[_FLOAT_FIELDS[number]].append(np.frombuffer(buf, _F32, (b - a) // 4, a))
        elif number in _BYTE_FIELDS and wire_type == 2:
            a, b = value
            out[_BYTE_FIELDS[number]] = np.frombuffer(buf, np.uint8, b - a, a)
        elif number == 11 and wire_type == 2:
            out["trajectories"].append(_trajectory(buf, *value))
        elif number == 14 and wire_type == 2:
            out["model"] = bytes(buf[value[0]:value[1]]).decode("utf-8")
    for key, parts in floats.items():
        if not parts:
            out[key] = np.empty(0, _F32)
        else:  # one part when packed, as the coordinator sends; several for unpacked floats
            out[key] = parts[0] if len(parts) == 1 else np.concatenate(parts)
    for key in _BYTE_FIELDS.values():
        out.setdefault(key, np.empty(0, np.uint8))
    return out


def decode_response(data):
    """('batch', dict) or ('summary', the summary's bytes) for one SynthesizeResponse."""
    buf = memoryview(data)
    kind = None
    for number, wire_type, value in _fields(buf, 0, len(buf)):
        if number == 1 and wire_type == 2:
            kind = ("batch", decode_batch(buf, *value))
        elif number == 2 and wire_type == 2:
            kind = ("summary", bytes(buf[value[0]:value[1]]))
    if kind is None:
        raise WireError("a SynthesizeResponse with neither a batch nor a summary")
    return kind
