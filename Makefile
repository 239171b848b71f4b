# DriveTok-RT build. GNU make, C++17. Everything goes to build/ (binaries in build/bin/).
#   make            build the runtime library, tools, firmware and tests
#   make test       install missing Debian packages, build, run the whole suite
#   make demo       install missing Debian packages, build, run the tokenizer on a synthetic frame set
#   make train      synthetic data (dt-synth) and about an hour of training of `tiny` (docs/training.md)
#   make train-nomask   the same without the decoder's visibility mask (the paper's ablation)
#   make accuracy   task metrics of fp32 / bf16 / int8 (and the outlier-stressed model) in build/accuracy
#   make CROSS=aarch64-linux-gnu-   cross-build everything for an aarch64 ECU into build/aarch64
#   make test SAN=address,undefined  the whole suite with sanitizers, built into build/san
# Conventions: a file named *_main.cc is a program: dir/dt_foo_main.cc → build/bin/dt-foo
# for the user tools (quant/, firmware/, tools/), build/test/dt-foo for test-only programs
# (tests/*/); the unit tests are build/test/dt-unit-tests.
#   make install PREFIX=/usr/local   the library, headers, pkg-config and CMake files, the user
#                                    tools, the rigs and the Python package (docs/embedding.md)
#   make python     the Python package's extension into build/python (docs/datasets.md)
# Per-ISA kernels live in runtime/kernels/x86/ (built on x86 hosts) and runtime/kernels/arm/
# (built for aarch64): files *_avx2.cc, *_avx512.cc, *_dotprod.cc, *_i8mm.cc, *_bf16.cc get
# that ISA's flags, everything else the baseline (x86-64, armv8-a); one binary picks its
# kernel set at run time (cpuid, getauxval; runtime/kernels/dispatch.h).

# Every build uses all cores unless the caller chose a job count (make -jN, -j1 for a serial
# build): only the top-level make adds it, sub-makes share its job server.
ifeq ($(MAKELEVEL),0)
ifeq ($(filter -j%,$(MAKEFLAGS)),)
MAKEFLAGS += -j$(shell nproc 2>/dev/null || echo 1)
endif
endif

CROSS    ?=
SAN      ?=
ifneq ($(CROSS),)
CXX      := $(CROSS)g++
AR       := $(CROSS)ar
BUILD    ?= build/aarch64
else ifneq ($(SAN),)
BUILD    ?= build/san
else
CXX      ?= g++
BUILD    ?= build
endif
AR       ?= ar
TARGET_ARCH := $(shell $(CXX) -dumpmachine 2>/dev/null | cut -d- -f1)
OPT      ?= -O2
CXXSTD   := -std=c++17
EXTRA_WARN ?= -Werror
WARN     := -Wall -Wextra -Wvla -Wshadow $(EXTRA_WARN)
INCLUDES := -I. -isystem /usr/include/eigen3
CXXFLAGS ?=
CXXFLAGS += $(CXXSTD) $(OPT) -g $(WARN) $(INCLUDES) -MMD -MP
# The runtime library: no exceptions, no RTTI, no global constructors, stricter warnings,
# and no Eigen assertions (the runtime returns a Status; it never aborts the process).
# Position-independent (one set of objects for libdtrt.a and libdtrt.so) without semantic
# interposition, so that calls inside the library still inline as in a static build.
RT_FLAGS := -fno-exceptions -fno-rtti -Wdouble-promotion -Wglobal-constructors -DEIGEN_NO_DEBUG \
            -fPIC -fno-semantic-interposition
