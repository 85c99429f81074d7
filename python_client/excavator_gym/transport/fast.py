"""Hand-packed codecs of the hot requests, ``Step`` and ``Batch``, and their replies.

They exist for throughput: the generic codec of :mod:`~excavator_gym.transport.wire` walks
the schema value by value, which is most of a large batch's time. These write and read the
same bytes with ``struct`` formats and numpy structured arrays, and nothing of the format
is written here a second time: the variant indices are the schema's
(``wire.REQUEST_STEP``, ...), and the formats and dtypes are compiled from the schema's
field lists when this module is imported (``protocol/WIRE.md``'s layout, once). A schema
change that these cannot express fails at import (``TypeError``), and ``test_wire.py``
checks them byte for byte against the generic codec.
"""

from __future__ import annotations

import dataclasses
import struct
from typing import Sequence

import numpy as np

from ..errors import ProtocolError, ServerError, server_error


def error_of(reply: dict) -> ServerError:
    """The exception of an ``ErrorReply``; a ``SequenceMismatch`` carries the session's
    sequence number (the reply's ``expected_seq``) as ``expected_seq`` (``None`` otherwise)."""
    e = server_error(reply["kind"], reply["message"])
    e.expected_seq = reply.get("expected_seq")
    return e
from . import observation_layout, step_reply_schema, wire
from .wire import BATCH_OP, BATCH_RESULT, F64, FIXED_FORMAT, REQUEST_BODY, SID, STEP_REPLY, STR

# -- layouts compiled from the schema ------------------------------------------------------


def _fixed_format(t) -> str:
    if t in FIXED_FORMAT:
        return FIXED_FORMAT[t]
    if t == SID:
        return "16s"
    raise TypeError(f"the fast path cannot pack {t!r} as a fixed-size field")


def _header_format(schema) -> str:
    """``version``, ``id`` and the body's ``u32`` variant index of a ``Request`` or
    ``Response``."""
    *head, (_, body) = wire.fields(schema)
    if body[0] != "enum":
        raise TypeError("the message body must be an enum")
    return "<" + "".join(_fixed_format(t) for _, t in head) + FIXED_FORMAT[wire.U32]


if _header_format(wire.REQUEST) != _header_format(wire.RESPONSE):
    raise TypeError("the fast paths read requests and responses with one header")
_HDR = struct.Struct(_header_format(wire.REQUEST))
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


def _step_request_format() -> str:
    """A ``Step`` request up to its action's values: the header, then the fixed-size fields
    and the length of the action, the last field (a ``vec<f64>``)."""
    *fixed, (_, last) = wire.variant_fields(REQUEST_BODY, "Step")
    if last != wire.vec(F64):
        raise TypeError("the fast Step path expects the action, a vec<f64>, last")
    return _HDR.format + "".join(_fixed_format(t) for _, t in fixed) + FIXED_FORMAT[wire.U64]


_STEP_REQUEST = struct.Struct(_step_request_format())


def _reader_source(fs) -> tuple[str, dict]:
    """The source of ``_step_reply(buf, pos) -> (dict, pos)`` for struct fields ``fs``, and
    the ``struct``s it uses: runs of fixed-size fields (with the length prefix of a string
    that follows them) read with one ``struct``, ``vec<f64>`` fields as arrays. Generated
    from the schema (as ``collections.namedtuple`` generates its class) so that it runs
    as fast as a hand-written reader without a second copy of the layout."""
    lines, structs, run, k = [], {}, [], 0

    def flush(text: str | None) -> None:
        nonlocal run, k
        fmt = "".join(_fixed_format(t) for _, t in run) + (FIXED_FORMAT[wire.U64] if text else "")
        if fmt:
            name = f"_S{k}"
            k += 1
            structs[name] = struct.Struct("<" + fmt)
            targets = [f"v_{n}" for n, _ in run] + (["n_"] if text else [])
            lines.append(f"    ({', '.join(targets)},) = {name}.unpack_from(buf, pos)")
            lines.append(f"    pos += {structs[name].size}")
        if text:
            lines.append(f"    v_{text} = buf[pos:pos + n_].decode('utf-8')")
            lines.append("    pos += n_")
        run = []

    for name, t in fs:
        if t == wire.vec(F64):
            flush(None)
            lines.append(f"    v_{name}, pos = _f64s(buf, pos)")
        elif t == STR:
            flush(name)
        else:
            _fixed_format(t)  # a type the reader cannot read raises here
            run.append((name, t))
    flush(None)
    result = ", ".join(f"{n!r}: v_{n}" for n, _ in fs)
    src = "def _step_reply(buf, pos):\n" + "\n".join(lines) + f"\n    return {{{result}}}, pos\n"
    return src, structs


