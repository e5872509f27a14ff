# Builds ibvs_step (the timed ViSP IBVS step) against Debian's ViSP 3.5.
#   make                    -> build/ibvs_step
#   make BUILD_DIR=/tmp/x   -> /tmp/x/ibvs_step
# ViSP's flags come from pkg-config (visp.pc, shipped by libvisp-dev); without it (only the module
# packages libvisp-{core,vs,visual-features}-dev installed) the module libraries are linked
# directly, their headers being on the compiler's multiarch include path. The compiler is
# make's $(CXX) (g++ unless CXX is set).
CXXFLAGS ?=
BUILD_DIR ?= build
VISP_CFLAGS ?= $(shell pkg-config --cflags visp 2>/dev/null)
VISP_LIBS ?= $(shell pkg-config --libs visp 2>/dev/null || echo -lvisp_vs -lvisp_visual_features -lvisp_core)

$(BUILD_DIR)/ibvs_step: ibvs_step.cpp Makefile
	@mkdir -p $(BUILD_DIR)
	$(CXX) -std=c++14 -O2 $(CXXFLAGS) $(VISP_CFLAGS) ibvs_step.cpp -o $@ $(VISP_LIBS)

clean:
	rm -rf build

.PHONY: clean
