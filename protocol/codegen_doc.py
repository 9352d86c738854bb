"""Generate ``protocol/SPEC.md``: the prose around byte tables computed from ``protocol.spec``.

Written by ``python -m protocol.codegen`` with the C files and stale-checked
the same way, so the offsets in the document can never drift from the code.
"""

from __future__ import annotations

from enum import IntEnum

from protocol import imu_mount, spec
from protocol.spec import MESSAGES, PARAM_FIELDS, Field, MessageSpec

__all__ = ["spec_markdown"]

_ENUMS: tuple[tuple[type[IntEnum], str, str], ...] = (
    (spec.Mode, "PROTO_MODE_", "controller mode (HELLO, TELEMETRY, COMMAND_ACK)"),
    (spec.Fault, "PROTO_FAULT_", "latched fault"),
    (spec.Command, "PROTO_CMD_", "COMMAND.command"),
    (spec.CommandStatus, "PROTO_CMD_STATUS_", "COMMAND_ACK.status"),
    (spec.ParamStatus, "PROTO_PARAM_STATUS_", "PARAM_ACK.status"),
    (spec.ParamSource, "PROTO_PARAM_SOURCE_", "HELLO.param_source"),
    (spec.ResetCause, "PROTO_RESET_", "HELLO.reset_cause"),
    (spec.EventCode, "PROTO_EVENT_", "EVENT.code"),
    (spec.EventLevel, "PROTO_LEVEL_", "EVENT.level (foxglove.Log levels)"),
    (spec.WiringFlag, "PROTO_WIRING_", "bits of PARAMS.wiring_reversed"),
)

_ENUM_NOTES: dict[str, str] = {
    "MODE_CHANGE": "arg = new mode",
    "FAULT": "arg = fault code",
    "PARAMS_REJECTED": "arg = field index",
    "TX_OVERFLOW": "arg = dropped count",
    "CALIBRATION_DONE": "value = gyro bias (deg/s)",
    "REFUSED_MODE": "not allowed in the current mode",
    "REFUSED_TILT": "|phi| outside the arm window",
    "REFUSED_FAULT": "in FAULT only DISARM is accepted",
    "INVALID_ARG": (
        f"arg not finite or out of range (NUDGE: beyond +-{spec.NUDGE_MAX_M} m; MOTOR_TEST: "
        f"beyond +-{spec.MOTOR_TEST_DUTY_MAX:g})"
    ),
    "NUDGE": (
        f"arg = setpoint shift in m (+ forward, toward +x), within +-{spec.NUDGE_MAX_M}; "
        "only while ARMED with position hold running (else REFUSED_MODE); adds up"
    ),
    "PENDING": "station-side only",
    "UNSTABLE": "station-side only (design rejected)",
    "EEPROM_CORRUPT_DEFAULTS": "bad EEPROM CRC/version: defaults used",
    "RUNAWAY": "a wheel beyond wheel_speed_max_mps for runaway_ms while ARMED",
    "REFUSED_WIRING": (
        f"ARM while wiring_confirmed = 0 and arg != {spec.ARM_ARG_UNCONFIRMED_WIRING:g}"
    ),
    "ARM": (
        f"arg = {spec.ARM_ARG_UNCONFIRMED_WIRING:g}: arm although wiring_confirmed = 0 "
        "(the expert override); else 0"
    ),
    "MOTOR_TEST_LEFT": (
        f"arg = duty fraction within +-{spec.MOTOR_TEST_DUTY_MAX:g} (+ forward as the wiring "
        f"flags stand): the left motor alone for {spec.MOTOR_TEST_HOLD_MS} ms after the last "
        "one; only READY or DISARMED; any other command stops it"
    ),
    "MOTOR_TEST_RIGHT": "the same for the right motor",
    "MOTOR_LEFT": "left motor's leads swapped: its duty is negated at the pins",
    "MOTOR_RIGHT": "right motor's leads swapped",
    "ENCODER_LEFT": "left encoder counts down going forward: its count is negated",
    "ENCODER_RIGHT": "right encoder counts down going forward",
}

