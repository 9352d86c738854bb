# Firmware of the balancing robot: AVR image and host tests.
#
#   make            build/robot.elf, build/robot.hex (ATmega328P, 16 MHz)
#   make test       host-compiled core + unit tests with ASan/UBSan, then run them
#   make tools      host CLIs used by the pytest reference tests (kf_cli, lqr_cli, ...)
#   make size       avr-size of the image
#   make clean

BUILD   := build
HOST    := $(BUILD)/host
AVROBJ  := $(BUILD)/avr
PROTO   := ../protocol/c

F_CPU   ?= 16000000UL
MCU     := atmega328p

CORE_SRC  := $(wildcard core/*.c)
PROTO_SRC := $(wildcard $(PROTO)/*.c)
HAL_SRC   := $(wildcard hal/avr/*.c)
APP_SRC   := app/main.c app/mmcu.c
CORE_HDR  := $(wildcard core/*.h) $(wildcard $(PROTO)/*.h)

WARN := -std=c99 -Wall -Wextra -Werror

# ---- host (tests, tools) ----------------------------------------------------
HOST_CC     ?= cc
SAN         := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
HOST_CFLAGS := $(WARN) -O1 -g $(SAN) -D_DEFAULT_SOURCE -Icore -I$(PROTO) -Itests -I$(PROTO)/tests
HOST_LIBS   := -lm

HOST_OBJ  := $(patsubst core/%.c,$(HOST)/core/%.o,$(CORE_SRC)) \
             $(patsubst $(PROTO)/%.c,$(HOST)/proto/%.o,$(PROTO_SRC))
TEST_SRC  := $(wildcard tests/test_*.c)
TEST_BIN  := $(patsubst tests/%.c,$(HOST)/%,$(TEST_SRC))
TOOL_SRC  := $(filter-out tools/avr_%,$(wildcard tools/*.c))
TOOL_BIN  := $(patsubst tools/%.c,$(HOST)/%,$(TOOL_SRC))

# ---- AVR --------------------------------------------------------------------
AVR_CC     := avr-gcc
SIMAVR_INC := $(shell pkg-config --cflags-only-I simavr-avr 2>/dev/null || echo -I/usr/include/simavr/avr)
# -mrelax: the linker turns calls/jumps within reach into rcall/rjmp (-300 B of flash, a cycle each).
AVR_EXTRA ?= -flto -mcall-prologues -mrelax
AVR_CFLAGS := $(AVR_EXTRA) $(WARN) -Os -mmcu=$(MCU) -DF_CPU=$(F_CPU) -ffunction-sections -fdata-sections \
              -fshort-enums -Icore -Ihal -I$(PROTO) $(SIMAVR_INC)
# The .mmcu section tells simavr the MCU and clock; keep it although nothing references it.
AVR_LDFLAGS := $(AVR_EXTRA) -mmcu=$(MCU) -Wl,--gc-sections -Wl,--undefined=_mmcu,--section-start=.mmcu=0x910000
AVR_OBJ := $(patsubst %.c,$(AVROBJ)/%.o,$(CORE_SRC) $(HAL_SRC) $(APP_SRC)) \
           $(patsubst $(PROTO)/%.c,$(AVROBJ)/proto/%.o,$(PROTO_SRC))

.PHONY: all test tools size bench fuzz sim clean
# Keep the objects between runs (make would delete them as intermediates).
.SECONDARY:
all: $(BUILD)/robot.elf $(BUILD)/robot.hex

$(BUILD)/robot.elf: $(AVR_OBJ)
	$(AVR_CC) $(AVR_LDFLAGS) -o $@ $^ -lm

$(BUILD)/robot.hex: $(BUILD)/robot.elf
	avr-objcopy -O ihex -R .eeprom -R .mmcu $< $@

$(AVROBJ)/proto/%.o: $(PROTO)/%.c $(CORE_HDR) Makefile
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -c -o $@ $<

$(AVROBJ)/app/mmcu.o: app/mmcu.c
	@mkdir -p $(dir $@)
	$(AVR_CC) $(filter-out -flto,$(AVR_CFLAGS)) -fno-lto -c -o $@ $<

# The flags live here: a changed Makefile rebuilds the image (an old -O/-m mix would not link the same).
$(AVROBJ)/%.o: %.c $(CORE_HDR) hal/hal.h Makefile
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -c -o $@ $<

# Cycle counts of the hot paths, pure CPU (tools/avr_bench.c), in Debian's simavr.
BENCH_OBJ := $(filter-out $(AVROBJ)/app/% $(AVROBJ)/hal/%,$(AVR_OBJ))
$(BUILD)/bench.elf: tools/avr_bench.c $(filter-out $(AVROBJ)/core/robot.o,$(BENCH_OBJ)) core/robot.c
	$(AVR_CC) $(AVR_CFLAGS) '-DROBOT_PROBE(i)=(probe_t[i] = TCNT1)' -include avr/io.h \
	    -include stdint.h -Dprobe_decl $(AVR_LDFLAGS) -o $@ $^ -lm

# The simulated robot (simavr harness) that runs this ELF: firmware/sim/README.md.
sim: $(BUILD)/robot.elf
	$(MAKE) -C sim

bench: $(BUILD)/bench.elf
	simavr -m $(MCU) -f 16000000 $< 2>&1 | grep -v '^Loaded\|^SIMAVR\|sleeping'

size: $(BUILD)/robot.elf
	avr-size -C --mcu=$(MCU) $<

$(HOST)/core/%.o: core/%.c $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -c -o $@ $<

$(HOST)/proto/%.o: $(PROTO)/%.c $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(HOST_CC) $(HOST_CFLAGS) -c -o $@ $<

$(HOST)/test_%: tests/test_%.c $(HOST_OBJ) tests/check.h $(wildcard $(PROTO)/tests/vectors_gen.h)
	$(HOST_CC) $(HOST_CFLAGS) -o $@ $< $(HOST_OBJ) $(HOST_LIBS)

$(HOST)/%: tools/%.c $(HOST_OBJ)
	$(HOST_CC) $(HOST_CFLAGS) -o $@ $< $(HOST_OBJ) $(HOST_LIBS)

tools: $(TOOL_BIN)

test: $(TEST_BIN) $(TOOL_BIN)
	@set -e; for t in $(TEST_BIN); do ./$$t; done

# libFuzzer (clang) on whole iterations fed with arbitrary station bytes; FUZZ_ARGS to tune.
FUZZ_CC   ?= clang
FUZZ_ARGS ?= -runs=30000 -max_len=2048
$(HOST)/fuzz_robot: tests/fuzz_robot.c $(CORE_SRC) $(PROTO_SRC) $(CORE_HDR)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(WARN) -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
	    -Icore -I$(PROTO) -o $@ tests/fuzz_robot.c $(CORE_SRC) $(PROTO_SRC) -lm

fuzz: $(HOST)/fuzz_robot
	$(HOST)/fuzz_robot $(FUZZ_ARGS)

clean:
	rm -rf $(BUILD)