ifeq ($(findstring clang,$(shell $(CXX) --version 2>/dev/null)),)
RT_FLAGS := $(filter-out -Wglobal-constructors,$(RT_FLAGS))
endif
LDLIBS   := -lpthread
LDFLAGS  ?=
ifneq ($(SAN),)
CXXFLAGS += -fsanitize=$(SAN) -fno-omit-frame-pointer -fno-sanitize-recover=all
LDFLAGS  += -fsanitize=$(SAN)
# UBSan's vptr check reads the type info of the object a virtual call is made on; the
# runtime is built without RTTI (-fno-rtti), so a host file's check of a runtime object (a
# WeightBinder made inside the runtime, called through an inline default the host emitted)
# reports a false "invalid vptr". Every other UBSan check stays on.
ifneq ($(findstring undefined,$(SAN)),)
CXXFLAGS += -fno-sanitize=vptr
endif
endif
# --- Kernel sets: per-file ISA flags (runtime/kernels/dispatch.h) ---------------------------
# aarch64: everything is built for ARM_ARCH (default the Armv8.0 baseline, which every
# aarch64 core runs); only the *_dotprod/_i8mm/_bf16 kernel files get more, and the kernel
# tables (kernels_*.cc) never do.
ARM_ARCH          ?= armv8-a
ARM_DOTPROD_FLAGS := -march=armv8.2-a+dotprod
ARM_I8MM_FLAGS    := -march=armv8.2-a+dotprod+i8mm
ARM_BF16_FLAGS    := -march=armv8.2-a+bf16
X86_AVX2_FLAGS    := -mavx2 -mfma -mf16c
X86_AVX512_FLAGS  := -mavx512f -mavx512bw -mavx512vl -mavx512dq -mavx512vnni -mavx512bf16 -mfma -mf16c
ifeq ($(TARGET_ARCH),aarch64)
CXXFLAGS += -march=$(ARM_ARCH)
ISA_EXCLUDE := runtime/kernels/x86/%
else ifeq ($(TARGET_ARCH),x86_64)
ISA_EXCLUDE := runtime/kernels/arm/%
else
ISA_EXCLUDE := runtime/kernels/arm/% runtime/kernels/x86/%
endif

