"""The pressure solver's linear algebra: a smoothed-aggregation AMG hierarchy (pyamg) and
CG preconditioned by one symmetric V-cycle of it (BiCGStab for the Jacobian of a moving
solid, which is not symmetric), with the Pa-based stopping rules the Newton iteration of
coupling/pressure/solver.py needs. The same, shared by MPI ranks: distributed.py.

Why our own CG and V-cycle rather than ``pyamg.krylov.cg`` with ``ml.aspreconditioner()``,
measured side by side (bench/bench_linalg.py: the Newton systems of the full-scale grid,
159 036 unknowns, the same hierarchy, both to the same relative residual): the same
iteration counts (6, 8, 16) and solutions (within 1e-11 Pa), but pyamg's CG takes 3.1x the
time (1.53 s against 0.49 s for the three systems, with the BLAS threads pinned by
coupling/__init__.py, the machine busy with two DEM runs). Besides, the Newton iteration stops
CG as soon as a step changes the pressure by less than a fraction of tol_pa (in Pa, through
the 1/(2P) of the Q = P^2 unknowns), which a residual-only CG cannot express.

The V-cycle smooths with ``GaussSeidel`` (the C extension coupling/pressure/_gs.c) instead of
pyamg's gauss_seidel: the same forward-then-backward symmetric pair, the finest level's rows
visited in 4 interleaved blocks, the diagonal's inverse computed once per matrix. One sweep
on the full-scale grid costs 1.4 matrix-vector products instead of 2.6 (0.76 against 1.45 ms;
a V-cycle 5.0 against 6.3 ms; bench/bench_solver_tolerance.py has the whole-step figures).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
import pyamg
from numpy.typing import NDArray

if TYPE_CHECKING:
    import scipy.sparse as sp

from coupling.resources import require_extension

try:
    from coupling.pressure import _gs
except ImportError:               # a checkout whose extension was never built: said on first use
    _gs = None  # type: ignore[assignment]

__all__ = ["Aggregation", "CGResult", "GaussSeidel", "KrylovOps", "bicgstab", "bicgstab_loop", "build_hierarchy", "cg_loop",
           "norm", "pcg", "serial_ops", "vcycle"]

# Rows of the finest level visited in this many interleaved blocks (see _gs.c): the finest
# level is the grid in row-major order, where 2-4 blocks overlap their dependency chains
# (measured on the full-scale grid with the machine loaded: 1 block 2.1 ms, 2 blocks 1.26,
# 4 blocks 1.17 per sweep, a matrix-vector product 1.24 ms; quiet: 4 blocks 0.76 ms, pyamg's
# sweep 1.45, a product 0.55); on the coarse levels (aggregate order) blocks made it slower.
FINEST_CHAINS = 4


class CGResult(NamedTuple):
    x: NDArray[np.float64]
    iterations: int
    converged: bool
    relative_residual: float
    tiny: bool
    error_pa: float


def _dot(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.einsum("i,i->", a, b))


def norm(a: NDArray[np.float64]) -> float:
    """Euclidean norm without BLAS (an einsum loop: no BLAS threads)."""
    return math.sqrt(_dot(a, a))


def _check_extension() -> None:
    """ResourceMissing (one line, naming the command that builds it) when the C extension is
    not built, or, in a checkout, older than its source."""
    require_extension(_gs, "coupling.pressure._gs", "the pressure solver's C extension")


class GaussSeidel:
    """Gauss-Seidel sweeps on the CSR matrices of one level (the smoother of ``vcycle``).

    ``forward(A, x, b)`` and ``backward(A, x, b)`` update x in place. The rows are visited in
    ``chains`` interleaved blocks (coupling/pressure/_gs.c), backward in exactly the reverse
    order of forward, so that the pair is a symmetric smoother. The diagonal's positions and
    inverse are kept for the last matrix seen and recomputed when another one comes (the
    positions only when its sparsity pattern differs): the solver puts a new matrix with the
    same pattern on the finest level at every Newton iteration.
    """

    def __init__(self, chains: int = 1) -> None:
        if not (isinstance(chains, int) and chains >= 1):
            raise ValueError(f"GaussSeidel: chains must be an integer >= 1, got {chains!r}")
        _check_extension()
        self.chains = chains
        self._A: sp.csr_matrix | None = None
        self._indptr: NDArray[np.int32] | None = None
        self._indices: NDArray[np.int32] | None = None
        self._diagpos: NDArray[np.int32] | None = None
        self._inv: NDArray[np.float64] | None = None
        self._data: NDArray[np.float64] | None = None

    def _prepare(self, A: sp.csr_matrix) -> None:
        if A is self._A:
            return
        same = (self._indptr is not None and self._indices is not None
                and (A.indptr is self._indptr or np.array_equal(A.indptr, self._indptr))
                and (A.indices is self._indices or np.array_equal(A.indices, self._indices)))
        if not same:                  # the sweep needs only the diagonal's position, any order
            indptr = np.ascontiguousarray(A.indptr, dtype=np.int32)
            indices = np.ascontiguousarray(A.indices, dtype=np.int32)
            n = A.shape[0]
            rows = np.repeat(np.arange(n, dtype=np.int32), np.diff(indptr))
            pos = np.flatnonzero(indices == rows)
            if pos.size != n or (n and (int(indices.min()) < 0 or int(indices.max()) >= A.shape[1])):
                raise ValueError("GaussSeidel: the matrix needs one stored diagonal entry in every row")
            self._indptr, self._indices, self._diagpos = indptr, indices, pos.astype(np.int32)
        data = np.ascontiguousarray(A.data, dtype=np.float64)
        diag = data[self._diagpos]
        if not np.all(diag != 0.0):
            raise ValueError("GaussSeidel: zero on the diagonal")
        self._inv = 1.0 / diag
        self._data = data
        self._A = A

    def forward(self, A: sp.csr_matrix, x: NDArray[np.float64], b: NDArray[np.float64]) -> None:
        self._sweep(A, x, b, 1)

    def backward(self, A: sp.csr_matrix, x: NDArray[np.float64], b: NDArray[np.float64]) -> None:
        self._sweep(A, x, b, 0)

    def _sweep(self, A: sp.csr_matrix, x: NDArray[np.float64], b: NDArray[np.float64], forward: int) -> None:
        # A may have more columns than rows (a rank's rows of a distributed level, its ghost
        # values after its own: coupling/pressure/distributed.py); x holds every column, and
        # the C sweep trusts that (it reads x at the column indices, checked in _prepare)
        if x.shape[0] != A.shape[1]:
            raise ValueError(f"GaussSeidel: x has {x.shape[0]} entries for a matrix of {A.shape[1]} columns")
        self._prepare(A)
        _gs.sweep(self._indptr, self._indices, self._data, self._diagpos, self._inv, x, b, forward, self.chains)


class Aggregation:
    """The aggregates of every level of a smoothed-aggregation hierarchy, kept from one set-up
    to the next (``build_hierarchy(A, aggregation)``).

    Why they can be kept: the set-up's strength of connection is pyamg's symmetric one at
    theta = 0, under which every stored entry is a strong connection; the standard
    aggregation of each level therefore depends on the sparsity pattern of the level's
    matrix alone. The finest pattern is the grid's, the same at every set-up of a solver, and
    each coarse pattern follows from the one above and its aggregates, so all the aggregates
    repeat (checked at full scale on three Jacobians 1.4-1.6 % apart: identical on all four
    levels). A level whose pattern is not the one kept (a product entry that cancelled to
    zero, another grid) is aggregated afresh. Keeping them skips the strength and
    aggregation passes of every set-up after the first."""

    def __init__(self) -> None:
        # per level: (indptr, indices) of the matrix aggregated, and its aggregation
        self.levels: list[tuple[NDArray[np.int32], NDArray[np.int32], Any]] = []
        self.reused = 0                 # levels whose aggregates were taken as kept

    def of(self, k: int, A: sp.csr_matrix) -> Any:
        """The aggregation operator (CSR, fine x coarse, one entry per aggregated row) of
        level ``k`` whose matrix is A."""
        if k < len(self.levels):
            ip, ix, agg = self.levels[k]
            if (A.indptr is ip or np.array_equal(A.indptr, ip)) and (A.indices is ix or np.array_equal(A.indices, ix)):
                self.reused += 1
                return agg
            del self.levels[k:]
        agg = _aggregate(A)
        self.levels.append((A.indptr, A.indices, agg))
        return agg


def _aggregate(A: sp.csr_matrix) -> Any:
    """pyamg's standard aggregation of A under its symmetric strength at theta = 0."""
    C = pyamg.strength.symmetric_strength_of_connection(A, 0.0)
    return pyamg.aggregation.standard_aggregation(C)[0].tocsr()