_PROSE_FRAMING = f"""\
## Framing

Protocol version {spec.PROTOCOL_VERSION}. On the wire every frame is `COBS(body) | crc3`
followed by one `0x00` delimiter, with `body = header | payload`:

| part | size | content |
|---|---|---|
| header | 4 | `version:u8` (= {spec.PROTOCOL_VERSION}), `msg_id:u8`, `seq:u16` little-endian |
| payload | fixed per `msg_id` | the message fields below, little-endian, packed (no padding) |

| on the wire | size | content |
|---|---|---|
| `COBS(body)` | body + 1 | the body COBS-encoded (no `0x00` inside) |
| crc3 | {spec.CRC_SIZE} | `crc` = CRC-16/CCITT-FALSE of the `COBS(body)` bytes, 7-bit groups |
| delimiter | 1 | `0x00` |

- `crc` covers exactly the wire bytes before crc3. crc3 is `0x80 | (crc & 0x7F)`,
  `0x80 | ((crc >> 7) & 0x7F)`, `0x80 | (crc >> 14)`.
- COBS (Consistent Overhead Byte Stuffing) removes every `0x00` from the body, and crc3
  never holds one (every byte has its top bit set), so the delimiter marks frame ends
  unambiguously: after any corruption a receiver resynchronises at the next `0x00`, losing
  at most the frame that was hit (and the next one when the delimiter itself was hit). The
  overhead is 1 COBS byte per frame here (bodies are < 254 bytes) plus crc3.
- The top bits of crc3 are fixed (1, 1, and `100000xx` for the last byte): a receiver
  compares all three bytes with crc3 of its own CRC, so a wrong top bit is a CRC error.
- The body is at most {spec.BODY_MAX} bytes; a frame is then at most {spec.ENCODED_MAX}
  wire bytes before its delimiter. A receiver rejects longer input as a framing error and
  skips to the next `0x00`. The shortest frame (a bare header) is 8 wire bytes.
- `seq` counts frames per sender and direction (all message types share the counter) and
  wraps from 65535 to 0.
- Back-to-back delimiters are empty frames: skipped, not errors (a sender may send a `0x00`
  first to flush a receiver's partial frame).

### CRC choice

CRC-16/CCITT-FALSE: polynomial 0x1021, init 0xFFFF, no reflection, xorout 0
(check value: `"123456789"` -> 0x29B1), computed over the **COBS-encoded** body. Why:

- avr-libc computes it with `_crc_xmodem_update` started from 0xFFFF (a few cycles per
  byte, no table in RAM); the C code has a shift/xor version (`proto_crc16_update`), and
  Python one C call: `binascii.crc_hqx(wire[:-3], 0xFFFF)`.
- Its Hamming distance is 4 for messages up to 32751 bits: every 1-, 2- and 3-bit error of
  the codeword it protects is detected.
- CRC-32 would cost about 1 KiB of flash and many cycles per byte on the ATmega328P (the
  firmware is within 600 bytes of its flash budget).

The finding that led to version 2. Version 1 framed `COBS(header | payload | crc16 BE) 0x00`:
the CRC protected the *decoded* body. The exhaustive program `make -C protocol/c bit-errors`
(the golden TELEMETRY frame, every combination of 1, 2 and 3 flipped bits) found 24 of the
22,238,720 3-bit patterns of its 64-byte frame accepted as a different valid frame: a
flipped COBS **code byte** changes a block length, and when the new length still lands on a
later code byte the swallowed code bytes turn zeros of the body into non-zero data -- a
many-bit body error of unchanged length that a 16-bit CRC misses with probability 2^-16
(about 4.2 M patterns reached the CRC that way; 4.2 M / 65536 = 64 expected).

Version 2 closes the gap by computing the CRC over the bytes actually sent, and sending it
outside COBS as crc3. Any 1-3 bit error inside a frame is then one of:

- a <= 3-bit error of the CRC codeword (the COBS bytes plus the 16 CRC bits spread over
  crc3): detected, Hamming distance 4. A flipped code byte is just such a bit error now:
  the CRC is checked before COBS decoding;
- a flip of a fixed top bit of crc3: a format error, detected by the same compare;
- a flip that creates a `0x00`: the fragments each fail their length, crc3 format or CRC
  check;
- a flip of the delimiter: the frame merges with the next one and the merged run fails
  the length check (or its CRC).

Measured with the same program on the version 2 golden TELEMETRY frame (65 wire bytes =
520 bit positions): **0 undetected** of 520 1-bit, 134,940 2-bit and 23,299,640 3-bit
patterns, code bytes, crc3 and delimiter included, and the decoder recovers after every one
(`tests/protocol/test_corruption.py` asserts this in its slow test; the Python
`StreamDecoder` is checked exhaustively for 1 and 2 bits and on 60,000 sampled 3-bit
patterns).
"""

