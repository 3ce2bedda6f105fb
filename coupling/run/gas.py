"""The gas side of a coupling interval: one pressure stepper with the same interface for the
synchronous solve and the solve overlapped with the DEM, and the gas budget.

Time pairing of the gas equation (paper eq. 2): the pressure P(t_k) is advanced from
P(t_{k-1}) over the interval [t_{k-1}, t_k] that has just ended, with the solid fractions at
its two ends and ITS length, so that the storage term d(phi P)/dt divides each porosity
change by the time it took (intervals vary: the travel limit, landing on snapshots). The
first pressure, P(t_0), is the frozen-grain solve over the first interval (the valve opens
one interval before t = 0, so that the sharp initial front at the inlet does not kick the
grains).

``SyncPressure``: the drag of interval k uses P(t_k). ``OverlappedPressure``: rank 0 solves
P(t_k) on a second thread while LIGGGHTS runs interval k (LIGGGHTS runs in C without the GIL,
so the two use two cores), and the drag of interval k uses P(t_{k-1}): the drag lags the
pressure by one interval. Without a spare core it solves the same P(t_k) in turn, with the
same numbers. ``shared=True`` (several ranks and no spare core, the case's
``numerics.share_pressure_solve``): every rank holds a solver on the run's communicator and
takes part in every solve (coupling/pressure/distributed.py), instead of waiting for rank 0;
every rank then has the pressure without a broadcast. Both are used as

    P = stepper.first(fields_0, interval_0)          # once, before the first interval
    stepper.launch(fields_k, interval_k)             # as interval k starts
    P = stepper.collect(fields_k)                    # after it, at t_k (k >= 1)

and both hand every rank the same pressure (broadcast from rank 0).
"""

from __future__ import annotations

import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from coupling.run.threads import free_thread_affinity


class GridFields(NamedTuple):
    """The grid fields of one instant: 2D solid fraction and the solid velocity that carries
    the gas [m/s] (vanishing where there is no medium)."""
    solid_fraction_2d: np.ndarray
    ux_m_s: np.ndarray
    uy_m_s: np.ndarray


@dataclass
class GasBudget:
    """Gas over the run, as volume at P_atm [m^3]: what came in at the inlet, what left at the
    rim (summed over the solved intervals) and what was in the layer at t = 0, so that the
    gas in the layer at any time can be checked against initial + in - out."""

    initial_m3: float = 0.0
    in_m3: float = 0.0
    out_m3: float = 0.0
    stored_m3: float = 0.0          # in the layer after the last solved interval

    def record(self, pressure, in_m3, out_m3, stored_m3):
        self.in_m3 += in_m3
        self.out_m3 += out_m3
        self.stored_m3 = stored_m3
        return pressure

    @property
    def excess_m3(self) -> float:
        """Gas in the layer minus (initial + in - out): what the discretisation lost (> 0: made)."""
        return self.stored_m3 - (self.initial_m3 + self.in_m3 - self.out_m3)


def gas_step(solver, pressure, fields, fields_old, dt_s, solid_motion=True):
    """P at the end of one interval of ``dt_s`` [s] whose solid fraction went from
    ``fields_old[0]`` to ``fields[0]`` (solid velocity ``fields[1:]`` at its end), the gas
    that came in at the inlet and left at the rim over it, and the gas then in the layer
    (volumes at P_atm [m^3]). ``solid_motion=False`` (the diagnostic
    ``numerics.gas_sees_solid_motion = false``): the gas sees ``fields[0]`` over the whole
    interval and no solid velocity, i.e. no compaction overpressure."""
    if not solid_motion:
        zero = np.zeros_like(fields[1])
        fields = fields_old = GridFields(fields[0], zero, zero)
    P = solver.step(pressure, fields[0], fields[1], fields[2], dt_s, solid_fraction_old_2d=fields_old[0])
    stats = solver.stats
    return P, stats.flux.inlet_m3_s * dt_s, stats.flux.rim_m3_s * dt_s, stats.gas_content_m3