#: Jacobi weight of the prolongation smoother (pyamg's default, 4/3) and the size below
#: which a level is the coarsest (solved by pinv).
_SA_OMEGA = 4.0 / 3.0
_SA_MAX_COARSE = 100
_SA_MAX_LEVELS = 10


def build_hierarchy(A: sp.csr_matrix, aggregation: Aggregation | None = None) -> pyamg.MultilevelSolver:
    """Smoothed-aggregation hierarchy for the SPD matrix A.

    The set-up of pyamg's ``smoothed_aggregation_solver`` with the constant near-null space,
    symmetric strength at theta = 0, standard aggregation, one Jacobi pass on the tentative
    prolongator weighted row by row by the Gershgorin bound (pyamg's ``weighting='local'``:
    no Arnoldi estimate of the spectral radius, no dense BLAS), R = P^T and the Galerkin
    coarse operators R A P, down to a coarse level of at most 100 unknowns (its dense solve is
    trivial), written here on CSR matrices: pyamg forms the same operators as 1x1-block BSR
    matrices, whose conversions and canonicalisation cost (at full scale: 67 ms a set-up
    through pyamg with its BSR duplicates summed by scipy's CSR routine, the ninth session's
    way; 55 ms here, 47 ms with the aggregates kept). The finest level's P and the first
    coarse operator are pyamg's to the bit; the coarse levels are aggregated in sorted index
    order (pyamg aggregates its BSR products in their storage order), a different but
    equally good aggregation (166 and 10 coarse unknowns instead of 164 and 9; the same
    V-cycles per interval in the full-scale replay). ``aggregation`` keeps the aggregates from
    one call to the next (``Aggregation``); None aggregates afresh.

    ``vcycle`` sweeps with ``GaussSeidel`` (one object per level: ``level.smoother``): a
    forward Gauss-Seidel sweep before and a backward one after keep the V-cycle symmetric (a
    valid CG preconditioner) at half the cost of symmetric sweeps. The pyamg smoothers set
    here serve only ``ml.aspreconditioner``, which bench/bench_linalg.py compares against.
    """
    import scipy.sparse as sparse

    agg_of = aggregation if aggregation is not None else Aggregation()
    A = sparse.csr_matrix(A)
    B = np.ones(A.shape[0])
    levels: list[Any] = []
    while len(levels) < _SA_MAX_LEVELS - 1 and A.shape[0] > _SA_MAX_COARSE:
        agg = agg_of.of(len(levels), A)
        n, nc = agg.shape
        # tentative prolongator fitting B (pyamg's fit_candidates with one candidate):
        # T[i, a] = B_i / |B on aggregate a|, the coarse candidate |B on a|
        row = np.repeat(np.arange(n), np.diff(agg.indptr))
        Bc = np.sqrt(np.bincount(agg.indices, weights=B[row] ** 2, minlength=nc))
        T = sparse.csr_matrix((B[row] / Bc[agg.indices], agg.indices.copy(), agg.indptr.copy()), shape=(n, nc))
        # P = (I - omega D^-1 A) T, D the rows' absolute sums
        D = sparse.csr_matrix((np.abs(A.data), A.indices, A.indptr), shape=A.shape) @ np.ones(n)
        D_inv = np.zeros_like(D)
        D_inv[D != 0] = 1.0 / np.abs(D[D != 0])
        S = sparse.csr_matrix(((A.data * np.repeat(D_inv, np.diff(A.indptr))) * _SA_OMEGA, A.indices, A.indptr),
                              shape=A.shape)
        P = (T - S @ T).tocsr()
        P.sort_indices()
        R = P.T.tocsr()
        level = pyamg.MultilevelSolver.Level()
        level.A, level.P, level.R = A, P, R
        levels.append(level)
        A = (R @ A @ P).tocsr()             # the Galerkin operator
        A.sort_indices()
        B = Bc
    level = pyamg.MultilevelSolver.Level()
    level.A = A
    levels.append(level)
    ml = pyamg.MultilevelSolver(levels, coarse_solver="pinv")
    from pyamg.relaxation.smoothing import change_smoothers
    change_smoothers(ml, ("gauss_seidel", {"sweep": "forward"}), ("gauss_seidel", {"sweep": "backward"}))
    for k, level in enumerate(ml.levels[:-1]):
        level.smoother = GaussSeidel(FINEST_CHAINS if k == 0 else 1)
    return ml


