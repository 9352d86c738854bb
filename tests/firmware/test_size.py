"""Flash and static RAM budgets of the AVR image (avr-size), failing the suite when exceeded."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

# The ATmega328P has 32 KiB of flash, of which the Arduino bootloader keeps 0.5 KiB; 28 KiB
# leaves room to grow. Of its 2 KiB of RAM the stack needs the last 0.5 KiB.
FLASH_BUDGET_BYTES = 28 * 1024
RAM_BUDGET_BYTES = 1536


def _sections(elf: Path) -> dict[str, int]:
    out = subprocess.run(
        ["avr-size", "-A", str(elf)], capture_output=True, text=True, check=True
    ).stdout
    sizes = {}
    for line in out.splitlines():
        m = re.match(r"^(\.\S+)\s+(\d+)\s+\d+$", line.strip())
        if m:
            sizes[m.group(1)] = int(m.group(2))
    return sizes


def test_flash_and_static_ram_within_budget(robot_elf: Path) -> None:
    s = _sections(robot_elf)
    # .mmcu (simavr's MCU tag) is not loaded into the chip; .data occupies flash and RAM.
    flash = s[".text"] + s.get(".data", 0)
    ram = s.get(".data", 0) + s.get(".bss", 0) + s.get(".noinit", 0)
    assert flash <= FLASH_BUDGET_BYTES, f"flash {flash} B > {FLASH_BUDGET_BYTES} B"
    assert ram <= RAM_BUDGET_BYTES, f"static RAM {ram} B > {RAM_BUDGET_BYTES} B"
    # Cross-check with avr-size's own device summary (which leaves .mmcu out).
    summary = subprocess.run(
        ["avr-size", "-C", "--mcu=atmega328p", str(robot_elf)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    program = int(re.search(r"Program:\s+(\d+)", summary).group(1))  # type: ignore[union-attr]
    data = int(re.search(r"Data:\s+(\d+)", summary).group(1))  # type: ignore[union-attr]
    assert program == flash
    assert data == ram


def test_elf_carries_the_simavr_mcu_tag(robot_elf: Path, tmp_path: Path) -> None:
    s = _sections(robot_elf)
    assert s.get(".mmcu", 0) > 0
    raw = tmp_path / "mmcu.bin"
    subprocess.run(
        ["avr-objcopy", "-O", "binary", "--only-section=.mmcu", str(robot_elf), str(raw)],
        check=True,
    )
    tag = raw.read_bytes()
    assert b"atmega328p" in tag
    assert (16_000_000).to_bytes(4, "little") in tag  # AVR_MMCU_TAG_FREQUENCY
    hex_file = robot_elf.with_suffix(".hex")
    assert hex_file.is_file()
    assert hex_file.read_text().startswith(":")