class SyncPressure:
    """P(t_k) solved on rank 0 (or, ``shared``, by every rank together) when interval k has
    ended; the drag of interval k+1 uses it."""

    def __init__(self, solver, comm, timers, gas: GasBudget | None = None, solid_motion: bool = True,
                 shared: bool = False):
        # solver: rank 0 only, or (shared) every rank's, on a communicator of all the ranks
        self.solver, self.comm, self.timers = solver, comm, timers
        self.solid_motion = solid_motion       # False: numerics.gas_sees_solid_motion = false
        self.shared = bool(shared)
        self.solves = solver is not None and (self.shared or comm.Get_rank() == 0)
        self.gas = gas if gas is not None else GasBudget()
        self.pressure = comm.bcast(solver.initial_pressure() if solver is not None else None, root=0)
        self.prev: tuple[GridFields, float] | None = None    # fields and length of the last interval

    def _share(self, pressure):
        """The pressure on every rank: each has it when they solved it together."""
        return pressure if self.shared else self.comm.bcast(pressure, root=0)

    def first(self, fields: GridFields, interval_s: float) -> np.ndarray:
        """P(t_0): the valve opened one interval before t = 0 with the grains held still."""
        tc = time.perf_counter()
        if self.solves:
            self.gas.initial_m3 = self.solver.gas_content_m3(self.pressure, fields[0])
            self.pressure = self.gas.record(*gas_step(self.solver, self.pressure, fields, fields, interval_s,
                                                       self.solid_motion))
        self.pressure = self._share(self.pressure)
        self.timers.pressure_s += time.perf_counter() - tc
        return self.pressure

    def launch(self, fields: GridFields, interval_s: float) -> None:
        self.prev = (fields, interval_s)

    def collect(self, fields: GridFields) -> np.ndarray:
        """P(t_k) from P(t_{k-1}) over the interval that just ended: its porosity change over
        ITS length (eq. 2, storage term)."""
        tc = time.perf_counter()
        if self.solves:
            old, dt = self.prev
            self.pressure = self.gas.record(*gas_step(self.solver, self.pressure, fields, old, dt, self.solid_motion))
        self.timers.pressure_s += time.perf_counter() - tc
        self.pressure = self._share(self.pressure)
        return self.pressure

    def close(self) -> None:
        pass


class OverlappedPressure(SyncPressure):
    """P(t_k) solved on a second thread of rank 0 while LIGGGHTS runs interval k+1, whose drag
    therefore uses P(t_{k-1}... t_k): the drag lags the pressure by one interval.

    ``thread``: solve on the second thread (the run passes whether the node has a spare
    core, coupling/run/threads.spare_core), or False: solve the same P(t_k) from the same
    fields in the run's own thread as interval k+1 starts, the other ranks waiting. Both give
    the same numbers to the
    bit (the solve's inputs and the moment its result is used are the same); the thread only
    pays when a core is free for it. With as many ranks as cores (``mpirun -np 2`` here) the
    thread shares a core with LIGGGHTS, and every rank waits, step by step, for the one it
    slows: measured at full scale, 2000 steps, 2 ranks, 21.3-22.1 s with the thread against
    18.7-18.9 s solving in turn (the DEM 18.3-19.2 s against 10.1-10.3 s)."""

    def __init__(self, solver, comm, timers, gas: GasBudget | None = None, solid_motion: bool = True,
                 thread: bool = True, shared: bool = False):
        super().__init__(solver, comm, timers, gas, solid_motion, shared)
        if self.shared and thread:
            raise ValueError("OverlappedPressure: a solve shared by the ranks runs in turn, not on a thread")
        self.threaded = bool(thread)
        self.executor = (ThreadPoolExecutor(max_workers=1, thread_name_prefix="heleshaw-pressure",
                                            initializer=free_thread_affinity)
                         if solver is not None and self.threaded else None)
        self.pending: Future | None = None

    def launch(self, fields: GridFields, interval_s: float) -> None:
        # P(t_k) from P(t_{k-1}) over the interval that just ended (its porosity change over
        # its own length), on the other core while LIGGGHTS runs this interval (ctypes
        # releases the GIL); the drag of the next interval uses it
        if self.prev is not None and self.solves:
            old, dt = self.prev
            if self.executor is not None:
                self.pending = self.executor.submit(gas_step, self.solver, self.pressure, fields, old, dt,
                                                    self.solid_motion)
            else:                         # no spare core: the same solve, in this thread; its
                tc = time.perf_counter()  # result (or error) is taken at collect(), as the thread's
                self.pending = Future()
                try:
                    self.pending.set_result(gas_step(self.solver, self.pressure, fields, old, dt, self.solid_motion))
                except Exception as exc:  # noqa: BLE001 -- re-raised by collect(), on rank 0
                    self.pending.set_exception(exc)
                self.timers.pressure_s += time.perf_counter() - tc
        self.prev = (fields, interval_s)

    def collect(self, fields: GridFields) -> np.ndarray:
        if self.pending is not None:      # P(t_{k-1}), solved while (or before) LIGGGHTS ran the last interval
            tc = time.perf_counter()
            self.pressure = self.gas.record(*self.pending.result())
            self.pending = None
            self.timers.pressure_s += time.perf_counter() - tc
        self.pressure = self._share(self.pressure)
        return self.pressure

    def close(self) -> None:
        if self.executor is not None:
            self.executor.shutdown(wait=True)
