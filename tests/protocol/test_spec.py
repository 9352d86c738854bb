"""The spec tables, the message Structs derived from them, codegen and SPEC.md."""

from __future__ import annotations

import hashlib
import json
import re
import struct
from pathlib import Path

import msgspec
import pytest

from protocol import codegen, messages, spec
from protocol.messages import Params, check_params, params_hash
from protocol.spec import MESSAGES, PARAM_FIELDS, MsgId, ParamStatus

SPEC_MD = Path(spec.__file__).with_name("SPEC.md")


def test_message_ids_and_sizes_follow_the_contract() -> None:
    ids = {m.name: int(m.msg_id) for m in MESSAGES}
    assert ids == {
        "HELLO": 0x01,
        "TELEMETRY": 0x02,
        "PARAM_ACK": 0x03,
        "COMMAND_ACK": 0x04,
        "EVENT": 0x05,
        "PARAM_SET": 0x10,
        "PARAM_GET": 0x11,
        "COMMAND": 0x12,
    }
    sizes = {m.name: spec.payload_size(m) for m in MESSAGES}
    # TELEMETRY: the contract's 56 bytes plus the drive's 8 (drive_sat, batt_mv, two duties).
    assert sizes == {
        "HELLO": 22,
        "TELEMETRY": 64,
        "PARAM_ACK": 130,
        "COMMAND_ACK": 5,
        "EVENT": 34,
        "PARAM_SET": 124,
        "PARAM_GET": 2,
        "COMMAND": 7,
    }
    assert spec.PARAMS_SIZE == 122
    for m in MESSAGES:
        assert spec.HEADER_SIZE + spec.payload_size(m) + spec.CRC_SIZE <= spec.BODY_MAX


def test_enums_follow_the_contract() -> None:
    assert [(e.name, e.value) for e in spec.Mode] == [
        ("DISARMED", 0),
        ("CALIBRATING", 1),
        ("READY", 2),
        ("ARMED", 3),
        ("FAULT", 4),
    ]
    assert spec.MODE_NAMES == {
        spec.Mode.DISARMED: "disarmed",
        spec.Mode.CALIBRATING: "calibrating",
        spec.Mode.READY: "ready",
        spec.Mode.ARMED: "armed",
        spec.Mode.FAULT: "fault",
    }
    assert spec.Fault.WATCHDOG == 6 and spec.Fault.ENCODER == 5
    assert int(spec.Fault.RUNAWAY) == 7 and int(spec.CommandStatus.REFUSED_WIRING) == 7
    assert spec.ARM_ARG_UNCONFIRMED_WIRING == 1.0
    assert spec.Command.PING == 7 and spec.Command.ARM == 1
    assert spec.CommandStatus.EEPROM_ERROR == 5
    assert spec.Command.NUDGE == 8 and spec.CommandStatus.INVALID_ARG == 6
    assert spec.ParamStatus.UNSTABLE == 6 and spec.ParamStatus.REFUSED_MODE == 4
    assert spec.ParamSource.EEPROM_CORRUPT_DEFAULTS == 2
    assert spec.ResetCause.UNKNOWN == 5 and spec.ResetCause.SOFTWARE == 4
    assert spec.EventCode.ENCODER_FALLBACK == 10 and spec.EventCode.CALIBRATION_DONE == 9
    assert [e.value for e in spec.EventLevel] == [1, 2, 3, 4]