def vcycle(ml: pyamg.MultilevelSolver, lvl: int, x: NDArray[np.float64], b: NDArray[np.float64]) -> None:
    """One V-cycle on level ``lvl`` of the pyamg hierarchy ``ml``, in place on x."""
    level = ml.levels[lvl]
    A = level.A
    level.smoother.forward(A, x, b)
    r = b - A @ x
    cb = level.R @ r
    if lvl == len(ml.levels) - 2:
        cx = ml.coarse_solver(ml.levels[-1].A, cb)
    else:
        cx = np.zeros_like(cb)
        vcycle(ml, lvl + 1, cx, cb)
    x += level.P @ cx
    level.smoother.backward(A, x, b)


class KrylovOps(NamedTuple):
    """What CG and BiCGStab need of the system, so that one loop serves the serial solve
    (``serial_ops``) and the one shared by MPI ranks (distributed.py), whose vectors are a
    rank's rows and whose dots and maxima are reduced over the ranks.

    ``matvec(u)``: A u; ``precondition(r)``: one V-cycle from zero on r; ``dot(a, c)``: the
    dot product of all unknowns; ``amax(v)``: the largest entry of all unknowns of v >= 0."""
    matvec: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    precondition: Callable[[NDArray[np.float64]], NDArray[np.float64]]
    dot: Callable[[NDArray[np.float64], NDArray[np.float64]], float]
    amax: Callable[[NDArray[np.float64]], float]


