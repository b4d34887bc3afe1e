# cncnet — one Makefile. Targets: all test test-oracle asan bench bench-render bench-train bench-kinds bench-long bench-real bench-cam bench-learn demo deps clean (see README).
CC      ?= gcc
CXX     ?= g++
OPT     ?= -O2
CFLAGS  ?= $(OPT) -g
CXXFLAGS?= $(OPT) -g
WARN     = -Wall -Wextra -Wshadow -Wstrict-prototypes -Wmissing-prototypes -Wpointer-arith \
           -Wformat-security -Wno-unused-parameter
# FreeType's headers live under freetype2/ (Debian libfreetype-dev). OSMesa is not linked: it
# is loaded when a picture is drawn (src/render/scene.c says why).
ALL_CFLAGS   = -std=c11 -D_POSIX_C_SOURCE=200809L $(WARN) -fopenmp -Iinclude -Isrc \
               -I/usr/include/freetype2 $(CFLAGS) $(SAN)
ALL_CXXFLAGS = -std=c++17 -Wall -Wextra -Wno-unused-parameter -fopenmp -Iinclude -Isrc $(CXXFLAGS) $(SAN)
LDLIBS   = -lOpenMeshTools -lOpenMeshCore -lpolyclipping -lcjson -ldnnl -lopenblas -lmodbus -lpng -lfreetype \
           -ldl -lstdc++ -lm
LDFLAGS += -fopenmp $(SAN)

# Open MPI for data-parallel pretraining (src/dist): found through its compiler wrapper;
# without it (or with NO_MPI=1) src/dist builds its one-process fallback.
ifeq ($(NO_MPI),)
MPI_CFLAGS := $(shell mpicc --showme:compile 2>/dev/null)
MPI_LIBS   := $(shell mpicc --showme:link 2>/dev/null)
endif

