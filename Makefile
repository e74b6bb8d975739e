# nbvmap — one non-recursive build for everything.
#
#   make [all]        libraries and programs (build/nbvmap, build/nbvsim)
#   make test         every cmocka test (unit + integration), after the core purity check
#   make bench        benchmarks (tests/bench), prints numbers, asserts nothing
#   make bench-scale  nbvmap explore on a generated 100 m floor and a 1 km route (slow, bounded)
#   make perf-check   callgrind instruction counts of fixed workloads against the baselines
#   make perf-baseline  re-record those baselines (tests/perf/perf_baseline.txt)
#   make valgrind     memcheck on integration tests (VALGRIND_TESTS)
#   make test-vcan    kernel SocketCAN checks in a qemu VM (tests/vcan/vm.sh)
#   make run          a SIL mission on the default bundled world
#   make fuzz         every libFuzzer target for FUZZ_SECONDS (needs clang)
#   make hdr-check    every header compiles on its own
#   make fmt / fmt-check, make deps, make clean
#
# Variables: BUILD=dir (default build), CC=gcc|clang, SANITIZE=address,undefined, V=1,
# OPT (default -O2 -g), PREFIX/DESTDIR for install.
#
# Layout rule (SPEC 1): firmware -> {drivers, sim, core}; sim -> {drivers, core};
# drivers -> core; core -> nothing. Every .c of a directory goes into that directory's
# library, except the program entry points listed in PROGS.

BUILD    ?= build
CC       ?= cc
OPT      ?= -O2 -g
SANITIZE ?=
PREFIX   ?= /usr/local
DESTDIR  ?=
FUZZ_SECONDS ?= 20
FUZZ_CC  ?= clang

ifeq ($(V),1)
Q :=
else
Q := @
endif

WARN := -std=c11 -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wstrict-prototypes \
	-Wmissing-prototypes -Wvla -Wwrite-strings -Wformat=2 -fno-common -Werror
CPPFLAGS += -I. -D_DEFAULT_SOURCE -D_POSIX_C_SOURCE=200809L
SERIAL_CFLAGS := $(shell pkg-config --cflags libserialport 2>/dev/null)
SERIAL_LIBS   := $(shell pkg-config --libs libserialport 2>/dev/null || echo -lserialport)
CMOCKA_LIBS   := $(shell pkg-config --libs cmocka 2>/dev/null || echo -lcmocka)
# map.yaml (libyaml), bz2/lz4-compressed bag chunks (issue 16)
FMT_LIBS      := $(shell pkg-config --libs yaml-0.1 liblz4 2>/dev/null || echo -lyaml -llz4) -lbz2

ifneq ($(SANITIZE),)
SANFLAGS := -fsanitize=$(SANITIZE) -fno-sanitize-recover=all -fno-omit-frame-pointer
endif

CFLAGS  += $(WARN) $(OPT) $(SANFLAGS) $(SERIAL_CFLAGS) -MMD -MP
LDFLAGS += $(SANFLAGS)
LDLIBS  += $(SERIAL_LIBS) $(FMT_LIBS) -lz -lutil -lpthread -lm

.DELETE_ON_ERROR:
.SECONDARY:

.PHONY: all test test-vcan bench bench-scale cross valgrind run fuzz hdr-check fmt fmt-check deps deps-check \
	clean check-core install perf-check perf-baseline

PROGS := $(basename $(notdir $(wildcard firmware/nbvmap.c firmware/nbvsim.c)))
PROG_SRCS := $(PROGS:%=firmware/%.c)

