"""The pressure solve shared by the MPI ranks (issue 11): the linear solves of the Newton
iteration (CG or BiCGStab, and the V-cycle's large levels) distributed over the ranks' cores.

Why. Under ``mpirun -np N`` with as many ranks as cores, no core is free to solve the pressure
beside LIGGGHTS, and rank 0 solving alone made every other rank wait for it (at full scale,
2 ranks: 6.5 s of every 23.6 s). Sharing the solve puts every core to work on it.

What is shared, and what is not.

- Distributed: CG, BiCGStab (the Jacobian with the solid moving is not symmetric) and the
  V-cycle on the levels with at least ``MIN_ROWS_PER_RANK`` unknowns per rank (at full
  scale the finest level, 159 036 unknowns, and the first aggregate level, 27 346). Each
  rank owns one contiguous block of each such level's unknowns (equal counts); on the
  finest level these are bands of grid rows (the unknowns are the cells in row-major order),
  on the aggregate levels pyamg's aggregate order, which follows the rows too (the two halves
  of the finest level's rows share 304 of the 27 346 aggregates). A rank keeps its rows of
  the level's matrix with the columns renumbered: its own unknowns first, then the "ghost"
  unknowns of its neighbours that its rows reference, whose values it receives before every
  product (``Halo``).
- Each rank's own, besides: the Newton iteration's assembly, residual and Jacobian rows,
  formed on the rank's band of grid rows (its block and one row around it,
  coupling/pressure/band.py), and its part of the flows, storage and gas content, summed.
- Replicated: the Newton updates and decisions on the whole pressure (every rank holds the
  whole correction after each linear solve, gathered, so every rank holds the same
  pressure) and the AMG set-up, which every rank runs from the same fields (the deposit's
  sums are added on every rank) on the whole Jacobian. The small coarse levels are
  replicated too: their cost is a fraction of a level's, their distribution would cost
  messages.
- Reductions every rank agrees on to the bit (``Reducer``): with 2 ranks MPI's sum is a + b
  on one rank and b + a on the other, equal in IEEE arithmetic; with more, the sum is formed
  on rank 0 and broadcast. The ranks' CG and Newton decisions therefore agree, and no rank
  can stop while another iterates.

The smoother is Gauss-Seidel on each rank's own rows with its ghosts held at their values of
the last exchange (the "hybrid" Gauss-Seidel of parallel AMG codes): a block-diagonal
forward sweep before the coarse correction and the exactly reversed sweep after it, so that
the V-cycle stays a symmetric preconditioner. It is a different, slightly weaker smoother
than the serial one at the band edges; the iterates therefore differ from the serial solve's
within the solver's tolerance, not to the bit (a 1-rank run's numbers are the serial ones).

Pure array code: the communicator is handed in (an mpi4py communicator, which the solver
duplicates so that its messages never meet the driver's).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from coupling.pressure.linalg import (FINEST_CHAINS, CGResult, GaussSeidel, KrylovOps, bicgstab_loop,
                                     cg_loop, vcycle)

__all__ = ["DistributedHierarchy", "Halo", "MIN_ROWS_PER_RANK", "Reducer", "split"]

#: A level is distributed when it has at least this many unknowns per rank: below it a
#: level's sweep costs less than the messages around it (a product of the 2 548-unknown
#: third level of the full-scale grid takes 0.03 ms; a message ~0.01 ms).
MIN_ROWS_PER_RANK = 4000

_TAG = 7411


def split(n: int, size: int) -> NDArray[np.int64]:
    """Offsets of ``size`` contiguous blocks of n unknowns of (almost) equal counts:
    rank p owns [offsets[p], offsets[p + 1])."""
    return (np.arange(size + 1, dtype=np.int64) * n) // size


class Reducer:
    """Sums and maxima over the ranks that every rank receives to the bit."""

    def __init__(self, comm: Any) -> None:
        from mpi4py import MPI
        self.comm, self._mpi = comm, MPI
        self.size, self.rank = comm.Get_size(), comm.Get_rank()
        self._one = np.empty(1)
        self._out = np.empty(1)

    def sum(self, a: NDArray[np.float64]) -> NDArray[np.float64]:
        """The elementwise sum of ``a`` (contiguous float64) over the ranks."""
        a = np.ascontiguousarray(a, dtype=np.float64)
        out = np.empty_like(a)
        self._reduce(a, out, self._mpi.SUM)
        return out

    def sum_scalar(self, v: float) -> float:
        self._one[0] = v
        self._reduce(self._one, self._out, self._mpi.SUM)
        return float(self._out[0])

    def max_scalar(self, v: float) -> float:
        self._one[0] = v
        self._reduce(self._one, self._out, self._mpi.MAX)
        return float(self._out[0])

    def _reduce(self, a: NDArray[np.float64], out: NDArray[np.float64], op: Any) -> None:
        if self.size <= 2:                  # a + b and b + a: the same double
            self.comm.Allreduce(a, out, op=op)
        else:                               # one rank forms it: the same on every rank
            self.comm.Reduce(a, out, op=op, root=0)
            self.comm.Bcast(out, root=0)


class Halo:
    """The ghost values of one partitioned vector on this rank.

    The rank owns the global unknowns [lo, hi) (``offsets``); its rows reference ``ghosts``
    (sorted global indices outside [lo, hi)). A vector "with ghosts" has the rank's own
    values first and the ghosts after them, in that order. ``exchange`` fills the ghosts
    from their owners; ``accumulate`` does the reverse: values formed in the ghost slots
    (a restriction's partial sums) are added to their owners' entries.
    """

    def __init__(self, ghosts: NDArray[np.int64], offsets: NDArray[np.int64], comm: Any) -> None:
        from mpi4py import MPI
        self._mpi = MPI
        self.comm = comm
        rank, size = comm.Get_rank(), comm.Get_size()
        lo, hi = int(offsets[rank]), int(offsets[rank + 1])
        ghosts = np.asarray(ghosts, dtype=np.int64)
        if ghosts.size and (np.any(np.diff(ghosts) <= 0) or np.any((ghosts >= lo) & (ghosts < hi))):
            raise ValueError("Halo: ghosts must be sorted, unique and owned by other ranks")
        self.own = hi - lo
        self.n_ghosts = int(ghosts.size)
        owner = np.searchsorted(offsets, ghosts, side="right") - 1
        # the ghosts of one owner are one contiguous slice (sorted indices, contiguous blocks)
        self.recv: dict[int, slice] = {}
        wanted = []
        for q in range(size):
            pos = np.flatnonzero(owner == q)
            wanted.append(ghosts[pos])
            if q != rank and pos.size:
                self.recv[q] = slice(self.own + int(pos[0]), self.own + int(pos[-1]) + 1)
        asked = comm.alltoall(wanted)      # what every rank wants of this one's unknowns
        self.send = {q: (np.asarray(asked[q], dtype=np.int64) - lo).astype(np.intp)
                     for q in range(size) if q != rank and len(asked[q])}
        self._sbuf = {q: np.empty(idx.size) for q, idx in self.send.items()}
        self._rbuf = {q: np.empty(s.stop - s.start) for q, s in self.recv.items()}

    def exchange(self, x: NDArray[np.float64]) -> None:
        """x (own values, then ghosts): the ghosts receive their owners' current values."""
        reqs = [self.comm.Irecv(x[s], source=q, tag=_TAG) for q, s in self.recv.items()]
        for q, idx in self.send.items():
            buf = self._sbuf[q]
            np.take(x, idx, out=buf)
            reqs.append(self.comm.Isend(buf, dest=q, tag=_TAG))
        self._mpi.Request.Waitall(reqs)

    def accumulate(self, v: NDArray[np.float64], out: NDArray[np.float64]) -> None:
        """out (own values) += the values other ranks formed in their ghost slots of them;
        this rank's own ghost slots of ``v`` go to their owners."""
        reqs = [self.comm.Irecv(self._sbuf[q], source=q, tag=_TAG) for q in self.send]
        for q, s in self.recv.items():
            buf = self._rbuf[q]
            buf[:] = v[s]
            reqs.append(self.comm.Isend(buf, dest=q, tag=_TAG))
        self._mpi.Request.Waitall(reqs)
        for q, idx in self.send.items():
            out[idx] += self._sbuf[q]           # idx unique: one owner entry per ghost


def _renumber(indices: NDArray[np.int32], lo: int, hi: int
              ) -> tuple[NDArray[np.int32], NDArray[np.int64]]:
    """Columns of a rank's rows: own (lo <= c < hi) -> c - lo, others -> own count + their
    position among the sorted distinct others (the ghosts)."""
    cols = indices.astype(np.int64)
    own = (cols >= lo) & (cols < hi)
    ghosts = np.unique(cols[~own])
    local = np.where(own, cols - lo, (hi - lo) + np.searchsorted(ghosts, cols))
    return local.astype(np.int32), ghosts


class LocalRows:
    """This rank's rows [lo, hi) of an n x n CSR matrix of a distributed level, columns
    renumbered own-then-ghost (``Halo``). ``update(A)`` takes a new matrix with the same
    sparsity pattern (the finest level's Jacobian of every Newton iteration): its rows are a
    view of A's data, nothing is copied."""

    def __init__(self, A: sp.csr_matrix, offsets: NDArray[np.int64], comm: Any, chains: int) -> None:
        rank = comm.Get_rank()
        lo, hi = int(offsets[rank]), int(offsets[rank + 1])
        self.lo, self.hi = lo, hi
        a, b = int(A.indptr[lo]), int(A.indptr[hi])
        self._span = (a, b)
        self._indptr = (A.indptr[lo:hi + 1] - a).astype(np.int32)
        self._indices, ghosts = _renumber(A.indices[a:b], lo, hi)
        self._pattern = (A.indptr, A.indices)
        self.halo = Halo(ghosts, offsets, comm)
        self.shape = (hi - lo, hi - lo + int(ghosts.size))
        self.smoother = GaussSeidel(chains)
        self.A: sp.csr_matrix
        self.update(A)

    def same_pattern(self, A: sp.csr_matrix) -> bool:
        ip, ix = self._pattern
        return bool((A.indptr is ip or np.array_equal(A.indptr, ip)) and (A.indices is ix or np.array_equal(A.indices, ix)))

    def update(self, A: sp.csr_matrix) -> None:
        if not self.same_pattern(A):
            raise ValueError("LocalRows.update: the matrix has another sparsity pattern")
        a, b = self._span
        self.update_rows(A.data[a:b])

    def update_rows(self, data: NDArray[np.float64]) -> None:
        """The rows' new values, in the order of the whole matrix's CSR data (its [a, b) segment)."""
        if data.shape != (self._span[1] - self._span[0],):
            raise ValueError(f"LocalRows.update_rows: {data.shape[0]} values for {self._span[1] - self._span[0]} entries")
        self.A = sp.csr_matrix((data, self._indices, self._indptr), shape=self.shape, copy=False)

    def ext(self) -> NDArray[np.float64]:
        """A zero vector with this rank's own values and ghost slots."""
        return np.zeros(self.shape[1])


class LocalTransfer:
    """This rank's rows of a level's prolongation P (fine unknowns x coarse), for a coarse
    level that is distributed too (``coarse_offsets``: its columns renumbered with a coarse
    ``Halo``) or replicated (None: global columns, the restriction summed over the ranks)."""

    def __init__(self, P: sp.csr_matrix, fine_offsets: NDArray[np.int64],
                 coarse_offsets: NDArray[np.int64] | None, comm: Any, reducer: Reducer) -> None:
        rank = comm.Get_rank()
        lo, hi = int(fine_offsets[rank]), int(fine_offsets[rank + 1])
        rows = P[lo:hi].tocsr()
        self.reducer = reducer
        self._pattern = (P.indptr, P.indices)
        self._span = (int(P.indptr[lo]), int(P.indptr[hi]))
        if coarse_offsets is None:
            self.halo = None
            self.P = rows
            self.n_coarse_own = P.shape[1]
        else:
            clo, chi = int(coarse_offsets[rank]), int(coarse_offsets[rank + 1])
            local, ghosts = _renumber(rows.indices, clo, chi)
            self.halo = Halo(ghosts, coarse_offsets, comm)
            self.n_coarse_own = chi - clo
            self.P = sp.csr_matrix((rows.data, local, rows.indptr),
                                   shape=(hi - lo, chi - clo + int(ghosts.size)))
            self._ext = np.zeros(self.P.shape[1])
        self.R = self.P.T.tocsr()

    def same_pattern(self, P: sp.csr_matrix) -> bool:
        ip, ix = self._pattern
        return bool(P.shape[0] + 1 == ip.size and np.array_equal(P.indptr, ip) and np.array_equal(P.indices, ix))

    def update(self, P: sp.csr_matrix) -> None:
        """The values of a prolongation of the same pattern (``same_pattern``): the rows' data
        are a segment of P's, in the same order (P[lo:hi] keeps it)."""
        a, b = self._span
        self.P = sp.csr_matrix((np.array(P.data[a:b]), self.P.indices, self.P.indptr), shape=self.P.shape)
        self.R = self.P.T.tocsr()

    def restrict(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        """R r of this rank's fine residual: the coarse level's own part (distributed) or the
        whole coarse vector (replicated), summed over the ranks."""
        v = self.R @ r
        if self.halo is None:
            return self.reducer.sum(v)
        out = v[:self.n_coarse_own].copy()
        self.halo.accumulate(v, out)
        return out

    def prolong_add(self, xc: NDArray[np.float64], x: NDArray[np.float64]) -> None:
        """x (this rank's fine values) += P xc, xc the coarse level's own part or whole vector."""
        if self.halo is None:
            x += self.P @ xc
            return
        ext = self._ext
        ext[:self.n_coarse_own] = xc
        self.halo.exchange(ext)
        x += self.P @ ext


class DistributedHierarchy:
    """The V-cycle of a pyamg hierarchy ``ml`` (coupling/pressure/linalg.build_hierarchy)
    with its large levels distributed over the ranks of ``comm``, and CG and BiCGStab around it.

    Every rank builds the same hierarchy (the same matrix, a deterministic set-up) and keeps
    its rows of the distributed levels; ``set_finest(J)`` (the whole matrix) or
    ``set_finest_rows(J_rows)`` (this rank's rows of it, all columns) puts the Newton
    iteration's current matrix on the finest level (the coarse levels keep the Galerkin
    products of the matrix the hierarchy was built from, as in the serial solve). ``pcg``
    has the serial ``linalg.pcg``'s stopping rules on this rank's rows and returns the whole
    solution on every rank. At least the finest level must be large enough to distribute.
    """

    def __init__(self, ml: Any, comm: Any, reducer: Reducer | None = None,
                 min_rows_per_rank: int | None = None) -> None:
        from mpi4py import MPI
        self._mpi = MPI
        self.ml, self.comm = ml, comm
        self.size, self.rank = comm.Get_size(), comm.Get_rank()
        self.reducer = reducer or Reducer(comm)
        levels = ml.levels
        if min_rows_per_rank is None:
            min_rows_per_rank = MIN_ROWS_PER_RANK
        n_dist = 0
        while n_dist < len(levels) - 1 and levels[n_dist].A.shape[0] >= min_rows_per_rank * self.size:
            n_dist += 1
        if n_dist == 0:
            raise ValueError(f"DistributedHierarchy: {levels[0].A.shape[0]} unknowns are too few to share "
                             f"over {self.size} ranks (at least {min_rows_per_rank} per rank)")
        self.n_distributed = n_dist
        self.offsets = [split(levels[k].A.shape[0], self.size) for k in range(n_dist)]
        self.rows = [LocalRows(levels[k].A, self.offsets[k], comm, FINEST_CHAINS if k == 0 else 1)
                     for k in range(n_dist)]
        self.transfers = [LocalTransfer(levels[k].P, self.offsets[k],
                                        self.offsets[k + 1] if k + 1 < n_dist else None, comm, self.reducer)
                          for k in range(n_dist)]
        n = levels[0].A.shape[0]
        off = split(n, self.size)
        self._counts = np.diff(off).astype(np.int64)
        self._displs = off[:-1].astype(np.int64)
        self.lo, self.hi = int(off[self.rank]), int(off[self.rank + 1])

    def refresh(self, ml: Any) -> bool:
        """Take the operators of a new hierarchy whose distributed levels have the patterns of
        this one's (linalg.Aggregation keeps the aggregates, so they repeat from set-up to
        set-up): the values only, without new halos, renumbering or messages; the result is
        the hierarchy ``DistributedHierarchy(ml, ...)`` would make. False, and nothing
        changed, when a pattern or the number of levels differs. (At full scale on 2 ranks a
        new DistributedHierarchy took 65 ms in the coupled run, more than the set-up itself.)"""
        levels = ml.levels
        if len(levels) != len(self.ml.levels):
            return False
        for k in range(self.n_distributed):
            if not (self.rows[k].same_pattern(levels[k].A) and self.transfers[k].same_pattern(levels[k].P)):
                return False
        for k in range(self.n_distributed):
            self.rows[k].update(levels[k].A)
            self.transfers[k].update(levels[k].P)
        self.ml = ml
        return True

    def set_finest(self, J: sp.csr_matrix) -> None:
        self.rows[0].update(J)

    def set_finest_rows(self, J_rows: sp.csr_matrix) -> None:
        """This rank's rows of the finest level's new matrix (the same pattern, all columns)."""
        self.rows[0].update_rows(J_rows.data)

    # ---------------------------------------------------------------- V-cycle
    def vcycle(self, lvl: int, x: NDArray[np.float64], b: NDArray[np.float64]) -> None:
        """One V-cycle on distributed level ``lvl``, in place on x (own values then ghosts,
        zero on entry, ghosts included), b this rank's right-hand side."""
        rows = self.rows[lvl]
        A = rows.A
        rows.smoother.forward(A, x, b)           # ghosts 0: the block of this rank alone
        rows.halo.exchange(x)
        r = b - A @ x
        t = self.transfers[lvl]
        cb = t.restrict(r)
        if lvl + 1 < self.n_distributed:
            cx = self.rows[lvl + 1].ext()
            self.vcycle(lvl + 1, cx, cb)
            t.prolong_add(cx[:t.n_coarse_own], x[:rows.shape[0]])
        else:
            ml = self.ml
            if lvl + 1 == len(ml.levels) - 1:
                cx = ml.coarse_solver(ml.levels[-1].A, cb)
            else:
                cx = np.zeros_like(cb)
                vcycle(ml, lvl + 1, cx, cb)
            t.prolong_add(cx, x[:rows.shape[0]])
        rows.halo.exchange(x)
        rows.smoother.backward(A, x, b)

    def _precondition(self, r: NDArray[np.float64]) -> NDArray[np.float64]:
        z = self.rows[0].ext()
        self.vcycle(0, z, r)
        return z[:self.rows[0].shape[0]]

    # ---------------------------------------------------------------- CG, BiCGStab
    def _ops(self) -> KrylovOps:
        """The finest level's system on this rank's rows: products with the ghosts exchanged,
        dots and maxima reduced over the ranks (linalg.cg_loop and bicgstab_loop run on it)."""
        red = self.reducer
        rows = self.rows[0]
        own = rows.shape[0]
        ue = rows.ext()                            # u with ghost slots, for A u

        def matvec(u: NDArray[np.float64]) -> NDArray[np.float64]:
            ue[:own] = u
            rows.halo.exchange(ue)
            return rows.A @ ue

        def dot(a: NDArray[np.float64], c: NDArray[np.float64]) -> float:
            return red.sum_scalar(float(np.einsum("i,i->", a, c)))

        def amax(v: NDArray[np.float64]) -> float:
            return red.max_scalar(float(np.max(v, initial=0.0)))

        return KrylovOps(matvec, self._precondition, dot, amax)

    def pcg(self, b: NDArray[np.float64], rtol: float, maxiter: int, to_pa: NDArray[np.float64],
            error_tol_pa: float, first_tol_pa: float) -> CGResult:
        """CG on A x = b, A the finest level's matrix (``set_finest``), b and ``to_pa`` this
        rank's rows [lo, hi), as ``linalg.pcg``: the same loop, on the global norms and
        steps; x is whole on every rank (gathered)."""
        res = cg_loop(self._ops(), b, rtol, maxiter, to_pa, error_tol_pa, first_tol_pa)
        return res._replace(x=self._gather(res.x))

    def bicgstab(self, b: NDArray[np.float64], rtol: float, maxiter: int, to_pa: NDArray[np.float64],
                 error_tol_pa: float, first_tol_pa: float) -> CGResult:
        """``linalg.bicgstab`` on this rank's rows (the finest level's matrix not symmetric),
        the same loop on the global norms and steps; x whole on every rank."""
        res = bicgstab_loop(self._ops(), b, rtol, maxiter, to_pa, error_tol_pa, first_tol_pa)
        return res._replace(x=self._gather(res.x))

    def _gather(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        full = np.empty(int(self._counts.sum()))
        self.comm.Allgatherv(np.ascontiguousarray(x), [full, self._counts, self._displs, self._mpi.DOUBLE])
        return full
