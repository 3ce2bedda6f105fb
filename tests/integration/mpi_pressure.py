"""The pressure solve shared by the ranks (coupling/pressure/distributed.py), checked from
inside ``mpirun -np N python mpi_pressure.py``: exits 0 and prints "OK" on rank 0 when every
check holds, raises (non-zero exit) at the first that does not.

A 0.04 m annulus on a 1 mm grid (4 700 unknowns); MIN_ROWS_PER_RANK is lowered so that three
levels of its hierarchy are distributed, as the finest two are at full scale. The layer is
a bed with a denser moving blob, fields seeded.
"""

import sys
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from mpi4py import MPI

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import coupling.pressure.distributed as dist  # noqa: E402
from coupling.geometry import domain_area_fraction  # noqa: E402
from coupling.grid import CellGrid  # noqa: E402
from coupling.pressure import GasParams, PressureSolver, SolverParams  # noqa: E402
from coupling.pressure.linalg import build_hierarchy, pcg  # noqa: E402

comm = MPI.COMM_WORLD
rank, size = comm.Get_rank(), comm.Get_size()
dist.MIN_ROWS_PER_RANK = 100

grid = CellGrid(r_in_m=0.003, r_out_m=0.04, h_m=1e-3)
params = GasParams(overpressure_pa=2000.0)
sparams = SolverParams(tol_pa=1e-4)
frac = domain_area_fraction(grid)
x, y = grid.centres()


def fields(t):
    """Solid fraction (a bed of 0.7 with a blob of 0.9 moving in +x) and its velocity."""
    cx = -0.01 + 0.2 * t
    blob = np.exp(-((x - cx) ** 2 + y ** 2) / (2 * 0.006 ** 2))
    rho = (0.7 + 0.2 * blob) * frac
    ux = 0.2 * blob
    return rho, ux, np.zeros_like(ux)


def check(cond, what):
    if not cond:
        raise AssertionError(f"rank {rank}/{size}: {what}")


# 1. Halo: the ghost slots receive their owners' values of a global vector.
m = 1000
off = dist.split(m, size)
lo, hi = int(off[rank]), int(off[rank + 1])
ghosts = np.array(sorted({(lo - 3) % m, (hi + 5) % m} - set(range(lo, hi))), dtype=np.int64)
halo = dist.Halo(ghosts, off, comm)
g = np.arange(m, dtype=float) * 1.5
ext = np.zeros(hi - lo + ghosts.size)
ext[:hi - lo] = g[lo:hi]
halo.exchange(ext)
check(np.array_equal(ext[hi - lo:], g[ghosts]), "halo exchange delivers the owners' values")
# accumulate: every rank adds 1 to each of its ghost slots; each owner counts who asked
own = np.zeros(hi - lo)
v = np.zeros_like(ext)
v[hi - lo:] = 1.0
halo.accumulate(v, own)
asked = comm.allgather(ghosts)
expect = np.zeros(m)
for gq in asked:
    expect[gq] += 1.0
check(np.array_equal(own, expect[lo:hi]), "halo accumulate adds the ghost contributions at their owners")

# 2. The distributed V-cycle is a symmetric preconditioner; distributed CG solves a system.
solver0 = PressureSolver(grid, params, sparams)
rho, ux, uy = fields(0.0)
solver0.steady(rho)
J = solver0._ml.levels[0].A
ml = build_hierarchy(J)
dh = dist.DistributedHierarchy(ml, comm)
check(dh.n_distributed >= 2, f"levels distributed: {dh.n_distributed}")
dh.set_finest(J)
n = J.shape[0]
rng = np.random.default_rng(5)
u, w = rng.normal(size=n), rng.normal(size=n)       # the same on every rank (same seed)
a, b = dh.lo, dh.hi
Mu, Mw = dh._precondition(u[a:b].copy()), dh._precondition(w[a:b].copy())
uMw = comm.allreduce(float(u[a:b] @ Mw))
wMu = comm.allreduce(float(w[a:b] @ Mu))
check(abs(uMw - wMu) <= 1e-11 * abs(uMw), f"V-cycle symmetric: {uMw!r} vs {wMu!r}")
check(comm.allreduce(float(u[a:b] @ Mu)) > 0, "V-cycle positive")
xs = np.linalg.solve(J.toarray(), u)
res = dh.pcg(u[a:b], 1e-12, 200, np.ones(b - a), 0.0, -1.0)
check(res.converged and np.allclose(res.x, xs, rtol=0, atol=1e-9 * np.max(np.abs(xs))), "distributed CG solves J x = u")
ser = pcg(J, u, ml, 1e-12, 200, np.ones(n), 0.0, -1.0)
check(abs(res.iterations - ser.iterations) <= 2, f"CG iterations {res.iterations} (serial {ser.iterations})")
all_x = comm.allgather(res.x)
check(all(np.array_equal(all_x[0], xq) for xq in all_x), "every rank has the same solution to the bit")

