# Builds the heleshaw plugin library (fix plate_friction + registration shim)
# against the installed LIGGGHTS-PUBLIC 3.8 headers and shared library.
#   make            -> build/libheleshaw_fixes.so
#   make clean
# Variables: CXX (default mpicxx), LIGGGHTS_INC (default /usr/include/liggghts),
#            LIGGGHTS_LIB (directory of libliggghts.so, default: system linker path).

CXX ?= mpicxx
ifeq ($(origin CXX),default)
CXX = mpicxx
endif
LIGGGHTS_INC ?= /usr/include/liggghts
LIGGGHTS_LIB ?=
CXXFLAGS ?= -O2 -g -Wall -Wno-unused-result
LDLIBS = $(if $(LIGGGHTS_LIB),-L$(LIGGGHTS_LIB)) -lliggghts

SRC = fix_plate_friction.cpp heleshaw_plugin.cpp
HDR = fix_plate_friction.h
OUT = build/libheleshaw_fixes.so

all: $(OUT)

$(OUT): $(SRC) $(HDR) Makefile
	@test -f $(LIGGGHTS_INC)/fix.h || { echo "LIGGGHTS headers not found in $(LIGGGHTS_INC): apt-get install libliggghts-dev (or set LIGGGHTS_INC)"; exit 1; }
	@mkdir -p build
	$(CXX) $(CXXFLAGS) -fPIC -shared -I. -I$(LIGGGHTS_INC) $(SRC) -o $@ $(LDLIBS)

clean:
	rm -rf build

.PHONY: all clean