#: The lengths of a step reply's vectors other than the observation (its length is the
#: spec's), from the schema (:mod:`~excavator_gym.transport.step_reply_schema`): joint
#: errors and commands per joint, the six pin coordinates, the reward terms, and the
#: optional surface observation when it is off (a batch with it on is read item by item,
#: its values in ``BatchReply.surface_ahead``).
VECTOR_LENGTHS = {
    f["name"]: 0 if f["length"] == "surface_ahead" else f["length"]
    for f in step_reply_schema.FIELDS
    if f["type"] == "vec<f64>" and f["length"] != "observation"
}

#: The step reply's scalars that the environments pass on in ``info`` as they are, in wire
#: order: every ``f64`` of the schema but the reward and the two that ``info`` names
#: itself (the soil's figures and the base's pitch, and any scalar the schema adds).
SOIL_FIELDS = tuple(
    f["name"] for f in step_reply_schema.FIELDS if f["type"] == "f64" and f["name"] not in ("reward", "time_s", "vertical_error_m")
)

#: The step reply's fields of a fixed size (for one observation length), one row each of
#: a ``BatchReply``'s arrays; and those of any size, kept by row in dicts: the texts (a row
#: only where not empty) and the optional vectors (a row only where present).
_ROW_FIELDS = tuple(f["name"] for f in step_reply_schema.FIELDS if f["type"] != "str" and f["length"] != "surface_ahead")
_TEXT_FIELDS = tuple(f["name"] for f in step_reply_schema.FIELDS if f["type"] == "str")
_OPTIONAL_FIELDS = tuple(f["name"] for f in step_reply_schema.FIELDS if f["length"] == "surface_ahead")


def _lengths(obs_dim: int) -> dict[str, int]:
    """The length of every vector of a step reply with ``obs_dim`` observations and no
    optional vector."""
    return {f["name"]: obs_dim for f in step_reply_schema.FIELDS if f["length"] == "observation"} | VECTOR_LENGTHS


def _record_fields(fs, lengths: dict[str, int]) -> list[tuple]:
    """numpy structured-dtype fields of a struct whose vectors have the given lengths and
    whose strings are empty (so the record has a fixed size)."""
    out: list[tuple] = []
    for name, t in fs:
        if t == wire.vec(F64):
            out += [("n_" + name, "<u8"), (name, "<f8", (lengths[name],))]
        elif t == STR:
            out.append(("n_" + name, "<u8"))
        elif t == wire.BOOL:
            out.append((name, "u1"))
        elif t == SID:
            out.append((name, "V16"))
        else:
            out.append((name, "<" + _fixed_format(t)))
    return out


_STEP_OP = np.dtype([("tag", "<u4")] + _record_fields(wire.variant_fields(BATCH_OP, "Step"), {"action": 3}))
_VEC_FIELDS = tuple(name for name, t in wire.fields(STEP_REPLY) if t == wire.vec(F64))
_STR_FIELDS = tuple(name for name, t in wire.fields(STEP_REPLY) if t == STR)
_BOOL_FIELDS = tuple(name for name, t in wire.fields(STEP_REPLY) if t == wire.BOOL)