_PROSE_DECODER = """\
## Receiving

Checks, in this order (the C decoder and the Python `StreamDecoder` apply the same ones and
count the same way; a test feeds both the same random streams and compares):

| check | C status | Python error (`decode`) | counter |
|---|---|---|---|
| over a maximal frame before `0x00` | `..._ERR_OVERFLOW` | `CobsError` | `framing_errors` |
| under 8 bytes (a bare header) | `PROTO_FEED_ERR_LENGTH` | `LengthError` | `framing_errors` |
| crc3 != crc3(CRC of the bytes before it) | `PROTO_FEED_ERR_CRC` | `CrcError` | `crc_errors` |
| invalid COBS (block cut short) | `PROTO_FEED_ERR_COBS` | `CobsError` | `framing_errors` |
| `version` != PROTOCOL_VERSION | `PROTO_FEED_ERR_VERSION` | `VersionError` | `version_errors` |
| `msg_id` unknown | `PROTO_FEED_ERR_UNKNOWN_ID` | `UnknownMessageError` | `unknown_ids` |
| payload length wrong for `msg_id` | `PROTO_FEED_ERR_LENGTH` | `LengthError` | `framing_errors` |

All Python errors are `protocol.errors.ProtocolError` (a `ValueError` and a
`GroundstationError`). The stream decoder never raises on bad input: it counts and skips.

Sequence accounting (Python `StreamDecoder.stats`): every CRC-good frame of this version
(its header is trustworthy even when its id or length is not) moves the expected sequence
number to `seq + 1`. A frame whose `seq` is not the expected one counts one gap
(`seq_gaps`); a forward jump of `d` adds `d` to `lost_frames`; a backward jump (32768 or
more behind: a reboot or a duplicate) counts a gap but loses nothing. `reset_sequence()`
forgets the expected value (call it after a reconnect or a HELLO with a smaller uptime).
"""

_PROSE_HASHES = f"""\
## Hashes

- `SPEC_HASH` = 0x{spec.SPEC_HASH:08X}: the first 4 bytes (as a little-endian u32) of the
  SHA-256 of `protocol.spec.canonical_json()`: compact JSON with sorted keys holding the
  protocol version, framing sizes, every enum, the command bounds (`NUDGE_MAX_M` =
  {spec.NUDGE_MAX_M} m, ARM's override argument), the IMU mounting table, every message's
  id, name, field names and wire types, and the PARAMS names, types and bounds (docs,
  units and defaults are left out,
  so editing them keeps the hash). The firmware sends the value it was built with in
  HELLO (`PROTO_SPEC_HASH` in the generated header); the station compares.
- Parameter hash: 32-bit FNV-1a (offset basis 2166136261, prime 16777619) over the packed
  {spec.PARAMS_SIZE}-byte PARAMS block, byte by byte in wire order. Python
  `protocol.messages.params_hash`, C `proto_params_hash`. Sent in HELLO and PARAM_ACK.
"""

