"""The paper's measures (section III, V, VI; eq. 8-9) as pure functions of grains and fields.

Public API
----------
- :class:`MeasureParams` -- every threshold and resolution, with units.
- :class:`Measurer` -- ``Measurer(initial_snapshot, params).measure(snapshot) -> dict``
  (cached initial state; use it in a time loop), ``.fields(snapshot)`` for the masks.
- :func:`measure_all` -- ``measure_all(snapshot, initial_snapshot, params) -> dict``.
- :func:`fraction_measures` -- A_c, r_c, r_d from gridded solid-fraction fields alone.
- :func:`summarize_series` and friends (``coupling.measure.series``) -- growth-stop,
  breakthrough and front-at-rim times from a time series.
- :mod:`coupling.measure.synthetic` -- synthetic packings with known answers.

A snapshot is anything with ``x_m, y_m, r_m`` [m], optional ``id``, ``t_s`` [s], and the
cell geometry ``r_in_m, r_out_m`` [m] as attributes or mapping keys (a
``coupling.io.Snapshot`` is one). No files, no MPI here.
"""

from coupling.measure.params import MeasureParams
from coupling.measure.measures import (MEASURE_UNITS, MeasureFields, Measurer, fraction_measures,
                                       measure_all)
from coupling.measure.series import SERIES_UNITS, summarize_series

__all__ = ["MeasureParams", "Measurer", "MeasureFields", "measure_all", "fraction_measures",
           "MEASURE_UNITS", "SERIES_UNITS", "summarize_series"]