def _uniform_dtype(obs_dim: int) -> np.dtype:
    """The layout of a ``BatchResult::Step`` with empty strings: fixed size, so a whole
    batch of them is read as one structured array."""
    return np.dtype([("tag", "<u4")] + _record_fields(wire.fields(STEP_REPLY), _lengths(obs_dim)))


# -- Step -----------------------------------------------------------------------------------


def encode_step(rid: int, session: bytes, seq: int, action: np.ndarray) -> bytes:
    """A ``Step`` request."""
    a = np.ascontiguousarray(action, dtype="<f8").ravel()
    return _STEP_REQUEST.pack(wire.PROTOCOL_VERSION, rid, wire.REQUEST_STEP, session, seq, a.size) + a.tobytes()


def _f64s(buf: bytes, pos: int) -> tuple[np.ndarray, int]:
    n = _U64.unpack_from(buf, pos)[0]
    if n > wire.MAX_MESSAGE_BYTES or pos + 8 + 8 * n > len(buf):
        raise ProtocolError(f"bad vector length {n} at offset {pos}")
    return np.frombuffer(buf, dtype="<f8", count=n, offset=pos + 8), pos + 8 + 8 * n


_SRC, _STRUCTS = _reader_source(wire.fields(STEP_REPLY))
_namespace = {"_f64s": _f64s, **_STRUCTS}
exec(compile(_SRC, f"<{__name__}: StepReply reader>", "exec"), _namespace)
#: ``_step_reply(buf, pos) -> (dict of a StepReply's fields, pos after it)``.
_step_reply = _namespace["_step_reply"]


def _header(buf: bytes, rid: int) -> tuple[int, int]:
    """The body variant and its offset; error replies raise."""
    try:
        _, got, variant = _HDR.unpack_from(buf, 0)
    except struct.error:
        raise ProtocolError(f"reply of {len(buf)} bytes is too short") from None
    if variant == wire.RESPONSE_ERROR:
        raise error_of(wire.decode_response(buf)["body"]["Error"])
    if got != rid:
        raise ProtocolError(f"reply id {got} does not answer request {rid}")
    return variant, _HDR.size


def decode_step(buf: bytes, rid: int) -> dict:
    """The ``StepReply`` of a ``Step`` response."""
    variant, pos = _header(buf, rid)
    if variant != wire.RESPONSE_STEP:
        raise ProtocolError(f"expected a Step reply, got variant {variant}")
    try:
        r, pos = _step_reply(buf, pos)
    except (struct.error, UnicodeDecodeError) as e:
        raise ProtocolError(f"malformed Step reply: {e}") from None
    if pos != len(buf):
        raise ProtocolError(f"{len(buf) - pos} trailing bytes after the Step reply")
    return r


# -- Batch ----------------------------------------------------------------------------------


def encode_batch(rid: int, sessions: Sequence[bytes], seqs: Sequence[int], actions: np.ndarray, resets: dict[int, tuple[int | None, str | None]] | None = None) -> bytes:
    """A ``Batch`` request: op ``k`` resets ``sessions[k]`` (sequence number ``seqs[k]``)
    with ``resets[k] = (seed, scenario_json)`` if ``k`` is in ``resets``, else steps it with
    ``actions[k]`` (``actions`` is ``(len(sessions), 3)``)."""
    a = np.ascontiguousarray(actions, dtype="<f8")
    n = len(sessions)
    head = _HDR.pack(wire.PROTOCOL_VERSION, rid, wire.REQUEST_BATCH) + _U64.pack(n)
    # The step ops: fixed-size records, written as one structured array.
    rec = np.empty(n, dtype=_STEP_OP)
    rec["tag"] = wire.BATCH_OP_STEP
    rec["session"] = np.frombuffer(b"".join(sessions), dtype="V16")
    rec["seq"] = np.asarray(seqs, dtype="<u8")
    rec["n_action"] = 3
    rec["action"] = a
    body = rec.tobytes()
    if not resets:
        return head + body
    # Resets are rare (an episode's end): those ops go through the generic encoder.
    parts, size = [head], _STEP_OP.itemsize
    for k in range(n):
        if k in resets:
            seed, scenario = resets[k]
            op = bytearray()
            wire.encode_value(BATCH_OP, {"Reset": {"session": sessions[k], "seq": int(seqs[k]), "seed": None if seed is None else int(seed), "scenario_json": scenario}}, op)
            parts.append(bytes(op))
        else:
            parts.append(body[k * size:(k + 1) * size])
    return b"".join(parts)


