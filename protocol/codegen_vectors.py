"""Turn the golden vectors (``protocol/vectors/*.json``) into C test data.

``protocol.codegen`` writes the result to ``protocol/c/tests/vectors_gen.h``
(stale-checked like the other generated files), so the C host tests check
the same vectors as pytest without a JSON parser in C. Per vector it emits
the expected payload and frame bytes, the message as a C struct initialiser
(floats as exact hexadecimal literals), and a check function that packs the
struct, unpacks the payload and compares field by field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from protocol.spec import MESSAGES_BY_ID, PARAM_FIELDS, TEXT_SIZE, MessageSpec, WireType

__all__ = ["load_invalid", "load_vectors", "vectors_header"]


def load_vectors(directory: Path) -> list[dict[str, Any]]:
    """Every valid-frame vector of ``directory/*.json``, files in name order.

    Parameters
    ----------
    directory : Path
        The vectors directory.

    Returns
    -------
    list of dict
        The vectors as stored.

    """
    out: list[dict[str, Any]] = []
    for path in sorted(directory.glob("*.json")):
        out.extend(json.loads(path.read_text(encoding="utf-8")).get("vectors", []))
    return out


def load_invalid(directory: Path) -> list[dict[str, Any]]:
    """Every invalid-frame vector of ``directory/*.json``.

    Parameters
    ----------
    directory : Path
        The vectors directory.

    Returns
    -------
    list of dict
        The vectors as stored.

    """
    out: list[dict[str, Any]] = []
    for path in sorted(directory.glob("*.json")):
        out.extend(json.loads(path.read_text(encoding="utf-8")).get("invalid", []))
    return out


def _c_bytes(data: bytes) -> str:
    # Every byte escaped, so no hex escape can swallow a following digit.
    return '"' + "".join(f"\\x{b:02x}" for b in data) + '"'


def _c_scalar(wire_type: WireType, value: Any) -> str:
    if wire_type == "f32":
        return float(value).hex() + "f"
    v = int(value)
    if v < 0:
        return f"(-{-v - 1}L - 1)"  # the most negative values have no literal of their own
    return f"{v}UL"


def _c_text(text: str) -> str:
    raw = text.encode("ascii").ljust(TEXT_SIZE, b"\x00")
    return "{" + ", ".join(f"0x{b:02x}" for b in raw) + "}"


def _c_params(values: dict[str, Any]) -> str:
    return "{" + ", ".join(_c_scalar(p.wire_type, values[p.name]) for p in PARAM_FIELDS) + "}"


def _initialiser(m: MessageSpec, fields: dict[str, Any]) -> str:
    parts = []
    for f in m.fields:
        if f.wire_type == "params":
            parts.append(_c_params(fields[f.name]))
        elif f.wire_type == "char24":
            parts.append(_c_text(fields[f.name]))
        else:
            parts.append(_c_scalar(f.wire_type, fields[f.name]))
    return "{" + ", ".join(parts) + "}"


def _equal(m: MessageSpec) -> str:
    terms: list[str] = []
    for f in m.fields:
        if f.wire_type == "params":
            terms.extend(f"a->params.{p.name} == b->params.{p.name}" for p in PARAM_FIELDS)
        elif f.wire_type == "char24":
            terms.append(f"memcmp(a->{f.name}, b->{f.name}, PROTO_TEXT_SIZE) == 0")
        else:
            terms.append(f"a->{f.name} == b->{f.name}")
    return " &&\n           ".join(terms)


def vectors_header(directory: Path, banner: str) -> str:
    """The text of ``vectors_gen.h``.

    Parameters
    ----------
    directory : Path
        The vectors directory.
    banner : str
        The generated-file comment to start with.

    Returns
    -------
    str
        C source.

    """
    vectors = load_vectors(directory)
    invalid = load_invalid(directory)
    used = sorted({int(v["msg_id"]) for v in vectors})
    out: list[str] = [banner]
    out.append("#ifndef PROTO_VECTORS_GEN_H\n#define PROTO_VECTORS_GEN_H\n")
    out.append("#include <string.h>\n")
    out.append('#include "proto_frame.h"\n')
    out.append("typedef struct {")
    out.append("    const char *name;")
    out.append("    uint8_t msg_id;")
    out.append("    uint16_t seq;")
    out.append("    const char *payload; /* expected payload bytes */")
    out.append("    size_t payload_len;")
    out.append("    const char *frame; /* expected wire frame: COBS(body) 0x00 */")
    out.append("    size_t frame_len;")
    out.append("} proto_vector_t;\n")
    out.append("typedef struct {")
    out.append("    const char *name;")
    out.append("    const char *frame;")
    out.append("    size_t frame_len;")
    out.append("    proto_feed_status_t status; /* what the decoder must report for it */")
    out.append("} proto_invalid_vector_t;\n")

    out.extend(_tables(vectors, invalid))
    out.extend(_structs(vectors, used))
    out.extend(_check_function(vectors))
    out.append("#endif /* PROTO_VECTORS_GEN_H */")
    return "\n".join(out) + "\n"