def serial_ops(A: sp.csr_matrix, ml: pyamg.MultilevelSolver) -> KrylovOps:
    def precondition(r: NDArray[np.float64]) -> NDArray[np.float64]:
        z = np.zeros_like(r)
        vcycle(ml, 0, z, r)
        return z
    return KrylovOps(lambda u: A @ u, precondition, _dot, lambda v: float(np.max(v)))


def bicgstab(A: sp.csr_matrix, b: NDArray[np.float64], ml: pyamg.MultilevelSolver, rtol: float, maxiter: int,
             to_pa: NDArray[np.float64], error_tol_pa: float, first_tol_pa: float) -> CGResult:
    """BiCGStab on A x = b (A not symmetric: the Newton Jacobian with the advection's inflow
    coupling), right-preconditioned by one V-cycle of ``ml`` (built from the symmetric part:
    any fixed preconditioner will do); x0 = 0. The stopping rules and the error estimate of
    ``pcg``, on the steps of whole BiCGStab iterations, except that the contraction q is the
    largest of the last two step ratios and the residual's ratio (BiCGStab's steps are
    irregular). ``iterations`` counts V-cycles (two
    per iteration), so that it compares with CG's."""
    return bicgstab_loop(serial_ops(A, ml), b, rtol, maxiter, to_pa, error_tol_pa, first_tol_pa)