CORE_SRCS    := $(sort $(wildcard core/*.c))
DRIVERS_SRCS := $(sort $(wildcard drivers/*.c))
SIM_SRCS     := $(sort $(wildcard sim/*.c))
FW_SRCS      := $(filter-out $(PROG_SRCS),$(sort $(wildcard firmware/*.c)))
LIB_SRCS     := $(CORE_SRCS) $(DRIVERS_SRCS) $(SIM_SRCS) $(FW_SRCS)

obj = $(patsubst %.c,$(BUILD)/%.o,$(1))

LIBS := $(BUILD)/libfirmware.a $(BUILD)/libsim.a $(BUILD)/libdrivers.a $(BUILD)/libcore.a

UNIT_SRCS  := $(sort $(wildcard tests/unit/test_*.c))
INTEG_SRCS := $(sort $(wildcard tests/integration/test_*.c))
BENCH_SRCS := $(sort $(wildcard tests/bench/bench_*.c))
FUZZ_SRCS  := $(sort $(wildcard tests/fuzz/fuzz_*.c))
TEST_HELP_SRCS := $(sort $(wildcard tests/support/*.c))

TEST_BINS  := $(patsubst tests/%.c,$(BUILD)/tests/%,$(UNIT_SRCS) $(INTEG_SRCS))
BENCH_BINS := $(patsubst tests/bench/%.c,$(BUILD)/bench/%,$(BENCH_SRCS))
PROG_BINS  := $(PROGS:%=$(BUILD)/%)

all: $(BUILD)/.deps-ok $(PROG_BINS) $(BUILD)/nbvmap.1

# The man page, generated from the tables that drive --help (nbvmap --man).
$(BUILD)/nbvmap.1: $(BUILD)/nbvmap
	@$(if $(Q),echo "  MAN     $@")
	$(Q)$(BUILD)/nbvmap --man > $@

# ---- dependencies (Debian packages) -------------------------------------------------
deps:
	$(Q)sh tests/deps.sh install
deps-check $(BUILD)/.deps-ok:
	$(Q)sh tests/deps.sh check
	$(Q)mkdir -p $(BUILD) && touch $(BUILD)/.deps-ok

# ---- compile ------------------------------------------------------------------------
$(BUILD)/%.o: %.c | $(BUILD)/.deps-ok
	@mkdir -p $(@D)
	@$(if $(Q),echo "  CC      $<")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

define archive
	@mkdir -p $(@D)
	@$(if $(Q),echo "  AR      $@")
	$(Q)rm -f $@ && ar rcs $@ $^
endef
$(BUILD)/libcore.a: $(call obj,$(CORE_SRCS)) ; $(archive)
$(BUILD)/libdrivers.a: $(call obj,$(DRIVERS_SRCS)) ; $(archive)
$(BUILD)/libsim.a: $(call obj,$(SIM_SRCS)) ; $(archive)
$(BUILD)/libfirmware.a: $(call obj,$(FW_SRCS)) ; $(archive)

$(PROG_BINS): $(BUILD)/%: $(BUILD)/firmware/%.o $(LIBS)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) -o $@ $< $(LIBS) $(LDLIBS)

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(call obj,$(TEST_HELP_SRCS)) $(LIBS)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) -o $@ $< $(call obj,$(TEST_HELP_SRCS)) $(LIBS) $(CMOCKA_LIBS) $(LDLIBS)

$(BUILD)/bench/%: $(BUILD)/tests/bench/%.o $(LIBS)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) -o $@ $< $(LIBS) $(LDLIBS)

# ---- test ---------------------------------------------------------------------------
# core/ must not reference the heap, stdio or clocks (SPEC 1).
CORE_FORBIDDEN := malloc calloc realloc free printf fprintf sprintf snprintf puts fopen \
	fwrite fread time clock clock_gettime gettimeofday
check-core: $(call obj,$(CORE_SRCS))
	$(Q)bad=$$(nm -u $^ 2>/dev/null | awk '{print $$NF}' | sed 's/@.*//' | sort -u | \
		grep -xE '$(subst $(eval) ,|,$(CORE_FORBIDDEN))'); \
	if [ -n "$$bad" ]; then echo "core/ uses forbidden symbols: $$bad"; exit 1; fi; \
	echo "core purity: no heap, stdio or clock symbols in $(words $^) core objects"

test: check-core $(TEST_BINS) $(PROG_BINS)
	$(Q)sh tests/run.sh $(BUILD) $(TEST_BINS)

# Integration tests under valgrind memcheck. The real-time link tests (LMS on a pty at
# line rate, slcan, the wire rig's fault tests) are left out: valgrind's 20-50x slowdown
# changes the timing they test, and ASan+UBSan already covers their memory. test_slam runs
# the graph over the whole ACES log three times (tens of minutes under valgrind; ASan+UBSan
# covers it too).
VALGRIND ?= valgrind
VALGRIND_SKIP := test_lms_pty test_lms_cli test_robuter_slcan test_wire_cli \
	test_wire_faults_can test_wire_faults_lms test_wire_mission test_slam
VALGRIND_BINS := $(filter-out $(addprefix $(BUILD)/tests/integration/,$(VALGRIND_SKIP)), \
	$(patsubst tests/%.c,$(BUILD)/tests/%,$(INTEG_SRCS)))
valgrind: $(VALGRIND_BINS) $(PROG_BINS)
	$(Q)NBV_TEST_WRAPPER="$(VALGRIND) -q --error-exitcode=9 --leak-check=full \
		--errors-for-leak-kinds=definite" sh tests/run.sh $(BUILD) $(VALGRIND_BINS)

# Real kernel SocketCAN: Debian's kernel under qemu with vcan, can-utils as the peer. The
# script's 77 (it printed "SKIP vcan-vm: why": qemu cannot run on this host) is not an error.
VCAN_BINS := $(PROG_BINS) $(BUILD)/tests/integration/test_vcan $(BUILD)/tests/vcan/map_error
test-vcan: $(VCAN_BINS)
	$(Q)sh tests/vcan/vm.sh $(BUILD) || { rc=$$?; [ $$rc = 77 ]; }

bench: $(BENCH_BINS) $(PROG_BINS)
	$(Q)for b in $(BENCH_BINS); do echo "== $$b"; NBV_BUILD=$(BUILD) $$b || exit 1; done
	$(Q)if command -v $(CROSS_CC) >/dev/null; then $(MAKE) --no-print-directory cross; \
		else echo "cross: $(CROSS_CC) not installed, Cortex-M4F build skipped"; fi

# ---- instruction-count guard (issue 18) ----------------------------------------------
# Fixed workloads (tests/perf/perf_work.c) under callgrind; a count more than PERF_TOL %
# above tests/perf/perf_baseline.txt fails. Counts depend on the compiler: the baselines
# are for the default build (gcc, OPT -O2 -g); re-record with make perf-baseline.
PERF_TOL ?= 3
PERF_WORK := $(BUILD)/perf/perf_work
$(PERF_WORK): $(BUILD)/tests/perf/perf_work.o $(LIBS)
	@mkdir -p $(@D)
	@$(if $(Q),echo "  LD      $@")
	$(Q)$(CC) $(LDFLAGS) -o $@ $< $(LIBS) $(LDLIBS)
perf-check: $(PERF_WORK)
	$(Q)PERF_TOL=$(PERF_TOL) sh tests/perf/perf_check.sh check $(PERF_WORK)
perf-baseline: $(PERF_WORK)
	$(Q)sh tests/perf/perf_check.sh record $(PERF_WORK)

# Scale (issue 18 item 3): nbvmap explore on a generated 100 x 100 m floor and a 1 km route
# (tests/bench/bench_scale.py; NBV_SCALE_STEPS bounds each mission, default 400 steps).
bench-scale: $(PROG_BINS)
	$(Q)python3 tests/bench/bench_scale.py $(BUILD)

run: all
	$(Q)./$(BUILD)/nbvmap explore --out out --overwrite && \
		echo "report: out/report.html  map: out/map.txt  picture: out/map.svg  log: out/run.jsonl"

# ---- fuzz (clang libFuzzer; own object tree) ----------------------------------------
FUZZ_DIR  := $(BUILD)/fuzz
FUZZ_FLAGS := -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=all -g -O1
FUZZ_LIB_OBJS := $(patsubst %.c,$(FUZZ_DIR)/obj/%.o,$(LIB_SRCS))
FUZZ_BINS := $(patsubst tests/fuzz/%.c,$(FUZZ_DIR)/%,$(FUZZ_SRCS))
$(FUZZ_DIR)/obj/%.o: %.c | $(BUILD)/.deps-ok
	@mkdir -p $(@D)
	@$(if $(Q),echo "  FUZZCC  $<")
	$(Q)$(FUZZ_CC) $(CPPFLAGS) $(WARN) $(SERIAL_CFLAGS) $(FUZZ_FLAGS) -MMD -MP -c $< -o $@
$(FUZZ_DIR)/%: $(FUZZ_DIR)/obj/tests/fuzz/%.o $(FUZZ_LIB_OBJS)
	@$(if $(Q),echo "  FUZZLD  $@")
	$(Q)$(FUZZ_CC) -fsanitize=fuzzer,address,undefined -o $@ $^ $(LDLIBS)
# A checkpoint is ~1.05 MiB (the 2048 x 2048 raster): the fuzzer must be allowed whole ones
# (its seed tests/fuzz/corpus/fuzz_checkpoint/mission_office_2steps is a real one).
FUZZ_CKPT_MAX_LEN ?= 1200000
fuzz: $(FUZZ_BINS)
	$(Q)for f in $(FUZZ_BINS); do n=$$(basename $$f); c=tests/fuzz/corpus/$$n; \
		mkdir -p $(FUZZ_DIR)/corpus/$$n; \
		echo "== fuzz $$n for $(FUZZ_SECONDS) s"; \
		$$f -max_total_time=$(FUZZ_SECONDS) -print_final_stats=1 \
			$$( [ $$n = fuzz_checkpoint ] && echo -max_len=$(FUZZ_CKPT_MAX_LEN) ) \
			$(FUZZ_DIR)/corpus/$$n \
			$$( [ -d $$c ] && echo $$c ) 2>&1 | tail -n 12 || exit 1; done

# ---- portability: the core for a Cortex-M4F (no heap, freestanding; compiled, not run) ---
CROSS_CC    ?= arm-none-eabi-gcc
CROSS_SIZE  ?= arm-none-eabi-size
CROSS_NM    ?= arm-none-eabi-nm
CROSS_FLAGS := -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -ffreestanding \
	-Os -ffunction-sections -fdata-sections
CROSS_DIR   := $(BUILD)/cortex-m4
CROSS_OBJS  := $(patsubst %.c,$(CROSS_DIR)/%.o,$(CORE_SRCS))
$(CROSS_DIR)/%.o: %.c
	@mkdir -p $(@D)
	@$(if $(Q),echo "  ARMCC   $<")
	$(Q)$(CROSS_CC) -I. $(WARN) $(CROSS_FLAGS) -c $< -o $@
cross: $(CROSS_OBJS) $(CROSS_DIR)/tests/cross/sizes.o
	@echo "core/ for Cortex-M4F ($(CROSS_CC) $(CROSS_FLAGS)): code and data per object"
	$(Q)$(CROSS_SIZE) -t $(CROSS_OBJS)
	@echo "state structures at the default capacities (bytes, on the target):"
	$(Q)$(CROSS_NM) -S --size-sort $(CROSS_DIR)/tests/cross/sizes.o | \
		while read -r addr size kind name; do \
			printf '  %-28s %10d\n' "$${name#nbv_sizeof_}" "$$((0x$$size))"; done

# ---- headers, format ----------------------------------------------------------------
HDRS := $(sort $(wildcard core/*.h drivers/*.h sim/*.h firmware/*.h))
HDR_OKS := $(patsubst %.h,$(BUILD)/hdr/%.ok,$(HDRS))
$(BUILD)/hdr/%.ok: %.h
	@mkdir -p $(@D)
	@$(if $(Q),echo "  HDR     $<")
	$(Q)echo '#include "$<"' | $(CC) $(CPPFLAGS) $(WARN) $(SERIAL_CFLAGS) -fsyntax-only -x c - \
		&& touch $@
hdr-check: $(HDR_OKS)

FMT_FILES = $(sort $(wildcard core/*.[ch] drivers/*.[ch] sim/*.[ch] firmware/*.[ch] \
	tests/*/*.[ch]))
fmt:
	$(Q)clang-format -i $(FMT_FILES)
fmt-check:
	$(Q)clang-format --dry-run -Werror $(FMT_FILES) && echo "format: clean"

# ---- install, clean -----------------------------------------------------------------
# Programs, bundled worlds (found by `--world NAME` via PREFIX/share/nbvmap/worlds), the
# example robot configuration, the systemd unit and the udev rule example.
SYSCONFDIR ?= /etc
install: all
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/share/nbvmap/worlds \
		$(DESTDIR)$(PREFIX)/share/doc/nbvmap $(DESTDIR)$(SYSCONFDIR)/nbvmap \
		$(DESTDIR)$(PREFIX)/lib/systemd/system $(DESTDIR)$(PREFIX)/lib/udev/rules.d \
		$(DESTDIR)$(PREFIX)/share/man/man1
	install -m 755 $(PROG_BINS) $(DESTDIR)$(PREFIX)/bin/
	install -m 644 $(BUILD)/nbvmap.1 $(DESTDIR)$(PREFIX)/share/man/man1/
	install -m 644 $(wildcard sim/worlds/*.world sim/worlds/*.yaml sim/worlds/*.pgm \
		sim/worlds/README.md) $(DESTDIR)$(PREFIX)/share/nbvmap/worlds/
	install -m 644 README.md firmware/deploy/robot.conf $(DESTDIR)$(PREFIX)/share/doc/nbvmap/
	install -m 644 firmware/deploy/robot.conf $(DESTDIR)$(SYSCONFDIR)/nbvmap/robot.conf.example
	sed 's|/usr/local/bin/nbvmap|$(PREFIX)/bin/nbvmap|' firmware/deploy/nbvmap.service > \
		$(DESTDIR)$(PREFIX)/lib/systemd/system/nbvmap.service
	install -m 644 firmware/deploy/99-sick-lms.rules $(DESTDIR)$(PREFIX)/lib/udev/rules.d/

clean:
	rm -rf $(BUILD) out

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
