# The C port of the monitor core. `make` builds the host shared library the tests load (build/host/libidm.so)
# and the host vector runner; `make target` cross-compiles the Cortex-M4F vector runner (build/m4u/vecrun.elf) and the
# core's target objects (build/m4/).
# Build output goes to build/ (git-ignored); nothing prebuilt is committed.

CORE_SRC := frames.c supervision.c input_check.c cusum.c dtc.c manifold.c uio.c smo.c model_fdi.c lda_detector.c learned_image.c obd_service.c monitor.c cal_default.c
# the UDS services (ISO 14229-1 10 14 19 3E and service 22's J1979-2 DIDs F4xx / F6xx / F8xx: OBD on UDS), a build
# option (IDM_WITH_UDS, obd_service.h): in the host library, the host runner and the target vector runner (build/m4u/:
# every vector file has UDS requests), not in the core's target objects (build/m4/), whose J1979 handler
# (idm_obd_j1979) answers alone; build/m4u/'s objects other than obd_service.o and uds_service.o are build/m4/'s
# byte for byte (the option is read by obd_service.c alone: tests/cport/test_uds_option.py)
UDS_SRC := uds_service.c
UDS_DEF := -DIDM_WITH_UDS=1
# the fault estimator, a build option (IDM_WITH_ESTIMATOR, monitor.h): in the host library (`--core c`, its
# vectors), not in the target image (build/m4/); build/m4e/ is the target build with it, for its ROM figure
EST_SRC := fault_estimator.c
EST_DEF := -DIDM_WITH_ESTIMATOR=1
# the scaled (double) conveniences of the frame codec and the DTC memory with their scalings (cal_scaled.c,
# generated): host tools, tests and the block-level target vectors; the monitor works on raw values, so they are
# not part of the target's core
SCALED_SRC := frames_scaled.c dtc_scaled.c cal_scaled.c
# batch entry points: for the host library (evaluation, benchmarks), not part of the target's core
BATCH_SRC := batch.c
# the blocks' entry points that no monitor path reaches (the frame encoder, the CRC over n bytes, the counter
# classification, supervision's telemetry, the learned image's capture count): the host's and the tests', not in a
# firmware image (a linked image drops them: --gc-sections), so not among the core's objects
HOSTX_SRC := host_entries.c
# the monitor's calibration of the table (generated: idm_mon_cal_default), for the library, the vector runners, the
# profile trainer and the image; an integrator's own calibration, so not in the core's objects (its size is printed
# apart: target_figures.py)
MONCAL_SRC := mon_cal_default.c
HDRS := $(wildcard *.h)
WARN := -std=c99 -Wall -Wextra -Wpedantic -Wconversion -Wshadow -Werror -ffp-contract=off -fno-math-errno

HOST_CC := gcc
# -O3 with link-time optimisation over the whole library (the blocks inlined into the monitor step across their
# files): the monitor step's host figure (docs/porting.md, "Figures on this host"); the bits are the same as at -O2
# (no contraction, no reassociation: the differential tests and the benchmark compare them). Without the
# straight-line vectoriser: on the monitor step it packs a few scalar stores and updates into vector registers
# with more shuffles than it saves (about 20 more instructions a call)
HOST_CFLAGS := $(WARN) -O3 -flto=auto -fPIC -fno-semantic-interposition -fno-tree-slp-vectorize
# calls inside the library bind to its own definitions (no PLT indirection per block call)
HOST_LDFLAGS := -Wl,-Bsymbolic
B := build
# Profile-guided optimisation of the host library (`make PGO=0` builds it without): the library's sources are
# compiled instrumented and linked into a training program (target/pgo_train.c: a frame stream of its own through
# the host's entry points) that records how often each branch goes which way; then compiled again with that
# profile and linked into the library. The profile orders the blocks and gives the registers to the paths the
# frames take; it changes no result (no floating-point option comes with it; the differential tests and the
# benchmark's agreement check run on this library)
PGO ?= 1
HOST_SRC := $(CORE_SRC) $(UDS_SRC) $(EST_SRC) $(SCALED_SRC) $(HOSTX_SRC) $(BATCH_SRC) $(MONCAL_SRC) target/abi.c
HOST_OBJ := $(patsubst %.c,$(B)/host/obj/%.o,$(HOST_SRC))
PGO_DIR := $(abspath $(B)/host/pgo)
HOST_COMPILE := $(HOST_CC) $(HOST_CFLAGS) $(EST_DEF) $(UDS_DEF) -I.