def _empty(cls, n: int, obs_dim: int):
    """``n`` rows of zeros, to be filled."""
    lengths, types = _lengths(obs_dim), {f["name"]: f["type"] for f in step_reply_schema.FIELDS}
    rows = {}
    for name in cls.ROW_FIELDS:
        t = types[name]
        rows[name] = np.zeros((n, lengths[name]) if t == "vec<f64>" else n, dtype=bool if t == "bool" else float)
    return cls(kind=np.zeros(n, dtype=np.int8), **rows, **{name: {} for name in cls.DICT_FIELDS})


def _batch_reply_class() -> type:
    """The ``BatchReply`` dataclass, its fields from the step reply's schema."""
    fields = [("kind", np.ndarray)]
    for f in step_reply_schema.FIELDS:
        fields.append((f["name"], np.ndarray if f["name"] in _ROW_FIELDS else dict))
    fields += [("errors", dict), ("resets", dict)]
    namespace = {
        "ROW_FIELDS": _ROW_FIELDS,
        "DICT_FIELDS": _TEXT_FIELDS + ("errors", "resets") + _OPTIONAL_FIELDS,
        "empty": classmethod(_empty),
        "__doc__": """Results of a ``Batch`` request as arrays, one row per op. ``kind[k]`` is
    :data:`STEPPED` for a step (its row of the arrays is filled), :data:`FAILED` for an
    error (``errors[k]``) and :data:`WAS_RESET` for a reset (``resets[k] = (obs, task)``).

    Its fields are the step reply's (:mod:`~excavator_gym.transport.step_reply_schema`):
    those of a fixed size (``ROW_FIELDS``) are arrays with one row per op; the texts
    (``termination``) are dicts by row of the non-empty ones, and the optional vectors
    (``surface_ahead``: the surface observation of the steps that carry one, their
    scenario's ``observation.surface_ahead`` on) dicts by row of the present ones
    (``DICT_FIELDS``, with ``errors`` and ``resets``).""",
    }
    cls = dataclasses.make_dataclass("BatchReply", fields, namespace=namespace)
    cls.__module__ = __name__
    return cls


BatchReply = _batch_reply_class()


#: ``BatchReply.kind`` values.
STEPPED, FAILED, WAS_RESET = 0, 1, 2


class _Uniform:
    """The fixed-size layout of a batch of plain steps for one observation length, and how
    to recognise one: every record's tag and length prefixes (its vectors' lengths, its
    strings empty) are the expected bytes, and its bools are 0 or 1 (checked as byte
    columns, two numpy operations for the whole batch)."""

    def __init__(self, obs_dim: int):
        self.dtype = _uniform_dtype(obs_dim)
        lengths = _lengths(obs_dim)
        want = np.zeros(1, dtype=self.dtype)
        want["tag"] = wire.BATCH_RESULT_STEP
        for f in _VEC_FIELDS:
            want["n_" + f] = lengths[f]
        fixed = ["tag"] + ["n_" + f for f in _VEC_FIELDS + _STR_FIELDS]
        self.fixed = np.concatenate([np.arange(self.dtype.fields[f][1], self.dtype.fields[f][1] + self.dtype[f].itemsize) for f in fixed])
        self.expected = np.frombuffer(want.tobytes(), dtype=np.uint8)[self.fixed]
        self.bools = np.array([self.dtype.fields[f][1] for f in _BOOL_FIELDS])

    def read(self, buf: bytes, pos: int, n: int) -> BatchReply | None:
        """The batch, or ``None`` if the reply is not one of plain steps."""
        size = self.dtype.itemsize
        if len(buf) - pos != n * size:
            return None
        b = np.frombuffer(buf, dtype=np.uint8, count=n * size, offset=pos).reshape(n, size)
        if not ((b[:, self.fixed] == self.expected).all() and (b[:, self.bools] <= 1).all()):
            return None
        a = np.frombuffer(buf, dtype=self.dtype, count=n, offset=pos)
        rows = {f: a[f].astype(bool) if f in _BOOL_FIELDS else a[f] for f in BatchReply.ROW_FIELDS}
        return BatchReply(kind=np.full(n, STEPPED, dtype=np.int8), **rows, **{f: {} for f in BatchReply.DICT_FIELDS})