def test_params_table_follows_the_contract() -> None:
    table = {p.name: (p.wire_type, p.default, p.min, p.max) for p in PARAM_FIELDS}
    assert list(table) == [
        "k_x", "k_xdot", "k_phi", "k_phidot", "q_x", "q_xdot", "q_phi", "q_phidot", "r",
        "kf_q_angle", "kf_q_bias", "kf_r", "u_max", "arm_window_deg", "tilt_cutoff_deg",
        "wheel_radius_m", "loop_hz", "enc_cpr", "motor_r_ohm", "motor_kt_nm_per_a", "gear_ratio",
        "gear_eff", "motor_friction_nm", "batt_v", "batt_divider", "drive_drop_v", "drive_mode",
        "imu_mount", "wiring_reversed", "wiring_confirmed", "wheel_speed_max_mps", "excite_amp_n",
        "runaway_ms", "excite_bit_ms", "excite_seed",
    ]  # fmt: skip
    assert table["k_phi"] == ("f32", 29.6942, 0.0, 500.0)
    assert table["k_phidot"] == ("f32", 4.1158, 0.0, 100.0)
    assert table["q_phi"] == ("f32", 1650.0, 0.0, 1e6)
    assert table["r"] == ("f32", 3.0, 1e-4, 1e6)
    assert table["loop_hz"] == ("u16", 500, 100, 1000)
    assert table["enc_cpr"] == ("u16", 1496, 1, 60000)
    # The drive's motor model; the defaults are the robot file's (groundstation/robots/paper.toml).
    assert table["motor_r_ohm"] == ("f32", 4.0, 0.1, 100.0)
    assert table["motor_kt_nm_per_a"] == ("f32", 0.0107, 1e-4, 1.0)
    assert table["gear_ratio"] == ("f32", 34.0, 1.0, 1000.0)
    assert table["gear_eff"] == ("f32", 0.75, 0.1, 1.0)
    assert table["motor_friction_nm"] == ("f32", 0.0018, 0.0, 0.5)
    assert table["batt_v"] == ("f32", 11.1, 3.0, 30.0)
    assert table["batt_divider"] == ("f32", 4.0, 0.0, 20.0)
    assert table["drive_drop_v"] == ("f32", 1.8, 0.0, 5.0)
    assert table["drive_mode"] == ("u16", 1, 0, 1)  # the DC-motor drive: a real robot's
    # The wiring: a code of protocol.imu_mount (0 standard), four WiringFlag bits, and the
    # confirmation a robot without a saved image boots without (firmware/core/params.h).
    assert table["imu_mount"] == ("u16", 0, 0, 23)
    assert table["wiring_reversed"] == ("u16", 0, 0, 15)
    assert table["wiring_confirmed"] == ("u16", 1, 0, 1)
    assert [f.value for f in spec.WiringFlag] == [1, 2, 4, 8]
    # The runaway guard and the identification excitation (0 N: off by default).
    assert table["wheel_speed_max_mps"] == ("f32", 2.5, 0.1, 20.0)
    assert table["runaway_ms"] == ("u16", 500, 10, 10000)
    assert table["excite_amp_n"] == ("f32", 0.0, 0.0, 3.0)
    assert table["excite_bit_ms"] == ("u16", 20, 2, 1000)
    assert table["excite_seed"] == ("u16", 1, 1, 65535)
    # Every f32 at a multiple of 4: the C struct has no padding (test_c packs it as one).
    offset = 0
    for p in PARAM_FIELDS:
        assert p.wire_type == "u16" or offset % 4 == 0, p.name
        offset += spec.WIRE_SIZES[p.wire_type]
    for p in PARAM_FIELDS:
        assert p.min <= p.default <= p.max, p.name


def test_structs_match_the_spec_field_for_field() -> None:
    for m in MESSAGES:
        cls = getattr(messages, m.struct_name)
        assert cls.__struct_fields__ == tuple(f.name for f in m.fields), m.name
        assert cls.__struct_config__.frozen, m.name
    assert Params.__struct_fields__ == tuple(p.name for p in PARAM_FIELDS)
    t = messages.Telemetry(*range(24))
    with pytest.raises(AttributeError):
        t.u = 1.0  # type: ignore[misc]


def test_spec_hash_is_sha256_of_the_canonical_json() -> None:
    text = spec.canonical_json()
    doc = json.loads(text)
    assert json.dumps(doc, sort_keys=True, separators=(",", ":")) == text
    assert doc["version"] == spec.PROTOCOL_VERSION
    assert [m["name"] for m in doc["messages"]] == [m.name for m in MESSAGES]
    digest = hashlib.sha256(text.encode()).digest()
    assert struct.unpack("<I", digest[:4])[0] == spec.SPEC_HASH
    assert f"0x{spec.SPEC_HASH:08X}UL" in (codegen.C_DIR / "proto_gen.h").read_text()


def test_command_bounds_are_in_the_hash_the_header_and_the_doc() -> None:
    # A robot built with other bounds refuses other commands: the handshake must tell.
    assert spec.NUDGE_MAX_M == 0.10
    assert json.loads(spec.canonical_json())["commands"] == {
        "nudge_max_m": 0.10,
        "arm_arg_unconfirmed_wiring": 1.0,
        "motor_test_duty_max": 0.5,
        "motor_test_hold_ms": 250,
    }
    header = (codegen.C_DIR / "proto_gen.h").read_text()
    assert "#define PROTO_NUDGE_MAX_M 0.1f" in header
    assert "#define PROTO_MOTOR_TEST_DUTY_MAX 0.5f" in header
    assert "#define PROTO_MOTOR_TEST_HOLD_MS 250u" in header
    assert "PROTO_CMD_MOTOR_TEST_LEFT = 9," in header
    assert "PROTO_CMD_NUDGE = 8," in header and "PROTO_CMD_STATUS_INVALID_ARG = 6," in header
    doc = (codegen.PROTOCOL_DIR / "SPEC.md").read_text()
    assert "| 8 | NUDGE | arg = setpoint shift in m" in doc
    assert "| 6 | INVALID_ARG | arg not finite or out of range" in doc


def test_params_hash_is_fnv1a_of_the_packed_block() -> None:
    p = Params.defaults()
    packed = messages.pack_params(p)
    assert len(packed) == spec.PARAMS_SIZE
    h = 2166136261
    for b in packed:
        h = ((h ^ b) * 16777619) % 2**32
    assert params_hash(p) == h
    # FNV-1a of the empty input is its offset basis, and one changed byte changes the hash.
    other = msgspec.structs.replace(p, loop_hz=501)
    assert params_hash(other) != params_hash(p)


