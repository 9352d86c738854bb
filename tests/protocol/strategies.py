"""Hypothesis strategies for every wire message, built from the spec tables."""

from __future__ import annotations

from typing import Any

from hypothesis import strategies as st

from protocol import messages, spec
from protocol.spec import MESSAGES, PARAM_FIELDS, Field, MessageSpec

_INT_RANGES = {
    "u8": (0, 2**8 - 1),
    "i8": (-(2**7), 2**7 - 1),
    "u16": (0, 2**16 - 1),
    "i16": (-(2**15), 2**15 - 1),
    "u32": (0, 2**32 - 1),
    "i32": (-(2**31), 2**31 - 1),
}

# NUL ends the text on the wire, so it cannot be part of a round-tripped string.
_TEXT = st.text(alphabet=st.characters(min_codepoint=1, max_codepoint=127), max_size=spec.TEXT_SIZE)

# f32 values: every finite float32 and the infinities round-trip exactly (NaN != NaN).
_F32 = st.floats(width=32, allow_nan=False)


def params() -> st.SearchStrategy[messages.Params]:
    parts = [_F32 if p.wire_type == "f32" else st.integers(0, 65535) for p in PARAM_FIELDS]
    return st.builds(messages.Params, *parts)


def _field(f: Field) -> st.SearchStrategy[Any]:
    if f.wire_type == "f32":
        return _F32
    if f.wire_type == "char24":
        return _TEXT
    if f.wire_type == "params":
        return params()
    lo, hi = _INT_RANGES[f.wire_type]
    return st.integers(lo, hi)


def message_of(m: MessageSpec) -> st.SearchStrategy[messages.Message]:
    cls = getattr(messages, m.struct_name)
    return st.builds(cls, *[_field(f) for f in m.fields])


def any_message() -> st.SearchStrategy[messages.Message]:
    return st.one_of(*[message_of(m) for m in MESSAGES])


seqs = st.integers(0, 65535)
