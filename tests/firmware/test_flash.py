"""``groundstation flash``: one-line errors for a missing port, avrdude, or a failing avrdude."""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.cli import main
from groundstation.errors import LinkError
from groundstation.flash import FlashError, build_firmware, flash


def test_missing_port_is_a_link_error(tmp_path: Path) -> None:
    port = str(tmp_path / "ttyACM9")
    with pytest.raises(LinkError, match=r"serial port .*ttyACM9 not found"):
        flash(port)


def test_missing_avrdude_is_named(tmp_path: Path) -> None:
    with pytest.raises(FlashError, match="no-such-avrdude not found: install avrdude"):
        flash(str(tmp_path / "ttyACM0"), avrdude="no-such-avrdude")


def test_avrdude_failure_gives_its_last_error_line(robot_elf: Path) -> None:
    # /dev/null exists but is no serial port: the real avrdude gives up at once.
    with pytest.raises(FlashError) as info:
        flash("/dev/null", hex_path=robot_elf.with_suffix(".hex"))
    message = str(info.value)
    assert message.startswith("avrdude failed on /dev/null: ")
    assert "\n" not in message
    assert "programmer" in message or "port" in message


def test_build_gives_the_hex(robot_elf: Path) -> None:
    hex_path = build_firmware()
    assert hex_path == robot_elf.with_suffix(".hex")
    assert hex_path.read_text().splitlines()[-1] == ":00000001FF"


def test_cli_missing_port_one_line_exit_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as info:
        main(["flash", "--serial", str(tmp_path / "ttyUSB7")])
    assert info.value.code == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith("groundstation: serial port ")
    assert "Traceback" not in err


def test_cli_missing_hex(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["flash", "--serial", "/dev/null", "--hex", str(tmp_path / "nope.hex")])
    assert info.value.code == 1
    assert "nope.hex not found" in capsys.readouterr().err


def test_cli_requires_serial(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["flash"])
    assert info.value.code == 2
    assert "serial" in capsys.readouterr().err
