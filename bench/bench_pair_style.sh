#!/bin/bash
# pair_style gran/heleshaw (the layer script's default since the eleventh session) against
# LIGGGHTS's pair_style gran at full scale, 1 and 2 ranks, in interleaved rounds (the machine's
# speed drifts by tens of % within minutes: only side-by-side ratios count). Per round and
# configuration, bench/bench_coupling.py on the shipped 2 kPa paper case, 2000 DEM steps from
# the valve's opening (relax_s = 0), no output: the uncoupled DEM (plain LIGGGHTS with fix
# plate_friction: the floor of the coupled run) and the coupled run, with their breakdowns.
# Both pair styles give the same numbers to the bit (tests/integration/test_pair_gran_heleshaw.py).
#     ROUNDS=3 bash bench/bench_pair_style.sh > pair_style.log
cd "$(dirname "$0")/.." || exit 1
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
STEPS=${STEPS:-2000}
for round in $(seq 1 "${ROUNDS:-3}"); do
  for np in 1 2; do
    for ps in gran/heleshaw gran; do
      echo "== round $round np $np $ps"
      mpirun -np "$np" .venv/bin/python bench/bench_coupling.py cases/paper_2p34kPa --steps "$STEPS" --repeats 1 \
        --set numerics.relax_s=0 --set injection.overpressure_pa=2000.0 --set numerics.pair_style=$ps 2>&1 \
        | grep -E "uncoupled|coupled "
    done
  done
done
