# Builds the heleshaw plugin libraries (fix plate_friction + registration shim), one per
# engine; both share the force law of plate_friction_law.h:
#   make            -> build/libheleshaw_fixes.so          (LIGGGHTS-PUBLIC 3.8)
#                      build/libheleshaw_lammps_fixes.so   (LAMMPS, tested with 29 Sep 2021: Debian 12)
#   make liggghts   -> the LIGGGHTS one only
#   make lammps     -> the LAMMPS one only
#   make clean
# Variables: CXX (default mpicxx),
#            LIGGGHTS_INC (default /usr/include/liggghts),
#            LIGGGHTS_LIB (directory of libliggghts.so, default: system linker path),
#            LAMMPS_INC (default /usr/include/lammps), LAMMPS_LIB (directory of
#            liblammps.so, default: system linker path),
#            OUT, OUT_LAMMPS (the two output files, e.g. a .tmp to mv into place).
#
# Debian 12's liblammps-dev ships headers that include "fmt/format.h" (LAMMPS's bundled
# {fmt} 7) without that header; lammps/compat/fmt/format.h stands in for it (declarations
# only, see there). It comes after LAMMPS_INC, so a LAMMPS tree that has the real one
# uses that.

CXX ?= mpicxx
ifeq ($(origin CXX),default)
CXX = mpicxx
endif
LIGGGHTS_INC ?= /usr/include/liggghts
LIGGGHTS_LIB ?=
LAMMPS_INC ?= /usr/include/lammps
LAMMPS_LIB ?=
CXXFLAGS ?= -O2 -g -Wall -Wno-unused-result
LDLIBS = $(if $(LIGGGHTS_LIB),-L$(LIGGGHTS_LIB)) -lliggghts
LDLIBS_LAMMPS = $(if $(LAMMPS_LIB),-L$(LAMMPS_LIB)) -llammps

LAW = plate_friction_law.h

SRC = fix_plate_friction.cpp pair_gran_heleshaw.cpp heleshaw_plugin.cpp
HDR = fix_plate_friction.h pair_gran_heleshaw.h gran_contact_params.h liggghts_granular_compat.h screen_filter.h $(LAW)
OUT = build/libheleshaw_fixes.so

SRC_LAMMPS = lammps/fix_plate_friction.cpp lammps/heleshaw_lammps_plugin.cpp
HDR_LAMMPS = lammps/fix_plate_friction.h lammps/compat/fmt/format.h screen_filter.h $(LAW)
OUT_LAMMPS = build/libheleshaw_lammps_fixes.so

all: $(OUT) $(OUT_LAMMPS)

liggghts: $(OUT)

lammps: $(OUT_LAMMPS)

$(OUT): $(SRC) $(HDR) Makefile
	@test -f $(LIGGGHTS_INC)/fix.h || { echo "LIGGGHTS headers not found in $(LIGGGHTS_INC): apt-get install libliggghts-dev (or set LIGGGHTS_INC)"; exit 1; }
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fPIC -shared -I. -I$(LIGGGHTS_INC) $(SRC) -o $@ $(LDLIBS)

$(OUT_LAMMPS): $(SRC_LAMMPS) $(HDR_LAMMPS) Makefile
	@test -f $(LAMMPS_INC)/fix.h -a -f $(LAMMPS_INC)/library.h || { echo "LAMMPS headers not found in $(LAMMPS_INC): apt-get install lammps liblammps-dev (or set LAMMPS_INC)"; exit 1; }
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -fPIC -shared -I. -I$(LAMMPS_INC) -Ilammps/compat $(SRC_LAMMPS) -o $@ $(LDLIBS_LAMMPS)

clean:
	rm -rf build

.PHONY: all liggghts lammps clean
