# The simulated robot: robot-sim (host C, links the patched libsimavr.a
# statically) and the harness's own test ELFs (avr-gcc).
#
#   make -C firmware/sim            build/robot-sim, build/tests/*.elf, build/libsimphys.so
#   make -C firmware/sim check      the harness self-test (TWI sequence and timing)
#
# The patched simulator comes from build-simavr.sh (Debian's simavr 1.6 with
# patches/avr_twi-timing-and-status.patch), cached under build/.

BUILD    := build
SIMAVR   := $(BUILD)/simavr/simavr
TRIPLET  := $(shell $(CC) -dumpmachine)
LIBSIMAVR := $(SIMAVR)/obj-$(TRIPLET)/libsimavr.a

CFLAGS   ?= -O2 -g
CFLAGS   += -std=gnu11 -Wall -Wextra -Werror
# simavr's own headers are not -Wextra clean: include them as system headers.
CPPFLAGS += -isystem $(SIMAVR)/sim -isystem $(SIMAVR)
# The protocol's generated header: the IMU mounting table (one owner, protocol/imu_mount.py).
PROTO_H  := ../../protocol/c/proto_gen.h
CPPFLAGS += -I../../protocol/c
LDLIBS   += -lelf -lm -lpthread

SRCS := src/main.c src/plant.c src/wip.c src/drive.c src/imu.c src/rng.c src/mpu6050.c \
        src/motors.c src/pty_bridge.c src/control.c src/twi_monitor.c src/stand.c
# The pure-C physics (no simavr), also as a shared library for the Python
# tests (ctypes): the cart, the wheeled robot and its drive.
PHYS_SRCS := src/plant.c src/wip.c src/drive.c
PHYS_LIB  := $(BUILD)/libsimphys.so
OBJS := $(SRCS:src/%.c=$(BUILD)/obj/%.o)

AVR_CC     := avr-gcc
AVR_CFLAGS := -mmcu=atmega328p -DF_CPU=16000000UL -Os -std=gnu99 -Wall -Wextra -Werror \
              -I/usr/include/simavr/avr
AVR_LDFLAGS := -Wl,--undefined=_mmcu,--section-start=.mmcu=0x910000
TEST_ELFS := $(BUILD)/tests/twi_probe.elf $(BUILD)/tests/twi_probe_100k.elf \
             $(BUILD)/tests/uart_flood.elf

all: $(BUILD)/robot-sim $(TEST_ELFS) $(PHYS_LIB)

$(LIBSIMAVR): build-simavr.sh patches/avr_twi-timing-and-status.patch
	./build-simavr.sh
	@touch $@

$(BUILD)/obj/%.o: src/%.c $(wildcard src/*.h) $(PROTO_H) $(LIBSIMAVR)
	@mkdir -p $(dir $@)
	$(CC) $(CPPFLAGS) $(CFLAGS) -c -o $@ $<

$(BUILD)/robot-sim: $(OBJS) $(LIBSIMAVR)
	$(CC) $(CFLAGS) -o $@ $(OBJS) $(LIBSIMAVR) $(LDLIBS)

$(PHYS_LIB): $(PHYS_SRCS) $(wildcard src/*.h)
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -fPIC -shared -o $@ $(PHYS_SRCS) -lm

$(BUILD)/tests/%.elf: tests/%.c
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) $(AVR_LDFLAGS) -o $@ $<

# The same probe at 100 kHz (TWBR = 72): the bus time must scale with TWBR.
$(BUILD)/tests/twi_probe_100k.elf: tests/twi_probe.c
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_CFLAGS) -DPROBE_TWBR=72 $(AVR_LDFLAGS) -o $@ $<

check: all
	$(BUILD)/robot-sim --selftest $(BUILD)/tests/twi_probe.elf

clean:
	rm -rf $(BUILD)/obj $(BUILD)/robot-sim $(BUILD)/tests $(PHYS_LIB)

.PHONY: all check clean