ARM_CC := arm-none-eabi-gcc
ARM_SIZE := arm-none-eabi-size
ARM_FLAGS := -mcpu=cortex-m4 -mthumb -mfpu=fpv4-sp-d16 -mfloat-abi=hard
ARM_CFLAGS := $(WARN) -Os $(ARM_FLAGS) -ffunction-sections -fdata-sections

# The fixed-point build (fixed/: integer only, no float type): the host library and runner, the Cortex-M3 runner
# (QEMU mps2-an385, soft-float ABI, no FPU) and the check that no floating-point routine is referenced.
FIXED_SRC := fixed/model_fdi_q.c fixed/lda_q.c fixed/monitor_q.c fixed/qcal_default.c
# the fixed-point fault estimator (fixed/estimator_q.c), a build option of the fixed-point monitor
# (IDQ_WITH_ESTIMATOR, fixed/monitor_q.h): in the host library (`--core c-fixed`), not in the Cortex-M3 image
FIXED_EST_SRC := fixed/estimator_q.c
FIXED_EST_DEF := -DIDQ_WITH_ESTIMATOR=1
# the float port's integer blocks (frame codec, supervision, DTC memory), compiled with IDM_INTEGER_ONLY: their
# headers then leave out the scaled (double) declarations
FIXED_SHARED := frames.c supervision.c dtc.c
FIXED_INC := -DIDM_INTEGER_ONLY -I. -Ifixed
FIXED_HDRS := $(wildcard fixed/*.h) frames.h supervision.h dtc.h csem.h layouts.h
FIXED_WARN := $(WARN) -Werror=double-promotion -Werror=float-conversion -Werror=float-equal
M3_FLAGS := -mcpu=cortex-m3 -mthumb -mfloat-abi=soft
M3_CFLAGS := $(FIXED_WARN) -Os -g $(M3_FLAGS) -ffunction-sections -fdata-sections
FIXED_M3_OBJ := $(patsubst fixed/%.c,$(B)/m3/%.o,$(FIXED_SRC)) $(patsubst %.c,$(B)/m3/shared/%.o,$(FIXED_SHARED))

.PHONY: all host target profile-target size objects ubsan clean fixed-host fixed-target fixed-check fixed-ubsan \
	fixed-target-est

all: host
host: $(B)/host/libidm.so $(B)/host/vecrun

ifeq ($(PGO),1)
$(B)/host/libidm.so: $(HOST_SRC) target/pgo_train.c $(HDRS) Makefile
	@mkdir -p $(B)/host/obj/target
	@rm -rf $(PGO_DIR)
	@for f in $(HOST_SRC); do $(HOST_COMPILE) -fprofile-generate=$(PGO_DIR) -c $$f -o $(B)/host/obj/$${f%.c}.o || exit 1; done
	$(HOST_COMPILE) -fprofile-generate=$(PGO_DIR) -o $(B)/host/pgo_train $(HOST_OBJ) target/pgo_train.c
	$(B)/host/pgo_train
	@for f in $(HOST_SRC); do $(HOST_COMPILE) -fprofile-use=$(PGO_DIR) -fprofile-partial-training -c $$f -o $(B)/host/obj/$${f%.c}.o || exit 1; done
	$(HOST_COMPILE) $(HOST_LDFLAGS) -fprofile-use=$(PGO_DIR) -fprofile-partial-training -shared -o $@ $(HOST_OBJ)
else
$(B)/host/libidm.so: $(HOST_SRC) $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_COMPILE) $(HOST_LDFLAGS) -shared -o $@ $(HOST_SRC)
endif

$(B)/host/vecrun: $(CORE_SRC) $(UDS_SRC) $(SCALED_SRC) $(HOSTX_SRC) $(MONCAL_SRC) target/vecrun.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(WARN) $(UDS_DEF) -O2 -I. -o $@ $(CORE_SRC) $(UDS_SRC) $(SCALED_SRC) $(HOSTX_SRC) $(MONCAL_SRC) \
	    target/vecrun.c

# the host library with GCC's undefined-behaviour sanitizer (any UB aborts): IDM_C_LIB=build/ubsan/libidm.so with
# LD_PRELOAD of libubsan runs the tests against it (docs/porting.md)
ubsan: $(B)/ubsan/libidm.so
$(B)/ubsan/libidm.so: $(CORE_SRC) $(UDS_SRC) $(EST_SRC) $(SCALED_SRC) $(HOSTX_SRC) $(BATCH_SRC) $(MONCAL_SRC) target/abi.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(WARN) -O1 -g -fsanitize=undefined,float-cast-overflow -fno-sanitize-recover=all -fPIC -I. -shared \
	    $(EST_DEF) $(UDS_DEF) -o $@ $(CORE_SRC) $(UDS_SRC) $(EST_SRC) $(SCALED_SRC) $(HOSTX_SRC) $(BATCH_SRC) $(MONCAL_SRC) target/abi.c

ARM_CORE_OBJ := $(patsubst %.c,$(B)/m4/%.o,$(CORE_SRC))
# the target objects outside the core: the scaled conveniences, the host entries and the monitor's calibration
ARM_SCALED_OBJ := $(patsubst %.c,$(B)/m4/scaled/%.o,$(SCALED_SRC) $(HOSTX_SRC) $(MONCAL_SRC))
ARM_EST_OBJ := $(patsubst %.c,$(B)/m4e/%.o,$(CORE_SRC) $(EST_SRC))
# the core with the UDS services (IDM_WITH_UDS 1): the target vector runner's
ARM_UDS_OBJ := $(patsubst %.c,$(B)/m4u/%.o,$(CORE_SRC) $(UDS_SRC))

$(B)/m4/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) -c -o $@ $<

$(B)/m4e/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) $(EST_DEF) -c -o $@ $<

$(B)/m4u/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) $(UDS_DEF) -c -o $@ $<

$(B)/m4u/target/%.o: target/%.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) $(UDS_DEF) -DIDM_TARGET -I. -c -o $@ $<

$(B)/m4/scaled/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) -c -o $@ $<

$(B)/m4/target/%.o: target/%.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) -DIDM_TARGET -I. -c -o $@ $<

target: $(B)/m4u/vecrun.elf $(ARM_CORE_OBJ) $(ARM_EST_OBJ) $(B)/m4/image.elf $(B)/m4u/image.elf

# a firmware image's use of the core through its API (target/image.c), linked with --gc-sections: the ROM of what
# the API reaches with the C library's and the compiler's routines it calls (target_figures.py); build/m4/: the
# core without the UDS services (its J1979 handler), build/m4u/: with them (the dispatcher)
$(B)/m4/image.elf: $(ARM_CORE_OBJ) $(B)/m4/scaled/mon_cal_default.o $(B)/m4/target/image.o $(B)/m4/target/image_io.o
	$(ARM_CC) $(ARM_FLAGS) --specs=nosys.specs -nostartfiles -Wl,--gc-sections -Wl,-e,main -o $@ \
	    $(B)/m4/target/image.o $(B)/m4/target/image_io.o $(B)/m4/scaled/mon_cal_default.o $(ARM_CORE_OBJ)

$(B)/m4u/image.elf: $(ARM_UDS_OBJ) $(B)/m4/scaled/mon_cal_default.o $(B)/m4u/target/image.o $(B)/m4/target/image_io.o
	$(ARM_CC) $(ARM_FLAGS) --specs=nosys.specs -nostartfiles -Wl,--gc-sections -Wl,-e,main -o $@ \
	    $(B)/m4u/target/image.o $(B)/m4/target/image_io.o $(B)/m4/scaled/mon_cal_default.o $(ARM_UDS_OBJ)

# the target vector runner: the core with the UDS services (the vector files' OBD requests go through the
# dispatcher)
$(B)/m4u/vecrun.elf: $(ARM_UDS_OBJ) $(ARM_SCALED_OBJ) $(B)/m4u/target/vecrun.o $(B)/m4/target/startup.o \
	    target/mps2_an386.ld
	$(ARM_CC) $(ARM_FLAGS) --specs=rdimon.specs -nostartfiles -T target/mps2_an386.ld -Wl,--gc-sections \
	    -o $@ $(B)/m4/target/startup.o $(B)/m4u/target/vecrun.o $(ARM_UDS_OBJ) $(ARM_SCALED_OBJ)

# the target vector runner with debug information (the same code: -g changes no instruction), for the profiler that
# maps executed addresses to source functions (firmware_c/gen/m3_profile.py --target m4)
ARM_G_OBJ := $(patsubst %.c,$(B)/m4g/%.o,$(CORE_SRC) $(UDS_SRC))
ARM_G_SCALED_OBJ := $(patsubst %.c,$(B)/m4g/scaled/%.o,$(SCALED_SRC) $(HOSTX_SRC) $(MONCAL_SRC))
$(B)/m4g/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) $(UDS_DEF) -g -c -o $@ $<
$(B)/m4g/scaled/%.o: %.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) -g -c -o $@ $<
$(B)/m4g/target/%.o: target/%.c $(HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(ARM_CFLAGS) $(UDS_DEF) -g -DIDM_TARGET -I. -c -o $@ $<
profile-target: $(B)/m4g/vecrun.elf
$(B)/m4g/vecrun.elf: $(ARM_G_OBJ) $(ARM_G_SCALED_OBJ) $(B)/m4g/target/vecrun.o $(B)/m4g/target/startup.o \
	    target/mps2_an386.ld
	$(ARM_CC) $(ARM_FLAGS) --specs=rdimon.specs -nostartfiles -T target/mps2_an386.ld -Wl,--gc-sections \
	    -o $@ $(B)/m4g/target/startup.o $(B)/m4g/target/vecrun.o $(ARM_G_OBJ) $(ARM_G_SCALED_OBJ)

fixed-host: $(B)/host/libidq.so $(B)/host/qvecrun

$(B)/host/libidq.so: $(FIXED_SRC) $(FIXED_EST_SRC) $(FIXED_SHARED) fixed/qbatch.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(FIXED_WARN) -O2 -fPIC $(FIXED_INC) $(FIXED_EST_DEF) -shared -o $@ $(FIXED_SRC) $(FIXED_EST_SRC) \
	    $(FIXED_SHARED) fixed/qbatch.c

# the fixed-point library with the undefined-behaviour sanitizer (signed overflow, shifts): IDQ_C_LIB=... with
# LD_PRELOAD of libubsan runs tests/cport/test_c_fixed.py against it (docs/porting.md)
fixed-ubsan: $(B)/ubsan/libidq.so
$(B)/ubsan/libidq.so: $(FIXED_SRC) $(FIXED_EST_SRC) $(FIXED_SHARED) fixed/qbatch.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(FIXED_WARN) -O1 -g -fsanitize=undefined -fno-sanitize-recover=all -fPIC $(FIXED_INC) \
	    $(FIXED_EST_DEF) -shared -o $@ $(FIXED_SRC) $(FIXED_EST_SRC) $(FIXED_SHARED) fixed/qbatch.c

$(B)/host/qvecrun: $(FIXED_SRC) $(FIXED_SHARED) fixed/target/qvecrun.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(HOST_CC) $(FIXED_WARN) -O2 $(FIXED_INC) -o $@ $(FIXED_SRC) $(FIXED_SHARED) fixed/target/qvecrun.c

$(B)/m3/%.o: fixed/%.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) $(FIXED_INC) -c -o $@ $<

$(B)/m3/shared/%.o: %.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) $(FIXED_INC) -c -o $@ $<

$(B)/m3/target/qvecrun.o: fixed/target/qvecrun.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) -DIDM_TARGET $(FIXED_INC) -c -o $@ $<

$(B)/m3/target/startup.o: target/startup.c Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) -DIDM_TARGET -c -o $@ $<

fixed-target: $(B)/m3/qvecrun.elf

$(B)/m3/qvecrun.elf: $(FIXED_M3_OBJ) $(B)/m3/target/qvecrun.o $(B)/m3/target/startup.o target/mps2_an386.ld
	$(ARM_CC) $(M3_FLAGS) --specs=rdimon.specs -nostartfiles -T target/mps2_an386.ld -Wl,--gc-sections \
	    -o $@ $(B)/m3/target/startup.o $(B)/m3/target/qvecrun.o $(FIXED_M3_OBJ)

# the Cortex-M3 build with the fault estimator (IDQ_WITH_ESTIMATOR 1: estimator_q.c compiled, the monitor's pointer
# to its state, the runner's estimator records), apart in build/m3e/ for its figures (target_figures.py); the image
# above (build/m3/) stays the build without it. Only the monitor and its calibration read the option: the
# detectors' and the shared blocks' objects are build/m3/'s. The same integer-only checks on its objects and runner.
FIXED_M3E_OWN := fixed/monitor_q.c fixed/qcal_default.c $(FIXED_EST_SRC)
FIXED_M3E_OBJ := $(patsubst fixed/%.c,$(B)/m3e/%.o,$(FIXED_M3E_OWN)) \
	$(filter-out $(B)/m3/monitor_q.o $(B)/m3/qcal_default.o,$(FIXED_M3_OBJ))

$(B)/m3e/%.o: fixed/%.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) $(FIXED_INC) $(FIXED_EST_DEF) -c -o $@ $<

$(B)/m3e/target/qvecrun.o: fixed/target/qvecrun.c $(FIXED_HDRS) Makefile
	@mkdir -p $(dir $@)
	$(ARM_CC) $(M3_CFLAGS) -DIDM_TARGET $(FIXED_INC) $(FIXED_EST_DEF) -c -o $@ $<

$(B)/m3e/qvecrun.elf: $(FIXED_M3E_OBJ) $(B)/m3e/target/qvecrun.o $(B)/m3/target/startup.o target/mps2_an386.ld
	$(ARM_CC) $(M3_FLAGS) --specs=rdimon.specs -nostartfiles -T target/mps2_an386.ld -Wl,--gc-sections \
	    -o $@ $(B)/m3/target/startup.o $(B)/m3e/target/qvecrun.o $(FIXED_M3E_OBJ)

fixed-target-est: $(B)/m3e/qvecrun.elf
	@! arm-none-eabi-nm -u $(FIXED_M3E_OBJ) | grep -E '__aeabi_(f|d|[ui]*l?2[fd])'
	@! arm-none-eabi-nm $(B)/m3e/qvecrun.elf | grep -E '__aeabi_(f|d|[ui]*l?2[fd])|__(add|sub|mul|div)[sd]f3'

# integer only: no float/double token in the preprocessed core sources (their own headers included, comments
# gone; the C library's headers, whose max_align_t names long double, left out by the preprocessor's line
# markers), and no soft-float routine (__aeabi_f*, __aeabi_d*, conversions) referenced by the Cortex-M3 objects
# or linked into the runner
fixed-check: $(FIXED_M3_OBJ) $(B)/m3/qvecrun.elf
	@for f in $(FIXED_SRC) $(FIXED_EST_SRC) $(FIXED_SHARED) fixed/qbatch.c; do $(ARM_CC) $(M3_FLAGS) $(FIXED_INC) -E $$f | \
	    awk '/^# [0-9]+ "/ { lib = ($$3 ~ /^"\//) } !/^#/ && !lib' | grep -nwE 'float|double|_Float[0-9]+|float_t|double_t|long double' && exit 1; done; true
	@! arm-none-eabi-nm -u $(FIXED_M3_OBJ) | grep -E '__aeabi_(f|d|[ui]*l?2[fd])'
	@! arm-none-eabi-nm $(B)/m3/qvecrun.elf | grep -E '__aeabi_(f|d|[ui]*l?2[fd])|__(add|sub|mul|div)[sd]f3'
	@echo "fixed-point build: integer only (no float type in the sources, no soft-float routine linked)"

size: $(ARM_CORE_OBJ)
	$(ARM_SIZE) -A $(ARM_CORE_OBJ)

# the object names of the target image's core, of the build with the fault estimator and of the build with the UDS
# services (target_figures.py)
objects:
	@echo $(notdir $(ARM_CORE_OBJ))
	@echo $(notdir $(ARM_EST_OBJ))
	@echo $(notdir $(ARM_UDS_OBJ))

clean:
	rm -rf $(B)