def test_defaults_are_f32_rounded_and_valid() -> None:
    p = Params.defaults()
    assert p.k_phi == struct.unpack("<f", struct.pack("<f", 29.6942))[0]
    assert p.loop_hz == 500 and isinstance(p.loop_hz, int)
    assert check_params(p) == (ParamStatus.OK, messages.FIELD_NOT_APPLICABLE)


@pytest.mark.parametrize("index", range(len(PARAM_FIELDS)))
def test_check_params_flags_the_first_bad_field(index: int) -> None:
    field = PARAM_FIELDS[index]
    p = Params.defaults()
    at_max = msgspec.structs.replace(p, **{field.name: field.max})
    assert check_params(at_max) == (ParamStatus.OK, 0xFF)
    if field.wire_type == "f32":
        over = field.max * 1.001 + 1e-3
        nan = msgspec.structs.replace(p, **{field.name: float("nan")})
        assert check_params(nan) == (ParamStatus.NOT_FINITE, index)
        inf = msgspec.structs.replace(p, **{field.name: float("-inf")})
        assert check_params(inf) == (ParamStatus.NOT_FINITE, index)
    else:
        over = int(field.max) + 1
    too_big = msgspec.structs.replace(p, **{field.name: over})
    assert check_params(too_big) == (ParamStatus.OUT_OF_BOUNDS, index)


def test_codegen_check_passes_on_the_checked_in_files() -> None:
    assert codegen.main(["--check"]) == 0


def test_codegen_check_detects_stale_and_missing_files(tmp_path: Path) -> None:
    target = tmp_path / "gen.h"
    files = {target: lambda: "/* generated */\n"}
    assert codegen.generate(check=True, files=files) == [target]  # missing
    assert not target.exists()
    assert codegen.generate(check=False, files=files) == [target]  # written
    assert codegen.generate(check=True, files=files) == []
    target.write_text("/* edited by hand */\n")
    assert codegen.generate(check=True, files=files) == [target]


def test_generated_header_has_the_contract_names() -> None:
    header = (codegen.C_DIR / "proto_gen.h").read_text()
    for name in (
        "PROTO_VERSION",
        "PROTO_SPEC_HASH",
        "PROTO_MSG_TELEMETRY",
        "PROTO_MODE_ARMED",
        "PROTO_FAULT_TILT",
        "PROTO_CMD_ARM",
        "PROTO_CMD_STATUS_OK",
        "PROTO_PARAM_STATUS_OUT_OF_BOUNDS",
        "PROTO_EVENT_BOOT",
        "PROTO_LEVEL_INFO",
        "PROTO_PARAM_SOURCE_EEPROM",
        "PROTO_RESET_WATCHDOG",
        "proto_hello_t",
        "proto_telemetry_t",
        "proto_params_t",
        "proto_param_set_t",
        "proto_param_ack_t",
        "PROTO_TELEMETRY_LEN 64u",
        "PROTO_PARAM_K_PHI_DEFAULT",
        "PROTO_PARAM_K_PHI_MIN",
        "PROTO_PARAM_K_PHI_MAX",
        "PROTO_PARAM_COUNT 35u",
        "PROTO_IMU_MOUNT_TABLE(X)",
        "PROTO_WIRING_MOTOR_LEFT",
        "PROTO_ARM_ARG_UNCONFIRMED_WIRING",
        "PROTO_PARAMS_TABLE(X)",
        "size_t proto_pack_telemetry(const proto_telemetry_t *msg, uint8_t *out);",
        "int proto_unpack_param_set(const uint8_t *in, size_t len, proto_param_set_t *msg);",
        "uint32_t proto_params_hash(const proto_params_t *p);",
    ):
        assert name in header, name
    source = (codegen.C_DIR / "proto_gen.c").read_text()
    assert "#include <avr" not in header + source
    for call in re.findall(r"memcpy\(([^;]*)\);", source):
        args = [a.strip() for a in call.split(",")]
        assert not {"msg", "&msg", "p", "*p", "*msg"} & set(args), f"struct copied: {call}"


def test_spec_md_documents_every_message_and_field() -> None:
    text = SPEC_MD.read_text(encoding="utf-8")
    for m in MESSAGES:
        assert m.name in text, m.name
        assert f"0x{int(m.msg_id):02X}" in text, m.name
        for f in m.fields:
            assert f"`{f.name}`" in text, f"{m.name}.{f.name}"
    for p in PARAM_FIELDS:
        assert f"`{p.name}`" in text, p.name
    for enum in (spec.Mode, spec.Fault, spec.Command, spec.CommandStatus, spec.ParamStatus,
                 spec.ParamSource, spec.ResetCause, spec.EventCode, spec.EventLevel,
                 spec.WiringFlag):  # fmt: skip
        for member in enum:
            assert member.name in text, f"{enum.__name__}.{member.name}"
    assert f"0x{spec.SPEC_HASH:08X}" in text, "SPEC.md states the current SPEC_HASH"
    assert MsgId.TELEMETRY.name in text
