#!/bin/bash
# Issue 11's 2-ranks-against-1 figure at full scale, in interleaved rounds (the machine's speed
# drifts by tens of % within an hour: only side-by-side ratios count). Per round, the same
# coupled run of STEPS DEM steps (default 2840 = 16 ms after the valve) of the full-scale
# paper case (bench/scaling_cases/r_225mm, made by bench/bench_scaling.py) as
#   1 rank, the pressure solved on the second core (the default);
#   1 rank solving in turn on one core (numerics.overlap_pressure = false);
#   2 ranks sharing the solve (numerics.share_pressure_solve = true, the default);
#   2 ranks with rank 0 solving alone (share_pressure_solve = false).
# Each prints bench_scaling.py's RESULT line (loop_s: the coupled intervals; timers).
#     ROUNDS=3 STEPS=2840 bash bench/bench_ranks.sh > ranks.log
#     .venv/bin/python bench/ranks_summary.py ranks.log    # the table, the ratios and their bound
cd "$(dirname "$0")/.." || exit 1
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
STEPS=${STEPS:-2840}
CASE=bench/scaling_cases/r_225mm
[ -f "$CASE/case.toml" ] || .venv/bin/python bench/bench_scaling.py --radii 0.225 --ranks 1 --steps 10 > /dev/null
for round in $(seq 1 "${ROUNDS:-3}"); do
  for cfg in "1 numerics.share_pressure_solve=true" "1 numerics.overlap_pressure=false" \
             "2 numerics.share_pressure_solve=true" "2 numerics.share_pressure_solve=false"; do
    set -- $cfg
    line=$(mpirun -np "$1" .venv/bin/python bench/bench_scaling.py --child "$CASE" --steps "$STEPS" --set "$2" 2>/dev/null | tail -1)
    echo "round $round np $1 $2 $line"
  done
done