def _tables(vectors: list[dict[str, Any]], invalid: list[dict[str, Any]]) -> list[str]:
    out = ["static const proto_vector_t proto_vectors[] = {"]
    for v in vectors:
        payload = bytes.fromhex(v["payload_hex"])
        frame = bytes.fromhex(v["frame_hex"])
        out.append(
            f'    {{"{v["name"]}", 0x{int(v["msg_id"]):02X}u, {int(v["seq"])}u, '
            f"{_c_bytes(payload)}, {len(payload)}u, {_c_bytes(frame)}, {len(frame)}u}},"
        )
    out.append("};")
    out.append(f"#define PROTO_VECTOR_COUNT {len(vectors)}u\n")

    out.append("static const proto_invalid_vector_t proto_invalid_vectors[] = {")
    for v in invalid:
        frame = bytes.fromhex(v["frame_hex"])
        out.append(
            f'    {{"{v["name"]}", {_c_bytes(frame)}, {len(frame)}u, PROTO_FEED_{v["c_status"]}}},'
        )
    out.append("};")
    out.append(f"#define PROTO_INVALID_VECTOR_COUNT {len(invalid)}u\n")
    return out


def _structs(vectors: list[dict[str, Any]], used: list[int]) -> list[str]:
    out: list[str] = []
    for msg_id in used:
        m = MESSAGES_BY_ID[msg_id]
        low = m.name.lower()
        t = f"const proto_{low}_t"
        out.append(f"static int proto_vector_equal_{low}({t} *a, {t} *b) {{")
        out.append(f"    return {_equal(m)};\n}}\n")

    for i, v in enumerate(vectors):
        m = MESSAGES_BY_ID[int(v["msg_id"])]
        out.append(f"/* {v['name']} */")
        init = _initialiser(m, v["fields"])
        out.append(f"static const proto_{m.name.lower()}_t proto_vector_{i}_msg = {init};")
    out.append("")
    return out


def _check_function(vectors: list[dict[str, Any]]) -> list[str]:
    out = [
        "/* Check vector `index` against pack/unpack (and the params hash for messages with",
        " * PARAMS). Returns 0, 1 pack mismatch, 2 unpack failed, 3 unpacked fields differ,",
        " * 4 a wrong length was accepted, 5 params hash mismatch, 6 no such vector. */",
        "static int proto_vector_check(size_t index) {",
    ]
    out.append("    uint8_t buf[PROTO_BODY_MAX];")
    out.append("    switch (index) {")
    for i, v in enumerate(vectors):
        m = MESSAGES_BY_ID[int(v["msg_id"])]
        low = m.name.lower()
        has_params = any(f.wire_type == "params" for f in m.fields)
        out.append(f"    case {i}u: {{")
        out.append(f"        const proto_{low}_t *want = &proto_vector_{i}_msg;")
        out.append(f"        const uint8_t *payload = (const uint8_t *)proto_vectors[{i}].payload;")
        out.append(f"        proto_{low}_t got;")
        out.append(f"        if (proto_pack_{low}(want, buf) != PROTO_{m.name}_LEN ||")
        out.append(f"            memcmp(buf, payload, PROTO_{m.name}_LEN) != 0) {{")
        out.append("            return 1;\n        }")
        out.append(f"        if (proto_unpack_{low}(payload, PROTO_{m.name}_LEN, &got) != 0) {{")
        out.append("            return 2;\n        }")
        out.append(f"        if (!proto_vector_equal_{low}(&got, want)) {{")
        out.append("            return 3;\n        }")
        short = f"PROTO_{m.name}_LEN - 1u"
        out.append(f"        if (proto_unpack_{low}(payload, {short}, &got) != -1) {{")
        out.append("            return 4;\n        }")
        if has_params:
            expected = f"{int(v['params_hash'])}UL"
            out.append(f"        if (proto_params_hash(&want->params) != {expected}) {{")
            out.append("            return 5;\n        }")
        out.append("        return 0;\n    }")
    out.append("    default:\n        return 6;\n    }\n}\n")
    return out
