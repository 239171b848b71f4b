# DriveTok-RT build. GNU make, C++17. Everything goes to build/ (binaries in build/bin/).
#   make            build the runtime library, tools, firmware and tests
#   make test       install missing Debian packages, build, run the whole suite
#   make demo       install missing Debian packages, build, run the tokenizer on a synthetic frame set
# Conventions: a file named *_main.cc is a program: dir/dt_foo_main.cc → build/bin/dt-foo.

CXX      ?= g++
BUILD    ?= build
OPT      ?= -O2
CXXSTD   := -std=c++17
EXTRA_WARN ?= -Werror
WARN     := -Wall -Wextra -Wvla -Wshadow $(EXTRA_WARN)
INCLUDES := -I. -isystem /usr/include/eigen3
CXXFLAGS ?=
CXXFLAGS += $(CXXSTD) $(OPT) -g $(WARN) $(INCLUDES) -MMD -MP
# The runtime library: no exceptions, no RTTI, no global constructors, stricter warnings.
RT_FLAGS := -fno-exceptions -fno-rtti -Wdouble-promotion -Wglobal-constructors
ifeq ($(findstring clang,$(shell $(CXX) --version 2>/dev/null)),)
RT_FLAGS := $(filter-out -Wglobal-constructors,$(RT_FLAGS))
endif
LDLIBS   := -lpthread

RT_SRCS    := $(shell find runtime -name '*.cc' | sort)
QUANT_SRCS := $(filter-out %_main.cc,$(wildcard quant/*.cc))
FW_SRCS    := $(filter-out %_main.cc,$(wildcard firmware/*.cc))
TOOL_SRCS  := $(filter-out %_main.cc,$(wildcard tools/common/*.cc))
MAINS      := $(wildcard quant/*_main.cc firmware/*_main.cc tools/*_main.cc)
UNIT_SRCS  := $(wildcard tests/unit/*_test.cc)
TESTMAINS  := $(wildcard tests/*/*_main.cc)

obj = $(patsubst %.cc,$(BUILD)/obj/%.o,$(1))
bin_name = $(BUILD)/bin/$(subst _,-,$(patsubst %_main,%,$(notdir $(basename $(1)))))

LIB_RT    := $(BUILD)/lib/libdtrt.a
LIB_HOST  := $(BUILD)/lib/libdthost.a
PROGRAMS  := $(foreach m,$(MAINS),$(call bin_name,$(m)))
TESTPROGS := $(foreach m,$(TESTMAINS),$(call bin_name,$(m)))
UNIT_BIN  := $(BUILD)/bin/dt-unit-tests

.PHONY: all test demo deps clean bench
all: $(LIB_RT) $(LIB_HOST) $(PROGRAMS) $(TESTPROGS) $(UNIT_BIN)

$(BUILD)/obj/runtime/%.o: runtime/%.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $(RT_FLAGS) -c $< -o $@

$(BUILD)/obj/%.o: %.cc
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@

$(LIB_RT): $(call obj,$(RT_SRCS))
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

# Host-side code shared by the tools: safetensors I/O, rig files, synthetic frames, token files.
$(LIB_HOST): $(call obj,$(QUANT_SRCS) $(FW_SRCS) $(TOOL_SRCS))
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^

define program_rule
$(call bin_name,$(1)): $(call obj,$(1)) $(LIB_HOST) $(LIB_RT)
	@mkdir -p $$(dir $$@)
	$$(CXX) $$(CXXFLAGS) $$^ -o $$@ $$(LDLIBS)
endef
$(foreach m,$(MAINS) $(TESTMAINS),$(eval $(call program_rule,$(m))))

$(UNIT_BIN): $(call obj,$(UNIT_SRCS)) $(LIB_HOST) $(LIB_RT)
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) $^ -o $@ -lgtest -lgtest_main $(LDLIBS)

deps:
	@tools/install-deps.sh

test: deps
	@$(MAKE) --no-print-directory all
	@tests/run_all.sh $(BUILD)

demo: deps
	@$(MAKE) --no-print-directory all
	@tools/demo.sh $(BUILD)

clean:
	rm -rf $(BUILD)

-include $(shell find $(BUILD)/obj -name '*.d' 2>/dev/null)