# 2b. A hierarchy of the same patterns (kept aggregates, other values) is taken by refresh():
# the same V-cycle to the bit as a new DistributedHierarchy; another pattern is refused.
from coupling.pressure.linalg import Aggregation  # noqa: E402
agg = Aggregation()
build_hierarchy(J, agg)
J2 = J.copy()
J2.data = J2.data * (1.0 + 0.2 * np.cos(np.arange(J2.data.size)))     # other values ...
J2 = ((J2 + J2.T) * 0.5).tocsr()                                       # ... symmetric again
J2.sort_indices()
ml2 = build_hierarchy(J2, agg)
fresh = dist.DistributedHierarchy(ml2, comm)
check(dh.refresh(ml2), "refresh takes a hierarchy of the same patterns")
check(np.array_equal(dh._precondition(u[a:b].copy()), fresh._precondition(u[a:b].copy())),
      "a refreshed hierarchy's V-cycle is a new one's to the bit")
other = build_hierarchy(sp.csr_matrix(J2[: n // 2, : n // 2]))
check(not dh.refresh(other), "refresh refuses another pattern")
dh.refresh(ml)                                   # back to J's hierarchy for what follows
dh.set_finest(J)

# 3. Shared transient steps against the serial solver on the same fields.
shared = PressureSolver(grid, params, sparams, comm=comm)
serial = PressureSolver(grid, params, sparams)
Ps, Pr = shared.initial_pressure(), serial.initial_pressure()
rho_old = rho
worst = 0.0
for k in range(1, 7):
    rho, ux, uy = fields(k * 5e-4)
    Ps = shared.step(Ps, rho, ux, uy, 5e-4, solid_fraction_old_2d=rho_old)
    Pr = serial.step(Pr, rho, ux, uy, 5e-4, solid_fraction_old_2d=rho_old)
    rho_old = rho
    worst = max(worst, float(np.max(np.abs(Ps - Pr))))
    check(abs(shared.stats.mass_imbalance) < 1e-6, f"gas budget of the shared solve: {shared.stats.mass_imbalance}")
    # each rank forms the flows and the gas of its band of rows; their sums are the whole's
    fs, fr = shared.stats.flux, serial.stats.flux
    for what, a_, b_, tol in (("inlet flow", fs.inlet_m3_s, fr.inlet_m3_s, 1e-3 * abs(fr.inlet_m3_s)),
                              ("rim flow", fs.rim_m3_s, fr.rim_m3_s, 1e-3 * abs(fr.inlet_m3_s)),
                              ("storage rate", shared.stats.gas_storage_rate_m3_s,
                               serial.stats.gas_storage_rate_m3_s, 1e-3 * abs(fr.inlet_m3_s)),
                              ("gas content", shared.stats.gas_content_m3, serial.stats.gas_content_m3,
                               1e-8 * serial.stats.gas_content_m3)):
        check(abs(a_ - b_) <= tol, f"shared {what} {a_!r} against serial {b_!r}")
    check(abs(shared.gas_content_m3(Ps, rho) - shared.stats.gas_content_m3)
          <= 1e-12 * shared.stats.gas_content_m3, "stats.gas_content_m3 is gas_content_m3 of the result")
check(worst <= 5 * sparams.tol_pa, f"shared and serial pressures within the tolerance: {worst:.3g} Pa")
every = comm.allgather(Ps)
check(all(np.array_equal(every[0], p) for p in every), "every rank returns the same pressure to the bit")
check(shared._disagreements == 0, "the ranks' inputs agreed")

# 4. Inputs apart on one rank: rank 0's are taken, and the answer is rank 0's.
rho, ux, uy = fields(0.004)
bad = rho.copy()
if rank == size - 1:
    bad[grid.shape[0] // 2, grid.shape[1] // 2] += 1e-3
P1 = shared.step(Ps, bad, ux, uy, 5e-4, solid_fraction_old_2d=rho_old)
check(shared._disagreements == 1, f"the disagreement was seen: {shared._disagreements}")
every = comm.allgather(P1)
check(all(np.array_equal(every[0], p) for p in every), "after a disagreement every rank has rank 0's pressure")

# 5. A solve that fails, fails on every rank with the same message (no rank left waiting).
from coupling.errors import NumericalError  # noqa: E402
strict = PressureSolver(grid, params, SolverParams(tol_pa=1e-12, max_newton_iterations=1), comm=comm)
try:
    strict.step(strict.initial_pressure(), rho, ux, uy, 5e-4)
    msg = None
except NumericalError as exc:
    msg = str(exc)
check(msg is not None and "did not converge in 1 iterations" in msg, f"the failure is reported: {msg!r}")
check(all(m == msg for m in comm.allgather(msg)), "every rank reports the same failure")

if rank == 0:
    print(f"OK {size} ranks, {dh.n_distributed} distributed levels, shared vs serial {worst:.2e} Pa")