RT_SRCS    := $(filter-out $(ISA_EXCLUDE),$(shell find runtime -name '*.cc' | sort))
QUANT_SRCS := $(filter-out %_main.cc,$(wildcard quant/*.cc))
FW_SRCS    := $(filter-out %_main.cc,$(wildcard firmware/*.cc))
HOST_SRCS  := $(wildcard host/*.cc)
MAINS      := $(wildcard quant/*_main.cc firmware/*_main.cc tools/*_main.cc)
UNIT_SRCS  := $(wildcard tests/unit/*_test.cc)
TESTMAINS  := $(wildcard tests/*/*_main.cc)

obj = $(patsubst %.cc,$(BUILD)/obj/%.o,$(1))
prog_name = $(subst _,-,$(patsubst %_main,%,$(notdir $(basename $(1)))))
bin_name = $(if $(filter tests/%,$(1)),$(BUILD)/test,$(BUILD)/bin)/$(call prog_name,$(1))

LIB_RT    := $(BUILD)/lib/libdtrt.a
DTRT_VERSION   := $(shell sed -n 's/^\#define DTRT_VERSION_STRING "\(.*\)"/\1/p' runtime/capi/dtrt.h)
DTRT_SOVERSION := $(firstword $(subst ., ,$(DTRT_VERSION)))
VERSION        := $(DTRT_VERSION)
LIB_RT_SO := $(BUILD)/lib/libdtrt.so.$(DTRT_VERSION)
LIB_HOST  := $(BUILD)/lib/libdthost.a
LIB_QUANT := $(BUILD)/lib/libdtquant.a
LIB_FW    := $(BUILD)/lib/libdtfw.a
# What a program links, upper layers first (runtime <- host <- {quant, firmware, tools}).
LIBS      := $(LIB_FW) $(LIB_QUANT) $(LIB_HOST) $(LIB_RT)
PROGRAMS  := $(foreach m,$(MAINS),$(call bin_name,$(m)))
TESTPROGS := $(foreach m,$(TESTMAINS),$(call bin_name,$(m)))
UNIT_BIN  := $(BUILD)/test/dt-unit-tests

.PHONY: all test demo deps clean bench cross test-aarch64 fuzz fuzz-long fuzz-targets soak firmware-embedded size-report install FORCE \
        test-golden-large train train-nomask accuracy
all: $(LIBS) $(PROGRAMS) $(TESTPROGS) $(UNIT_BIN)
ifeq ($(SAN),)
all: $(LIB_RT_SO)
endif

# The runtime's flags are part of its objects: a change (e.g. -fPIC) rebuilds them.
RT_FLAGS_STAMP := $(BUILD)/obj/runtime/flags
.PHONY: FORCE
$(RT_FLAGS_STAMP): FORCE
	@mkdir -p $(dir $@)
	@echo '$(CXX) $(CXXFLAGS) $(RT_FLAGS)' | cmp -s - $@ || echo '$(CXX) $(CXXFLAGS) $(RT_FLAGS)' > $@

$(BUILD)/obj/runtime/%.o: runtime/%.cc $(RT_FLAGS_STAMP)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(RT_FLAGS) $(ISA_FLAGS) -c $< -o $@

$(BUILD)/obj/runtime/kernels/x86/%_avx2.o: ISA_FLAGS := $(X86_AVX2_FLAGS)
$(BUILD)/obj/runtime/kernels/x86/%_avx512.o: ISA_FLAGS := $(X86_AVX512_FLAGS)
$(BUILD)/obj/runtime/kernels/arm/%_dotprod.o: ISA_FLAGS := $(ARM_DOTPROD_FLAGS)
$(BUILD)/obj/runtime/kernels/arm/%_i8mm.o: ISA_FLAGS := $(ARM_I8MM_FLAGS)
$(BUILD)/obj/runtime/kernels/arm/%_bf16.o: ISA_FLAGS := $(ARM_BF16_FLAGS)
$(call obj,$(wildcard runtime/kernels/*/kernels_*.cc)): ISA_FLAGS :=

$(BUILD)/obj/%.o: %.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@

# The version and git commit --version prints (host/version.cc), rewritten only when they change.
GIT_REV := $(shell git rev-parse --short=12 HEAD 2>/dev/null || echo unknown)$(shell git diff-index --quiet HEAD -- 2>/dev/null || echo -dirty)
$(BUILD)/gen/dt_version.h: FORCE
	@mkdir -p $(dir $@)
	@printf '#define DTRT_VERSION "%s"\n#define DTRT_GIT "%s"\n' '$(VERSION)' '$(GIT_REV)' > $@.tmp
	@cmp -s $@.tmp $@ && rm -f $@.tmp || mv $@.tmp $@
$(BUILD)/obj/host/version.o: $(BUILD)/gen/dt_version.h
$(BUILD)/obj/host/version.o: CXXFLAGS += -I$(BUILD)/gen

$(LIB_RT): $(call obj,$(RT_SRCS))
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $^

# The shared runtime: the same PIC objects, versioned (libdtrt.so.X.Y.Z, soname libdtrt.so.X);
# it needs nothing but libc and libm (no libstdc++: no exceptions, RTTI or heap).
$(LIB_RT_SO): $(call obj,$(RT_SRCS))
	@mkdir -p $(dir $@)
	$(CXX) -shared -Wl,-soname,libdtrt.so.$(DTRT_SOVERSION) -Wl,--as-needed -Wl,-z,defs $^ -o $@ -lm
	ln -sf $(notdir $@) $(BUILD)/lib/libdtrt.so.$(DTRT_SOVERSION)
	ln -sf libdtrt.so.$(DTRT_SOVERSION) $(BUILD)/lib/libdtrt.so

# host/: what the host-side programs share (JSON, safetensors, rig and token files, model
# writer, synthetic world, thread pool, PNG); quant/ and firmware/ build on it.
$(LIB_HOST): $(call obj,$(HOST_SRCS))
$(LIB_QUANT): $(call obj,$(QUANT_SRCS)) $(BUILD)/obj/gen/shipped_maps.o
$(LIB_FW): $(call obj,$(FW_SRCS))
$(LIB_HOST) $(LIB_QUANT) $(LIB_FW):
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $^

# The shipped name maps (quant/maps/*.map), built into dt-quant (quant/name_map.h).
MAP_FILES := $(sort $(wildcard quant/maps/*.map))
$(BUILD)/gen/shipped_maps.cc: $(MAP_FILES) quant/maps/embed.sh
	@mkdir -p $(dir $@)
	quant/maps/embed.sh $(MAP_FILES) > $@.tmp && mv $@.tmp $@
$(BUILD)/obj/gen/shipped_maps.o: $(BUILD)/gen/shipped_maps.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@

# Objects a program links beside its main, before the libraries (dt-bench: its peak probe,
# tools/bench/).
PROGRAM_OBJS_dt-bench := $(call obj,$(wildcard tools/bench/*.cc))
define program_rule
$(call bin_name,$(1)): $(call obj,$(1)) $(PROGRAM_OBJS_$(call prog_name,$(1))) $(LIBS)
	@mkdir -p $$(dir $$@)
	$$(CXX) $$(CXXFLAGS) $$^ -o $$@ $$(LDFLAGS) $$(LDLIBS)
endef
$(foreach m,$(MAINS) $(TESTMAINS),$(eval $(call program_rule,$(m))))

# The micro benchmarks link Google Benchmark (libbenchmark-dev) on the host; a cross build
# compiles them to a stub (tools/dt_bench_micro_main.cc).
ifeq ($(CROSS),)
$(BUILD)/bin/dt-bench-micro: LDLIBS += -lbenchmark
endif

# libcamera (Debian's 0.0.3) for firmware/libcamera_source.cc only, on host builds where
# pkg-config finds it (elsewhere the file builds a stub that says so); the programs that
# link the camera registry (firmware/camera_registry.cc) get its libraries.
ifeq ($(CROSS),)
LIBCAMERA_LIBS := $(shell pkg-config --libs libcamera 2>/dev/null)
endif
ifneq ($(LIBCAMERA_LIBS),)
$(BUILD)/obj/firmware/libcamera_source.o: CXXFLAGS += -DDT_HAVE_LIBCAMERA $(patsubst -I%,-isystem %,$(shell pkg-config --cflags libcamera))
$(BUILD)/bin/drivetok $(BUILD)/test/dt-test-loop-alloc $(BUILD)/test/dt-soak $(BUILD)/test/fuzz-camera_spec $(UNIT_BIN): \
  LDLIBS += $(LIBCAMERA_LIBS)
endif

# libpng (Debian's libpng-dev) for host/png.cc on host builds where pkg-config finds it;
# elsewhere (the aarch64 cross build) write_png says it was built without it.
ifeq ($(CROSS),)
PNG_LIBS := $(shell pkg-config --libs libpng 2>/dev/null)
endif
ifneq ($(PNG_LIBS),)
$(BUILD)/obj/host/png.o $(BUILD)/obj/tests/unit/decoder_png_test.o: CXXFLAGS += -DDT_HAVE_LIBPNG $(patsubst -I%,-isystem %,$(shell pkg-config --cflags libpng))
LDLIBS += -Wl,--as-needed $(PNG_LIBS)
endif

# libjpeg-turbo's TurboJPEG API (Debian's libturbojpeg0-dev) for host/jpeg.cc on host builds
# where pkg-config finds it; elsewhere (the aarch64 cross build) the JPEG calls say the build
# has no decoder.
ifeq ($(CROSS),)
TURBOJPEG_LIBS := $(shell pkg-config --libs libturbojpeg 2>/dev/null)
endif
ifneq ($(TURBOJPEG_LIBS),)
$(BUILD)/obj/host/jpeg.o: CXXFLAGS += -DDT_HAVE_TURBOJPEG
LDLIBS += $(TURBOJPEG_LIBS)
endif

# GoogleTest: the system library on the host; built from Debian's sources (/usr/src/googletest)
# with the cross compiler for a cross build.
ifneq ($(CROSS),)
GTEST_DIR  := $(BUILD)/gtest
GTEST_LIBS := $(GTEST_DIR)/libgtest_main.a $(GTEST_DIR)/libgtest.a
$(GTEST_DIR)/libgtest.a $(GTEST_DIR)/libgtest_main.a:
	@mkdir -p $(GTEST_DIR)
	$(CXX) -std=c++17 -O2 -I/usr/src/googletest/googletest/include -I/usr/src/googletest/googletest \
	  -c /usr/src/googletest/googletest/src/gtest-all.cc -o $(GTEST_DIR)/gtest-all.o
	$(CXX) -std=c++17 -O2 -I/usr/src/googletest/googletest/include \
	  -c /usr/src/googletest/googletest/src/gtest_main.cc -o $(GTEST_DIR)/gtest_main.o
	$(AR) rcs $(GTEST_DIR)/libgtest.a $(GTEST_DIR)/gtest-all.o
	$(AR) rcs $(GTEST_DIR)/libgtest_main.a $(GTEST_DIR)/gtest_main.o
else
GTEST_LIBS := -lgtest_main -lgtest
endif

$(UNIT_BIN): $(call obj,$(UNIT_SRCS)) $(LIBS) $(filter %.a,$(GTEST_LIBS))
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(filter-out %.a,$^) $(LIBS) -o $@ $(GTEST_LIBS) $(LDFLAGS) $(LDLIBS)

deps:
	@tools/install-deps.sh

test: deps
	@$(MAKE) --no-print-directory all
	@$(if $(SAN),true,$(MAKE) --no-print-directory python)
	@SAN=$(SAN) tests/run_all.sh $(BUILD)

# The full-size ecu and paper presets against the PyTorch reference, tokenize mode, and the
# paper preset's full mode at full widths with its first 3 ViT blocks, 1 BEV layer and 1
# decoder block (slow: minutes; `make test` runs the encoders on a smaller BEV and the heads
# at narrow widths instead).
test-golden-large: deps
	@$(MAKE) --no-print-directory all
	@tests/golden/run_golden.sh $(BUILD) ecu 7
	@tests/golden/run_golden.sh $(BUILD) paper 7
	@tests/golden/run_golden_full.sh $(BUILD) paper 7 --set "vit_out_idx=[0,1,2]" --set vit_depth=3 \
	  --set enc_layers=1 --set dec_blocks=1

bench: deps
	@$(MAKE) --no-print-directory all
	@tools/bench.sh $(BUILD)

demo: deps
	@$(MAKE) --no-print-directory all
	@tools/demo.sh $(BUILD)

# Training on the synthetic world and task-level accuracy (docs/training.md, docs/accuracy.md).
train: deps
	@$(MAKE) --no-print-directory all
	@tools/train/run_train.sh $(BUILD) mask

train-nomask: deps
	@$(MAKE) --no-print-directory all
	@tools/train/run_train.sh $(BUILD) nomask

accuracy: deps
	@$(MAKE) --no-print-directory all
	@tools/accuracy.sh $(BUILD)

# The ECU target: cross-build with crossbuild-essential-arm64, run under qemu-aarch64.
cross: deps
	@$(MAKE) --no-print-directory CROSS=aarch64-linux-gnu- all

# Real camera drivers in Debian's kernel under qemu-system-x86_64 (no KVM needed):
# six vivid streams through the V4L2 source (tests/vivid), vimc through libcamera (tests/camera).
.PHONY: test-vivid test-vimc
test-vivid: deps
	@$(MAKE) --no-print-directory all
	@tests/vivid/run_vivid.sh $(BUILD)

test-vimc: deps
	@$(MAKE) --no-print-directory all
	@tests/camera/run_vimc.sh $(BUILD)

# Mutation testing (not a CI step: about a minute per mutation): each mutation of
# tests/mutation/mutations.txt on a scratch copy under $(BUILD)/mutate, rebuilt and checked;
# report in $(BUILD)/mutate/report.json. MUTATE_ONLY=id,prefix* runs a subset.
.PHONY: mutate
mutate: deps
	@$(MAKE) --no-print-directory all
	@/usr/bin/python3 tests/mutation/mutate.py --build $(BUILD) $(if $(MUTATE_ONLY),--only '$(MUTATE_ONLY)')

# Line and branch coverage of runtime/ and host/ (gcov + gcovr): an instrumented build in
# $(BUILD)/coverage, the unit tests and goldens on it, a per-file table and an HTML report.
.PHONY: coverage
coverage: deps
	@tests/coverage/run.sh $(BUILD)

test-aarch64: deps
	@$(MAKE) --no-print-directory all
	@$(MAKE) --no-print-directory CROSS=aarch64-linux-gnu- all
	@$(MAKE) --no-print-directory CROSS=aarch64-linux-gnu- STATIC=1 HOST_BUILD=$(BUILD) firmware-embedded
	@tests/aarch64/run.sh build/aarch64 $(BUILD)

# The ECU image: the model (EMBED_MODEL, default a seeded tiny model) and a synthetic test
# feed linked into the binary, the rig compiled in as a struct and the arena a static
# array sized from required_arena_bytes, all made at build time by the host's dt-embed
# ($(BUILD)/gen/embedded_config.h). The image is built with the runtime's flags (no
# exceptions, no RTTI) and links only libdtrt.a and two exception-free host objects.
# `make firmware-embedded CROSS=aarch64-linux-gnu- STATIC=1` gives a static aarch64 image.
EMBED_MODEL  ?= $(BUILD)/embedded/tiny.dtm
EMBED_RIG    ?= firmware/rigs/nuscenes6.json
EMBED_FRAMES ?= 2
HOST_BUILD   ?= build
ifneq ($(STATIC),)
LDFLAGS += -static
endif
EMBED_OBJS := $(BUILD)/obj/firmware/embedded/drivetok_embedded.o $(BUILD)/obj/firmware/embedded/blobs.o \
              $(call obj,host/parse_number.cc host/token_header.cc)
firmware-embedded: $(BUILD)/bin/drivetok-embedded

# Remade when the file format or the presets change (the model's bytes depend on them).
$(BUILD)/embedded/tiny.dtm: runtime/core/config.h runtime/core/config.cc runtime/core/model_file.h host/seeded_init.cc
	@$(MAKE) --no-print-directory BUILD=$(HOST_BUILD) CROSS= $(HOST_BUILD)/bin/dt-init $(HOST_BUILD)/bin/dt-quant
	@mkdir -p $(dir $@)
	$(HOST_BUILD)/bin/dt-init --preset tiny --seed 1 -o $(BUILD)/embedded/tiny.safetensors
	$(HOST_BUILD)/bin/dt-quant --precision fp32 --no-decoder $(BUILD)/embedded/tiny.safetensors -o $@

# The feed is written with the header (one dt-embed run makes both).
$(BUILD)/gen/embedded_config.h: $(EMBED_MODEL) $(EMBED_RIG)
	@$(MAKE) --no-print-directory BUILD=$(HOST_BUILD) CROSS= $(HOST_BUILD)/bin/dt-embed
	@mkdir -p $(dir $@)
	$(HOST_BUILD)/bin/dt-embed --model $(EMBED_MODEL) --rig $(EMBED_RIG) --frames $(EMBED_FRAMES) -o $@ \
	  --frames-out $(BUILD)/gen/embedded_feed.rgb

$(BUILD)/obj/firmware/embedded/blobs.o: firmware/embedded/blobs.S $(EMBED_MODEL) $(BUILD)/gen/embedded_config.h
	@mkdir -p $(dir $@)
	$(CXX) -c -DDTRT_MODEL_PATH='"$(EMBED_MODEL)"' -DDTRT_FEED_PATH='"$(BUILD)/gen/embedded_feed.rgb"' $< -o $@

$(BUILD)/obj/firmware/embedded/drivetok_embedded.o: firmware/embedded/drivetok_embedded.cc $(BUILD)/gen/embedded_config.h
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(filter-out -Wglobal-constructors,$(RT_FLAGS)) -I$(BUILD)/gen -c $< -o $@

$(BUILD)/bin/drivetok-embedded: $(EMBED_OBJS) $(LIB_RT)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $^ -o $@ $(LDFLAGS) -lpthread

# --- The Python package (python/drivetok, docs/datasets.md "Python") ----------------------
# `make python`: the pybind11 extension drivetok._native into build/python/drivetok/, built
# against Debian's python3 (PYTHON; its headers and EXT_SUFFIX), so that
#   PYTHONPATH=build/python:python /usr/bin/python3 -c 'import drivetok'
# works from the checkout (the package's __init__ joins the two drivetok/ folders). A shared
# module cannot link the non-PIC host objects, so host/ is compiled a second time with -fPIC
# into $(BUILD)/pic (libdthost_pic.a); the runtime's objects are PIC already (libdtrt.so).
PYTHON       ?= /usr/bin/python3
PY_INCLUDES   = $(shell $(PYTHON) -m pybind11 --includes 2>/dev/null)
PY_EXT_SUFFIX = $(shell $(PYTHON) -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))' 2>/dev/null)
PY_SRCS      := $(wildcard python/drivetok/*.cc)
PY_EXT       := $(BUILD)/python/drivetok/_native$(PY_EXT_SUFFIX)
LIB_HOST_PIC := $(BUILD)/lib/libdthost_pic.a
.PHONY: python install-python
python: $(PY_EXT)

$(BUILD)/pic/obj/host/%.o: host/%.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fPIC -c $< -o $@
$(BUILD)/pic/obj/host/version.o: $(BUILD)/gen/dt_version.h
$(BUILD)/pic/obj/host/version.o: CXXFLAGS += -I$(BUILD)/gen
$(BUILD)/pic/obj/host/png.o: CXXFLAGS += $(if $(PNG_LIBS),-DDT_HAVE_LIBPNG)
$(BUILD)/pic/obj/host/jpeg.o: CXXFLAGS += $(if $(TURBOJPEG_LIBS),-DDT_HAVE_TURBOJPEG)
$(LIB_HOST_PIC): $(patsubst %.cc,$(BUILD)/pic/obj/%.o,$(HOST_SRCS))
	@mkdir -p $(dir $@)
	rm -f $@ && $(AR) rcs $@ $^

# pybind11's headers are -isystem (not ours to keep warning-clean); symbols hidden as
# pybind11 asks, so that two extension modules never share a type by accident.
$(BUILD)/pic/obj/python/%.o: python/%.cc
	@test -n "$(PY_INCLUDES)" || { echo "make python: $(PYTHON) -m pybind11 failed: install pybind11-dev python3-pybind11 python3-dev (tools/install-deps.sh)"; exit 1; }
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(patsubst -I%,-isystem %,$(PY_INCLUDES)) -fPIC -fvisibility=hidden -c $< -o $@

$(PY_EXT): $(patsubst %.cc,$(BUILD)/pic/obj/%.o,$(PY_SRCS)) $(LIB_HOST_PIC) $(LIB_RT)
	@mkdir -p $(dir $@)
	$(CXX) -shared -Wl,-z,defs $(filter %.o,$^) $(LIB_HOST_PIC) $(LIB_RT) -o $@ $(LDFLAGS) $(LDLIBS) \
	  $(shell $(PYTHON) -c 'import sysconfig; v = sysconfig.get_config_var; print("-L" + v("LIBDIR"), "-lpython" + v("LDVERSION"))')

# --- Install (docs/embedding.md) ---------------------------------------------------------
# make install PREFIX=DIR [DESTDIR=STAGE] [CROSS=aarch64-linux-gnu-]:
#   include/dtrt/dtrt.h                 the C API
#   include/dtrt/runtime/...            the C++ API (compile with -I include/dtrt)
#   lib/libdtrt.a, lib/libdtrt.so.X.Y.Z (+ .so.X, .so links)
#   lib/pkgconfig/dtrt.pc, lib/cmake/dtrt/dtrtConfig{,Version}.cmake
#   bin/                                the tools (not the test programs)
#   share/drivetok/rigs/                the rig files (what the tools find by default:
#                                       host/cli.h data_dir(), PREFIX/share/drivetok)
# A cross build installs the target's files the same way: a sysroot layout under PREFIX
# (or DESTDIR=SYSROOT PREFIX=/usr, then PKG_CONFIG_SYSROOT_DIR=SYSROOT).
PREFIX  ?= /usr/local
DESTDIR ?=
INSTALL_ROOT := $(DESTDIR)$(PREFIX)
RT_HEADERS := $(filter-out runtime/capi/%,$(shell find runtime -name '*.h' | sort))
.PHONY: install
install: $(LIB_RT) $(LIB_RT_SO) $(PROGRAMS)
	@test -n "$(DTRT_VERSION)" || { echo "install: no DTRT_VERSION_STRING in runtime/capi/dtrt.h"; exit 1; }
	install -d $(INSTALL_ROOT)/include/dtrt $(INSTALL_ROOT)/lib/pkgconfig $(INSTALL_ROOT)/lib/cmake/dtrt \
	  $(INSTALL_ROOT)/bin $(INSTALL_ROOT)/share/drivetok/rigs
	install -m 644 runtime/capi/dtrt.h $(INSTALL_ROOT)/include/dtrt/dtrt.h
	for h in $(RT_HEADERS); do install -D -m 644 $$h $(INSTALL_ROOT)/include/dtrt/$$h || exit 1; done
	install -m 644 $(LIB_RT) $(INSTALL_ROOT)/lib/libdtrt.a
	install -m 755 $(LIB_RT_SO) $(INSTALL_ROOT)/lib/
	ln -sf libdtrt.so.$(DTRT_VERSION) $(INSTALL_ROOT)/lib/libdtrt.so.$(DTRT_SOVERSION)
	ln -sf libdtrt.so.$(DTRT_SOVERSION) $(INSTALL_ROOT)/lib/libdtrt.so
	sed -e 's|@PREFIX@|$(PREFIX)|g' -e 's|@VERSION@|$(DTRT_VERSION)|g' packaging/dtrt.pc.in \
	  > $(INSTALL_ROOT)/lib/pkgconfig/dtrt.pc
	for f in dtrtConfig dtrtConfigVersion; do \
	  sed -e 's|@VERSION@|$(DTRT_VERSION)|g' -e 's|@SOVERSION@|$(DTRT_SOVERSION)|g' packaging/$$f.cmake.in \
	    > $(INSTALL_ROOT)/lib/cmake/dtrt/$$f.cmake || exit 1; done
	install -m 755 $(PROGRAMS) $(INSTALL_ROOT)/bin/
	install -m 644 firmware/rigs/*.json $(INSTALL_ROOT)/share/drivetok/rigs/
ifeq ($(CROSS),)
	@$(MAKE) --no-print-directory install-python
endif
	@echo "install: dtrt $(DTRT_VERSION) ($(TARGET_ARCH)) in $(INSTALL_ROOT)"

# The Python package (host builds only): PREFIX/lib/python3/dist-packages/drivetok, Debian's
# place for modules of its python3 (PYTHONPATH=PREFIX/lib/python3/dist-packages for a PREFIX
# other than /usr).
PY_INSTALL_DIR := $(INSTALL_ROOT)/lib/python3/dist-packages/drivetok
install-python: $(PY_EXT)
	install -d $(PY_INSTALL_DIR)
	install -m 644 python/drivetok/*.py $(PY_INSTALL_DIR)/
	install -m 755 $(PY_EXT) $(PY_INSTALL_DIR)/

# text/data/bss of the runtime library and the firmware programs.
size-report: $(LIB_RT) $(BUILD)/bin/drivetok
	@echo "size report ($(BUILD)):"
	@$(CROSS)size -t $(LIB_RT) | tail -n 1 | awk '{printf "  %-36s text %9s  data %7s  bss %7s\n", "libdtrt.a (all members)", $$1, $$2, $$3}'
	@for b in $(BUILD)/bin/drivetok $(wildcard $(BUILD)/bin/drivetok-embedded); do \
	  $(CROSS)size $$b | tail -n 1 | awk -v n=$$(basename $$b) '{printf "  %-36s text %9s  data %7s  bss %7s\n", n, $$1, $$2, $$3}'; done

# The long soak (tests/soak/drivetok_soak.h): SOAK_FRAMES frame sets of the tiny int8 model
# through drivetok with six synthetic cameras and faults injected on a schedule, every set
# checked against a fault-free rerun; the drivetok log goes to build/soak.log. `make test`
# runs 1,000 sets of it, and 100 frames of the Pipeline-only soak (dt-soak without --drivetok).
SOAK_FRAMES ?= 10000
soak: deps
	@$(MAKE) --no-print-directory all
	@$(BUILD)/bin/dt-init --preset tiny --seed 11 -o $(BUILD)/soak.safetensors
	@$(BUILD)/bin/dt-quant --precision int8 --calib 2 $(BUILD)/soak.safetensors -o $(BUILD)/soak.dtm > /dev/null
	@$(BUILD)/test/dt-soak --drivetok $(BUILD)/soak.dtm firmware/rigs/nuscenes6.json $(SOAK_FRAMES) > $(BUILD)/soak.log 2>&1; \
	  rc=$$?; grep '^soak' $(BUILD)/soak.log; exit $$rc

# libFuzzer targets (tests/fuzz/*_fuzz.cc), built with clang, ASan and UBSan into build/fuzz.
# FUZZ_SECONDS is the total budget, split evenly across the targets (tests/fuzz/run.sh).
# fuzz-long: every target until FUZZ_LONG_RUNS executions or FUZZ_LONG_SECONDS, whichever
# comes first; the figures per target go to build/fuzz/summary.json. FUZZ_TARGETS="a b" runs
# only those targets (tests/fuzz/run.sh).
FUZZ_SECONDS ?= 240
FUZZ_RUNS ?=
FUZZ_LONG_RUNS ?= 10000000
FUZZ_LONG_SECONDS ?= 3600
fuzz: deps
	@$(MAKE) --no-print-directory all
	@$(MAKE) --no-print-directory CXX=clang++ BUILD=build/fuzz SAN=address,undefined,fuzzer-no-link fuzz-targets
	@FUZZ_RUNS=$(FUZZ_RUNS) tests/fuzz/run.sh build/fuzz $(FUZZ_SECONDS) $(BUILD)

fuzz-long: deps
	@$(MAKE) --no-print-directory all
	@$(MAKE) --no-print-directory CXX=clang++ BUILD=build/fuzz SAN=address,undefined,fuzzer-no-link fuzz-targets
	@FUZZ_PER_TARGET=1 FUZZ_RUNS=$(FUZZ_LONG_RUNS) tests/fuzz/run.sh build/fuzz $(FUZZ_LONG_SECONDS) $(BUILD)

fuzz-targets: $(patsubst tests/fuzz/%_fuzz.cc,$(BUILD)/test/fuzz-%,$(wildcard tests/fuzz/*_fuzz.cc))

$(BUILD)/test/fuzz-%: tests/fuzz/%_fuzz.cc $(LIBS)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fsanitize=fuzzer $< $(LIBS) -o $@ $(LDFLAGS) $(LDLIBS)

clean:
	rm -rf $(BUILD)

-include $(shell find $(BUILD)/obj $(BUILD)/pic/obj -name '*.d' 2>/dev/null)
