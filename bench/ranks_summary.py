"""The 2-ranks-against-1 figures of a bench/bench_ranks.sh log, round by round, with the bound
that the work itself sets (issue 11).

    ROUNDS=3 bash bench/bench_ranks.sh > ranks.log
    .venv/bin/python bench/ranks_summary.py ranks.log

Per round: the coupled intervals (loop_s) of 1 rank with the pressure solved on the second
core (the default), of 1 rank solving in turn on one core (``overlap_pressure = false``),
of 2 ranks sharing the solve and of 2 ranks with rank 0 solving alone; the ratios 2 ranks /
1 rank; and the bound

    2 ranks / 1 rank  <=  2 T_1 / T_1core

where T_1 is the default 1-rank run and T_1core the same run with all its work (DEM,
deposition, solve, drag) on one core: two cores cannot do that work in less than T_1core / 2
(unless the work itself shrinks when split, which it does not: the DEM scales about 2.0x,
the shared solve 1.2-1.6x), while the 1-rank run already has the solve on the other core
for free. When the solve is a large share of the work this bound is below 1.7. Two more
columns: ``of bound``, the share of the bound that 2 ranks reach (how well the work is
split), and ``no solve``, 1 rank against the 2-rank run less its pressure solve
(``loop_s - pressure_s``): what 2 ranks would give if the solve cost nothing, i.e. with a
spare core for it, as the 1-rank run has.
"""

from __future__ import annotations

import json
import re
import sys
from collections import defaultdict


def main(path: str) -> None:
    rounds: dict[int, dict[str, dict]] = defaultdict(dict)
    pat = re.compile(r"^round (\d+) np (\d+) (\S+) RESULT (\{.*\})\s*$")
    for line in open(path, encoding="utf-8"):
        m = pat.match(line)
        if not m:
            continue
        rnd, np_, setting, res = int(m[1]), int(m[2]), m[3], json.loads(m[4])
        key = {(1, "numerics.share_pressure_solve=true"): "1r", (1, "numerics.overlap_pressure=false"): "1r_core",
               (2, "numerics.share_pressure_solve=true"): "2r", (2, "numerics.share_pressure_solve=false"): "2r_alone"
               }.get((np_, setting))
        if key:
            rounds[rnd][key] = res
    if not rounds:
        sys.exit(f"{path}: no 'round R np N SETTING RESULT {{...}}' lines (bench/bench_ranks.sh's output)")
    print(f"{'round':>5}{'1 rank':>9}{'1 core':>9}{'2 ranks':>9}{'2r alone':>9}{'2r/1r':>8}{'2r/1core':>9}"
          f"{'bound':>7}{'of bound':>9}{'no solve':>9}{'solve 1c':>9}{'solve 2r':>9}{'dem 1r':>8}{'dem 2r':>8}")
    for rnd in sorted(rounds):
        r = rounds[rnd]
        if not {"1r", "1r_core", "2r"} <= r.keys():
            continue
        t1, tc, t2 = r["1r"]["loop_s"], r["1r_core"]["loop_s"], r["2r"]["loop_s"]
        ta = r["2r_alone"]["loop_s"] if "2r_alone" in r else float("nan")
        bound = 2 * t1 / tc
        free = t1 / (t2 - r["2r"]["timers"]["pressure_s"])
        print(f"{rnd:>5}{t1:>9.2f}{tc:>9.2f}{t2:>9.2f}{ta:>9.2f}{t1 / t2:>8.2f}{tc / t2:>9.2f}{bound:>7.2f}"
              f"{t1 / t2 / bound:>9.2f}{free:>9.2f}"
              f"{r['1r_core']['timers']['pressure_s']:>9.2f}{r['2r']['timers']['pressure_s']:>9.2f}"
              f"{r['1r']['timers']['dem_s']:>8.2f}{r['2r']['timers']['dem_s']:>8.2f}")
    print("(seconds of the coupled intervals; bound = 2 x (1 rank) / (1 core): the most 2 ranks / 1 rank can be "
          "while 1 rank solves on the second core for free; of bound = (2r/1r) / bound; no solve = 1 rank / (2 ranks "
          "less their pressure solve))")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: ranks_summary.py RANKS_LOG")
    main(sys.argv[1])
