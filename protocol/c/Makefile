# Host tests, AVR compile check and fuzzing of the C protocol code.
#   make -C protocol/c test         golden vectors + known answers, ASan/UBSan, and the AVR check
#   make -C protocol/c avr-check    compile for the ATmega328P with -Werror, print sizes
#   make -C protocol/c fuzz         libFuzzer on the decoder (FUZZ_ARGS=-runs=200000 by default)
#   make -C protocol/c bit-errors   every 1-, 2- and 3-bit error of a TELEMETRY frame (~23M)
# Generated files (proto_gen.*, tests/vectors_gen.h) come from `python -m protocol.codegen`.

HOST_CC ?= gcc
FUZZ_CC ?= clang
AVR_CC ?= avr-gcc
BUILD := build

WARN := -std=c99 -Wall -Wextra -Werror -pedantic
SAN := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
SRC := proto_frame.c proto_gen.c
HDR := proto_frame.h proto_gen.h
FUZZ_ARGS ?= -runs=200000 -seed=1

.PHONY: test avr-check fuzz bit-errors clean

test: $(BUILD)/test_proto avr-check
	ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 $(BUILD)/test_proto

$(BUILD)/test_proto: tests/test_proto.c tests/vectors_gen.h $(SRC) $(HDR) | $(BUILD)
	$(HOST_CC) $(WARN) -O1 -g $(SAN) -I. -Itests -o $@ tests/test_proto.c $(SRC)

avr-check: | $(BUILD)
	$(AVR_CC) -mmcu=atmega328p -Os -std=c99 -Wall -Wextra -Werror -c proto_frame.c -o $(BUILD)/proto_frame.avr.o
	$(AVR_CC) -mmcu=atmega328p -Os -std=c99 -Wall -Wextra -Werror -c proto_gen.c -o $(BUILD)/proto_gen.avr.o
	avr-size $(BUILD)/proto_frame.avr.o $(BUILD)/proto_gen.avr.o

$(BUILD)/fuzz_decoder: tests/fuzz_decoder.c $(SRC) $(HDR) | $(BUILD)
	$(FUZZ_CC) $(WARN) -O1 -g -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all \
		-I. -o $@ tests/fuzz_decoder.c $(SRC)

fuzz: $(BUILD)/fuzz_decoder $(BUILD)/test_proto
	rm -rf $(BUILD)/corpus && mkdir -p $(BUILD)/corpus
	$(BUILD)/test_proto --write-corpus $(BUILD)/corpus
	$(BUILD)/fuzz_decoder $(FUZZ_ARGS) $(BUILD)/corpus

# Optimised, no sanitizers: 23 million patterns (the sanitized host tests cover the code).
$(BUILD)/bit_errors: tests/bit_errors.c tests/vectors_gen.h $(SRC) $(HDR) | $(BUILD)
	$(HOST_CC) $(WARN) -O2 -I. -Itests -o $@ tests/bit_errors.c $(SRC)

bit-errors: $(BUILD)/bit_errors
	$(BUILD)/bit_errors

$(BUILD):
	mkdir -p $(BUILD)

clean:
	rm -rf $(BUILD)