_PROSE_TOOLS = """\
## Code, generated files and tests

- `protocol/spec.py` is the one definition. `python -m protocol.codegen` writes
  `protocol/c/proto_gen.h`/`.c` (enums, structs, `PROTO_*_LEN`, parameter macros and
  `PROTO_PARAMS_TABLE(X)`, pack/unpack, `proto_params_hash`, `proto_params_check`),
  `protocol/c/tests/vectors_gen.h` (the golden vectors as C data) and this file;
  `--check` exits 1 when a checked-in file is stale (a test runs it).
- `protocol/c/proto_frame.h`/`.c`: CRC, COBS, `proto_frame_encode`, the byte-wise
  `proto_decoder_t` (109 bytes of RAM on the AVR). C99, only `<stdint.h>`, `<stddef.h>`,
  `<string.h>`; compiles with `avr-gcc -mmcu=atmega328p -Os -Wall -Wextra -Werror`.
- Golden vectors `protocol/vectors/*.json`: fields, payload hex and frame hex of every
  message (edge values: type minima/maxima, `seq` 65535 and 0, empty and full EVENT text,
  PARAMS at their bounds) and invalid frames with the expected error. Checked by pytest, by
  an independent reference implementation in the tests, and by the C host tests.
- `make -C protocol/c test`: C host tests with `-fsanitize=address,undefined` plus the AVR
  compile check. `make -C protocol/c fuzz`: libFuzzer (clang) on the decoder, COBS and
  pack/unpack with ASan/UBSan, seeded with the golden frames; the test suite runs 200,000
  inputs. A longer run: `make -C protocol/c fuzz FUZZ_ARGS="-max_total_time=3600 -jobs=2"`
  (crashes are written to `protocol/c/crash-*`; reproduce with
  `protocol/c/build/fuzz_decoder crash-...`). `make -C protocol/c bit-errors`: the
  exhaustive bit-error program above.
"""


def _field_rows(fields: tuple[Field, ...]) -> tuple[list[str], int]:
    rows: list[str] = []
    offset = 0
    for f in fields:
        if f.wire_type == "params":
            rows.append(f"| {offset} | {spec.PARAMS_SIZE} | PARAMS | `{f.name}` | - | {f.doc} |")
            offset += spec.PARAMS_SIZE
            continue
        size = spec.WIRE_SIZES[f.wire_type]
        wire = "char[24]" if f.wire_type == "char24" else f.wire_type
        rows.append(f"| {offset} | {size} | {wire} | `{f.name}` | {f.unit} | {f.doc} |")
        offset += size
    return rows, offset