_UNIFORM: dict[int, _Uniform] = {}


_ERROR_REPLY = BATCH_RESULT[1][wire.BATCH_RESULT_ERR][1][1]
_RESET_REPLY = BATCH_RESULT[1][wire.BATCH_RESULT_RESET][1][1]


def decode_batch(buf: bytes, rid: int, n: int, obs_dim: int = len(observation_layout.OBSERVATION)) -> BatchReply:
    """The results of a ``Batch`` response with ``n`` ops. A batch of plain steps (the
    common case) is read in one vectorised pass; anything else item by item."""
    variant, pos = _header(buf, rid)
    if variant != wire.RESPONSE_BATCH:
        raise ProtocolError(f"expected a Batch reply, got variant {variant}")
    try:
        count = _U64.unpack_from(buf, pos)[0]
    except struct.error:
        raise ProtocolError("malformed Batch reply: no count") from None
    pos += 8
    if count != n:
        raise ProtocolError(f"batch reply has {count} results for {n} ops")
    u = _UNIFORM.get(obs_dim)
    if u is None:
        u = _UNIFORM[obs_dim] = _Uniform(obs_dim)
    fast = u.read(buf, pos, n)
    if fast is not None:
        return fast
    out = BatchReply.empty(n, obs_dim)
    lengths = _lengths(obs_dim)
    try:
        for k in range(n):
            tag = _U32.unpack_from(buf, pos)[0]
            pos += 4
            if tag == wire.BATCH_RESULT_STEP:
                r, pos = _step_reply(buf, pos)
                if any(r[f].size != lengths[f] for f in _VEC_FIELDS if f not in _OPTIONAL_FIELDS):
                    raise ProtocolError(f"batch item {k}: unexpected vector lengths")
                for f in BatchReply.ROW_FIELDS:
                    getattr(out, f)[k] = r[f]
                for f in _OPTIONAL_FIELDS:
                    if r[f].size:
                        getattr(out, f)[k] = np.array(r[f])
                for f in _TEXT_FIELDS:
                    if r[f]:
                        getattr(out, f)[k] = r[f]
            elif tag in (wire.BATCH_RESULT_RESET, wire.BATCH_RESULT_ERR):
                rd = wire.Reader(buf)
                rd.pos = pos
                if tag == wire.BATCH_RESULT_ERR:
                    e = wire.decode_value(_ERROR_REPLY, rd)
                    out.errors[k] = error_of(e)
                    out.kind[k] = FAILED
                else:
                    r = wire.decode_value(_RESET_REPLY, rd)
                    out.resets[k] = (np.asarray(r["obs"]), r["task"])
                    out.kind[k] = WAS_RESET
                pos = rd.pos
            else:
                raise ProtocolError(f"unknown batch result variant {tag}")
    except (struct.error, UnicodeDecodeError, wire.WireError) as e:
        raise ProtocolError(f"malformed Batch reply: {e}") from None
    if pos != len(buf):
        raise ProtocolError(f"{len(buf) - pos} trailing bytes after the Batch reply")
    return out


__all__ = ["BatchReply", "FAILED", "SOIL_FIELDS", "STEPPED", "VECTOR_LENGTHS", "WAS_RESET", "decode_batch", "decode_step", "encode_batch", "encode_step"]