def bicgstab_loop(ops: KrylovOps, b: NDArray[np.float64], rtol: float, maxiter: int, to_pa: NDArray[np.float64],
                  error_tol_pa: float, first_tol_pa: float) -> CGResult:
    """``bicgstab`` on the system of ``ops`` (x has b's rows)."""
    dot = ops.dot
    x = np.zeros_like(b)
    bnorm = math.sqrt(dot(b, b))
    if bnorm == 0.0:
        return CGResult(x, 0, True, 0.0, True, 0.0)
    r = b.copy()
    rh = b.copy()                 # the shadow residual
    p = np.zeros_like(b)
    v = np.zeros_like(b)
    rho = alpha = omega = 1.0
    rel = 1.0
    prev = math.inf
    prev_ratio = 0.0
    prev_rel = 1.0
    for k in range(1, maxiter // 2 + 1):
        rho_new = dot(rh, r)
        if rho_new == 0.0 or omega == 0.0:
            return CGResult(x, 2 * k, False, rel, False, math.inf)
        beta = (rho_new / rho) * (alpha / omega)
        p -= omega * v
        p *= beta
        p += r
        ph = ops.precondition(p)
        v = ops.matvec(ph)
        rv = dot(rh, v)
        if rv == 0.0:
            return CGResult(x, 2 * k, False, rel, False, math.inf)
        alpha = rho_new / rv
        s_ = r - alpha * v
        sh = ops.precondition(s_)
        t = ops.matvec(sh)
        tt = dot(t, t)
        omega = dot(t, s_) / tt if tt > 0.0 else 0.0
        dx = alpha * ph
        dx += omega * sh
        x += dx
        r = s_ - omega * t
        rho = rho_new
        rel = math.sqrt(dot(r, r)) / bnorm
        inc = ops.amax(np.abs(dx * to_pa))
        # BiCGStab's steps are irregular (a near-breakdown step, then a tiny one): the
        # contraction is the largest of the last two step ratios and the residual's ratio.
        # The last step's ratio alone (CG's rule) read 100x low at full scale on 2 ranks:
        # 0.0013 Pa estimated, 0.12 Pa off a 1000x tighter solve (tol 0.1 Pa); this rule
        # kept all 101 intervals of the replay within 0.033 Pa, at the same V-cycles.
        ratio = inc / prev if k > 1 else 0.5
        q = min(max(ratio, prev_ratio, rel / prev_rel), 0.9)
        err = inc * q / (1.0 - q)
        if k == 1 and inc <= first_tol_pa:
            return CGResult(x, 2 * k, True, rel, True, err)
        if rel <= rtol or err <= error_tol_pa:
            return CGResult(x, 2 * k, True, rel, False, err)
        prev = inc
        prev_ratio = ratio if k > 1 else 0.0
        prev_rel = rel
    return CGResult(x, maxiter, False, rel, False, math.inf)


def pcg(A: sp.csr_matrix, b: NDArray[np.float64], ml: pyamg.MultilevelSolver, rtol: float, maxiter: int,
        to_pa: NDArray[np.float64], error_tol_pa: float, first_tol_pa: float) -> CGResult:
    """CG on A x = b preconditioned by one symmetric V-cycle of ``ml``; x0 = 0.

    Stops when ||b - A x|| <= rtol ||b||, or when the error estimate below (in Pa, through
    ``to_pa``) is at most ``error_tol_pa``. If already the FIRST iterate is below
    ``first_tol_pa`` everywhere, returns at once with ``tiny=True``. (Until issue 11's ninth
    session CG ran until a step was below tol/10 while Newton needed the error below tol/4:
    1.6 iterations more per interval at full scale, for pressures 0.02 instead of 0.06 Pa
    from a 0.001 Pa solve at tol 0.1 Pa.)

    Returns a CGResult (x, iterations, converged, final relative residual, tiny, error
    estimate [Pa]):
    the estimate is the last step size times q/(1-q), q the observed contraction of the step
    sizes (0.5 when only one step was taken), capped at 0.9.
    """
    return cg_loop(serial_ops(A, ml), b, rtol, maxiter, to_pa, error_tol_pa, first_tol_pa)


def cg_loop(ops: KrylovOps, b: NDArray[np.float64], rtol: float, maxiter: int, to_pa: NDArray[np.float64],
            error_tol_pa: float, first_tol_pa: float) -> CGResult:
    """``pcg`` on the system of ``ops`` (x has b's rows)."""
    dot = ops.dot
    x = np.zeros_like(b)
    bnorm = math.sqrt(dot(b, b))
    if bnorm == 0.0:
        return CGResult(x, 0, True, 0.0, True, 0.0)
    r = b.copy()
    z = ops.precondition(r)
    p = z.copy()
    w = np.empty_like(b)          # scratch: the products below without a temporary each
    rz = dot(r, z)
    rel = 1.0
    prev = math.inf
    for k in range(1, maxiter + 1):
        Ap = ops.matvec(p)
        pAp = dot(p, Ap)
        if not (pAp > 0.0):
            return CGResult(x, k, False, rel, False, math.inf)
        alpha = rz / pAp
        x += np.multiply(p, alpha, out=w)
        r -= np.multiply(Ap, alpha, out=w)
        rel = math.sqrt(dot(r, r)) / bnorm
        # |p| to_pa = |p to_pa| exactly (to_pa > 0): the same numbers in one scratch array
        inc = abs(alpha) * ops.amax(np.abs(np.multiply(p, to_pa, out=w), out=w))
        q = min(inc / prev, 0.9) if k > 1 else 0.5
        err = inc * q / (1.0 - q)
        if k == 1 and inc <= first_tol_pa:
            return CGResult(x, k, True, rel, True, err)
        if rel <= rtol or err <= error_tol_pa:
            return CGResult(x, k, True, rel, False, err)
        prev = inc
        z = ops.precondition(r)
        rz_new = dot(r, z)
        p *= rz_new / rz
        p += z
        rz = rz_new
    return CGResult(x, maxiter, False, rel, False, math.inf)