def _message(m: MessageSpec) -> list[str]:
    rows, size = _field_rows(m.fields)
    sender = "robot -> station" if m.direction == "robot" else "station -> robot"
    return [
        f"### {m.name} 0x{int(m.msg_id):02X} ({sender}, {size} bytes)",
        "",
        m.doc,
        "",
        "| offset | size | type | field | unit | meaning |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def _params() -> list[str]:
    out = [
        f"## PARAMS block ({spec.PARAMS_SIZE} bytes)",
        "",
        "Used by PARAM_SET and PARAM_ACK, and the input of the parameter hash. Bounds are",
        "inclusive; the firmware rejects a PARAM_SET with a non-finite value (`NOT_FINITE`) or",
        "a value outside them (`OUT_OF_BOUNDS`), and reports the 0-based index of the first",
        "failing field in PARAM_ACK.field (0xFF when none). `loop_hz` changes are refused",
        "while ARMED (`REFUSED_MODE`). The station's `protocol.messages.check_params` applies",
        "the same checks (f32 values compared after rounding to f32, as the firmware does).",
        "",
        "| index | offset | size | type | field | unit | default | min | max | meaning |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    offset = 0
    for i, p in enumerate(PARAM_FIELDS):
        size = spec.WIRE_SIZES[p.wire_type]
        out.append(
            f"| {i} | {offset} | {size} | {p.wire_type} | `{p.name}` | {p.unit} | "
            f"{p.default:g} | {p.min:g} | {p.max:g} | {p.doc} |"
        )
        offset += size
    out += [
        "",
        "`u` is the generalised input of the paper's model (force on the cart, N); the",
        "firmware maps it to PWM as `duty = clamp(u, -u_max, u_max) / u_max * 255`, the sign",
        "selecting the direction. J accumulates",
        "`(q_x x^2 + q_xdot xdot^2 + q_phi phi^2 + q_phidot phidot^2 + r u^2) dt` while ARMED",
        "(phi in rad, x in m); RESET_J zeroes it, and so does every ARM.",
        "",
        *_wiring(),
    ]
    return out


def _wiring() -> list[str]:
    out = [
        "### Wiring, runaway guard, excitation",
        "",
        "The robot's axes: +x forward (where `u > 0` drives), +y left, +z up along the body;",
        "phi > 0 is the top leaning backward. `imu_mount` says how the MPU6050 sits: which",
        "signed chip axis points forward and which up (left = up x forward), one of the 24",
        "axis-aligned orientations (`protocol/imu_mount.py`, `PROTO_IMU_MOUNT_TABLE` in C).",
        "The firmware reads robot `ax` from the forward axis, `az` from the up axis and the",
        "pitch rate from the left axis, before the Kalman filter; TELEMETRY `ax`..`gz` stay",
        "the chip's raw axes. `wiring_reversed` (WiringFlag bits) negates a reversed encoder's",
        "count where it enters and a reversed motor's duty as it leaves; TELEMETRY's",
        "`enc_*` and `duty_*` are the robot's (+ forward).",
        "",
        "ARM is refused (`REFUSED_WIRING`) while `wiring_confirmed` is 0, unless its `arg` is",
        f"{spec.ARM_ARG_UNCONFIRMED_WIRING:g} (the expert override). A robot that boots without",
        "a saved image of this layout (blank, corrupt or older EEPROM) boots with 0; the",
        "station sets 1 with the wiring it applies (PARAM_SET), SAVE_PARAMS keeps it.",
        "",
        "Runaway guard: while ARMED, an up/down count of iterations in which either wheel",
        "turned faster than `wheel_speed_max_mps` (+1 beyond, -1 within, floor 0) reaching",
        "`runaway_ms` of iterations latches FAULT RUNAWAY (motors off in that iteration).",
        "",
        "Identification excitation: with `excite_amp_n` > 0, while ARMED u gets",
        "+-`excite_amp_n` from a 16-bit Galois LFSR (taps 0xB400, started from `excite_seed`",
        "at every ARM), one step per `excite_bit_ms` (rounded to whole loop periods): after",
        "the step, low bit 1 gives +, 0 gives -. TELEMETRY.u is the law's u plus it.",
        "",
        "| code | name | forward | left | up |",
        "|---|---|---|---|---|",
    ]

    def axis(a: int) -> str:
        return ("+" if a > 0 else "-") + "XYZ"[abs(a) - 1]

    for m in imu_mount.MOUNTS:
        out.append(f"| {m.code} | `{m.name}` | {axis(m.forward)} | {axis(m.left)} | {axis(m.up)} |")
    out.append("")
    return out


def _enums() -> list[str]:
    out = ["## Enumerations", ""]
    for enum, prefix, use in _ENUMS:
        out += [f"### {enum.__name__} ({use}; C prefix `{prefix}`)", ""]
        out += ["| value | name | note |", "|---|---|---|"]
        for member in enum:
            note = _ENUM_NOTES.get(member.name, "")
            if enum is spec.Mode:
                note = f'MCAP string "{spec.MODE_NAMES[spec.Mode(member)]}"'
            out.append(f"| {int(member.value)} | {member.name} | {note} |")
        out.append("")
    out += ["### MsgId", "", "| id | name | sender |", "|---|---|---|"]
    out += [f"| 0x{int(m.msg_id):02X} | {m.name} | {m.direction} |" for m in MESSAGES]
    out.append("")
    return out


def spec_markdown() -> str:
    """The text of ``protocol/SPEC.md``.

    Returns
    -------
    str
        Markdown.

    """
    out = [
        "# Wire protocol, version " + str(spec.PROTOCOL_VERSION),
        "",
        "<!-- Generated by `python -m protocol.codegen` from protocol/spec.py and",
        "     protocol/codegen_doc.py: edit those, not this file. -->",
        "",
        "The link between the robot firmware (ATmega328P) and the ground station: framed,",
        "checksummed, versioned, fixed-layout little-endian messages. `protocol/spec.py` is",
        "the one definition; this document, the firmware's C header and the Python codec are",
        "derived from it.",
        "",
        _PROSE_FRAMING,
        _PROSE_DECODER,
        _PROSE_HASHES,
        "## Messages",
        "",
        "Offsets are within the payload (the frame's body starts with the 4-byte header).",
        "Enum-typed fields carry the enum's value as the given integer type.",
        "",
    ]
    for m in MESSAGES:
        out += _message(m)
    out += _params()
    out += _enums()
    out.append(_PROSE_TOOLS)
    return "\n".join(out).rstrip() + "\n"
