"""Pressure sweeps and the regime diagram (``heleshaw sweep``, paper section III).

- ``thresholds``: the thresholds P1, P2, P3 from regimes against overpressure, and the
  bisection that narrows them (pure functions, no simulation);
- ``plan``: the sweep's arguments, its folder (``sweep.json``, resumable), the per-run
  commands (the same for the local sweep and the emitted Slurm array);
- ``collect``: sweep.csv, thresholds.json and the figures from finished run folders;
- ``cli``: the command.
"""