B       ?= build
ifneq ($(strip $(MPI_LIBS)),)
LDLIBS  += $(MPI_LIBS)
$(B)/obj/src/dist/dist.o: ALL_CFLAGS += -DCNC_HAVE_MPI $(MPI_CFLAGS)
endif
LIB_C    = $(filter-out src/cli/%,$(wildcard src/*/*.c))
LIB_CXX  = $(wildcard src/*/*.cpp)
CLI_C    = $(wildcard src/cli/*.c)
LIB_OBJ  = $(LIB_C:%.c=$(B)/obj/%.o) $(LIB_CXX:%.cpp=$(B)/obj/%.o)
CLI_OBJ  = $(CLI_C:%.c=$(B)/obj/%.o)
TESTS_C  = $(wildcard tests/test_*.c)
TESTS    = $(TESTS_C:tests/%.c=$(B)/tests/%)
LIBA     = $(B)/libcncnet.a
BIN      = $(B)/cncnet

.PHONY: all test test-oracle asan bench bench-render bench-train bench-kinds bench-long bench-real bench-cam bench-learn demo deps clean
all: $(BIN) $(TESTS)

$(B)/obj/%.o: %.c
	@mkdir -p $(dir $@)
	$(CC) $(ALL_CFLAGS) -MMD -MP -c $< -o $@
$(B)/obj/%.o: %.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(ALL_CXXFLAGS) -MMD -MP -c $< -o $@
$(LIBA): $(LIB_OBJ)
	@mkdir -p $(dir $@)
	rm -f $@ && ar rcs $@ $^
$(BIN): $(CLI_OBJ) $(LIBA)
	$(CC) $(LDFLAGS) -o $@ $(CLI_OBJ) $(LIBA) $(LDLIBS)
$(B)/tests/%: tests/%.c tests/testlib.h $(LIBA)
	@mkdir -p $(dir $@)
	$(CC) $(ALL_CFLAGS) -Itests -o $@ $< $(LIBA) $(LDFLAGS) $(LDLIBS)
# Finite-difference tests compile the network and training code again in double precision
# (-DNN_DOUBLE); those objects take precedence over the float ones in the library.
NN_SRC   = $(wildcard src/nn/*.c src/train/*.c)
$(B)/tests/test_fd_%: tests/test_fd_%.c tests/testlib.h $(NN_SRC) $(LIBA)
	@mkdir -p $(dir $@)
	$(CC) $(ALL_CFLAGS) -DNN_DOUBLE -Itests -o $@ $< $(NN_SRC) $(LIBA) $(LDFLAGS) $(LDLIBS)
$(B)/bench: tests/bench/bench.c $(LIBA)
	$(CC) $(ALL_CFLAGS) -o $@ $< $(LIBA) $(LDFLAGS) $(LDLIBS)

# Installs the Debian packages when one is missing (a no-op otherwise).
deps:
	@scripts/install-deps.sh

# The test suite: unit tests (each binary exits non-zero on failure) and CLI tests, built and
# run on every CPU (tests/run-tests.sh: JOBS at once; JOBS=1 runs them one by one).
NPROC := $(shell getconf _NPROCESSORS_ONLN 2>/dev/null || echo 1)
test: deps
	@$(MAKE) --no-print-directory -j$(NPROC) all
	@B=$(B) tests/run-tests.sh

# Opt-in: the PyTorch oracle (Debian python3-torch, about 130 packages, so not in `make test`,
# where tests/cli/nn_torch.sh reports SKIP).
test-oracle: deps
	@scripts/install-deps.sh python3-torch
	@$(MAKE) --no-print-directory all
	@CNCNET=$(B)/cncnet sh tests/cli/nn_torch.sh

# The same suite under AddressSanitizer and UndefinedBehaviorSanitizer (tests/lsan.supp: a
# leak inside Mesa's OSMesa, not ours).
asan: deps
	@$(MAKE) --no-print-directory -j$(NPROC) B=build-asan OPT=-O1 \
	    SAN="-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined" all
	@ASAN_OPTIONS=detect_leaks=1 LSAN_OPTIONS=suppressions=$(CURDIR)/tests/lsan.supp \
	    B=build-asan tests/run-tests.sh

bench: deps
	@$(MAKE) --no-print-directory $(BIN) $(B)/bench
	$(B)/bench

# Opt-in (about a minute): the time of each picture at 1600x1200 (docs/render.md); fails at 2 s.
bench-render: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-render.sh

# Opt-in, long (about 100 minutes): IoU against time for every bundled sample.
bench-train: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-train.sh

# Opt-in: every generated kind (seed 1) and every bundled sample planned with the defaults and a
# time budget (BENCH_KINDS_TIME seconds each, default 60), posted and simulated against its part:
# a table of IoU, simulator errors, gouges and cycle time; fails on any error or gouge (about
# 15 minutes at the default budget; tests/cli/kinds_sim.sh is the fast version in `make test`).
bench-kinds: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-kinds.sh

# Opt-in, long (about 95 minutes): the quality table, zero-shot / paper / fine-tuned, on the
# bundled samples and 10 generated parts.
bench-long: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-long.sh

# Opt-in, long (about 3.5 hours): real third-party CAD parts (BENCH_REAL_PARTS, ../shared/parts)
# at 60 s and 300 s; the table is docs/bench-real.md.
bench-real: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-real.sh

# Opt-in (about 25 minutes at 60 s): cncnet against FreeCAD 0.20's Path workbench on real parts
# (BENCH_CAM_PARTS), both simulated by cncnet sim; installs Debian's freecad (not in `make deps`);
# the table is docs/bench-cam.md.
bench-cam: deps
	@scripts/install-deps.sh freecad
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-cam.sh

# Opt-in, very long (about 63 hours with the defaults; restrict it with BENCH_LEARN_ONLY,
# BENCH_LEARN_TIMES, BENCH_LEARN_SEEDS): the gain of the learned variants (per-part training,
# the pretrained model, the paper's configuration) over the warm start alone, 3 seeds each, on
# ../shared/parts and generated parts; docs/training.md "The gain over the warm start".
bench-learn: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/bench-learn.sh

# The main job on a bundled sample: generate, carve a hand-written plan, evaluate.
demo: deps
	@$(MAKE) --no-print-directory $(BIN)
	@B=$(B) scripts/demo.sh

clean:
	rm -rf build build-asan

-include $(shell find $(B)/obj -name '*.d' 2>/dev/null)
