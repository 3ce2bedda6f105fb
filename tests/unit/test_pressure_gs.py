"""The Gauss-Seidel sweeps of the pressure solver's V-cycle (coupling/pressure/_gs.c, used
through coupling.pressure.linalg.GaussSeidel): the row order they promise, to the last bit
against a plain Python loop; the symmetry of the V-cycle they make (what CG needs); that they
smooth and converge; and their errors on bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from coupling.pressure import _gs
from coupling.pressure.linalg import FINEST_CHAINS, GaussSeidel, build_hierarchy, vcycle


def laplacian_2d(nx: int, ny: int, seed: int = 3) -> sp.csr_matrix:
    """5-point diffusion matrix with random positive face coefficients and a positive
    storage diagonal (the structure of the solver's Jacobian): symmetric positive definite."""
    rng = np.random.default_rng(seed)
    n = nx * ny
    idx = np.arange(n).reshape(ny, nx)
    rows, cols, vals = [], [], []
    for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :])):
        t = rng.uniform(0.5, 2.0, a.size)
        rows += [a.ravel(), b.ravel()]
        cols += [b.ravel(), a.ravel()]
        vals += [-t, -t]
    off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    diag = -np.asarray(off.sum(axis=1)).ravel() + rng.uniform(0.01, 0.1, n)
    A = (off + sp.diags(diag)).tocsr()
    A.sort_indices()
    return A


def python_sweep(A: sp.csr_matrix, x: np.ndarray, b: np.ndarray, order) -> None:
    """Gauss-Seidel in the given row order, the operations of _gs.c in the same sequence."""
    for i in order:
        s = 0.0
        d = 0.0
        for jj in range(A.indptr[i], A.indptr[i + 1]):
            j = A.indices[jj]
            if j == i:
                d = A.data[jj]
            else:
                s += A.data[jj] * x[j]
        x[i] = (b[i] - s) * (1.0 / d)


def chain_order(n: int, k: int) -> list[int]:
    h = -(-n // k)
    return [c * h + t for t in range(h) for c in range(k) if c * h + t < n]


@pytest.mark.parametrize("chains", [1, 2, 3, 4, 7])
def test_sweeps_visit_the_promised_order_to_the_last_bit(chains):
    A = laplacian_2d(9, 7)
    rng = np.random.default_rng(chains)
    b = rng.normal(size=A.shape[0])
    x0 = rng.normal(size=A.shape[0])
    gs = GaussSeidel(chains)
    order = chain_order(A.shape[0], chains)
    for forward, seq in ((True, order), (False, order[::-1])):
        x = x0.copy()
        ref = x0.copy()
        (gs.forward if forward else gs.backward)(A, x, b)
        python_sweep(A, ref, b, seq)
        assert np.array_equal(x, ref), (chains, forward, np.max(np.abs(x - ref)))


def test_v_cycle_is_a_symmetric_preconditioner():
    """CG needs M^-1 symmetric: u . M^-1 v = v . M^-1 u. A backward sweep that did not visit
    the rows in exactly the reverse order of the forward one breaks this at ~1e-3."""
    A = laplacian_2d(60, 50)
    ml = build_hierarchy(A)
    assert len(ml.levels) >= 3
    assert ml.levels[0].smoother.chains == FINEST_CHAINS
    rng = np.random.default_rng(5)
    u, v = rng.normal(size=A.shape[0]), rng.normal(size=A.shape[0])

    def apply(r):
        z = np.zeros_like(r)
        vcycle(ml, 0, z, r)
        return z

    a, b = float(u @ apply(v)), float(v @ apply(u))
    assert abs(a - b) <= 1e-12 * max(abs(a), abs(b))
    # and positive definite on these vectors
    assert float(u @ apply(u)) > 0 and float(v @ apply(v)) > 0


@pytest.mark.parametrize("chains", [1, 4])
def test_sweeps_converge_to_the_solution(chains):
    A = laplacian_2d(30, 20, seed=8)
    rng = np.random.default_rng(9)
    x_true = rng.normal(size=A.shape[0])
    b = A @ x_true
    x = np.zeros_like(b)
    gs = GaussSeidel(chains)
    err0 = np.max(np.abs(x - x_true))
    for _ in range(200):
        gs.forward(A, x, b)
        gs.backward(A, x, b)
    # storage diagonal 0.01-0.1 against faces 0.5-2: GS alone contracts slowly but surely
    assert np.max(np.abs(x - x_true)) < 1e-3 * err0


def test_a_new_matrix_with_the_same_pattern_takes_its_own_diagonal():
    """The solver puts a new matrix on the finest level at each Newton iteration: the cached
    inverse diagonal must follow it."""
    A = laplacian_2d(10, 10)
    B = A.copy()
    B.data = B.data * 2.0                 # same pattern, every entry doubled: x -> x / 2
    b = np.ones(A.shape[0])
    gs = GaussSeidel(2)
    xa = np.zeros_like(b)
    gs.forward(A, xa, b)
    xb = np.zeros_like(b)
    gs.forward(B, xb, b)
    np.testing.assert_allclose(xb, xa / 2.0, rtol=1e-14)


def test_bad_input_is_refused_with_a_named_error():
    A = laplacian_2d(5, 4)
    n = A.shape[0]
    dp = np.arange(n, dtype=np.int32)
    inv = np.ones(n)
    x, b = np.zeros(n), np.ones(n)
    with pytest.raises(TypeError, match="indices must be a 1-D contiguous array of int32"):
        _gs.sweep(A.indptr, A.indices.astype(np.int64), A.data, dp, inv, x, b, 1, 1)
    with pytest.raises(TypeError, match="x must be a 1-D contiguous array of float64"):
        _gs.sweep(A.indptr, A.indices, A.data, dp, inv, x.astype(np.float32), b, 1, 1)
    with pytest.raises(ValueError, match="inconsistent sizes"):
        _gs.sweep(A.indptr, A.indices, A.data, dp, inv, np.zeros(n - 1), b, 1, 1)
    with pytest.raises(ValueError, match="x has 21 entries for a matrix of 20 columns"):
        GaussSeidel().forward(A, np.zeros(n + 1), b)
    with pytest.raises(ValueError, match="inconsistent sizes"):
        _gs.sweep(A.indptr, A.indices, A.data, dp, inv, x, b, 1, 0)
    with pytest.raises(ValueError, match="chains must be an integer >= 1"):
        GaussSeidel(0)
    no_diag = sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 2.0]]))
    with pytest.raises(ValueError, match="one stored diagonal entry in every row"):
        GaussSeidel().forward(no_diag, np.zeros(2), np.ones(2))


def test_a_missing_or_stale_extension_is_one_named_error(monkeypatch):
    """Without the built extension (or with one older than _gs.c, in a checkout) the solver
    says so in one line that names the command to run, instead of a traceback."""
    import os

    from coupling.pressure import linalg
    from coupling.resources import ResourceMissing

    monkeypatch.setattr(linalg, "_gs", None)
    with pytest.raises(ResourceMissing, match=r"not built: run 'pip install -e \.'"):
        GaussSeidel()
    monkeypatch.undo()
    lib = Path(_gs.__file__)
    src = lib.with_name("_gs.c")
    if not src.is_file():
        pytest.skip("an installed package: no source beside the extension")
    st = src.stat()
    try:
        os.utime(src, (st.st_atime, lib.stat().st_mtime + 10.0))
        with pytest.raises(ResourceMissing, match=r"older than _gs\.c"):
            GaussSeidel()
    finally:
        os.utime(src, (st.st_atime, st.st_mtime))


@pytest.mark.parametrize("chains", [1, 4])
def test_sweeps_of_a_ranks_rows_read_the_ghosts_and_leave_them(chains):
    """A rank's rows of a distributed level (coupling/pressure/distributed.py): its own
    columns first, its neighbours' (ghost) columns after; the sweep is Gauss-Seidel on the
    own rows with the ghost values held, to the bit."""
    from coupling.pressure.distributed import _renumber
    A = laplacian_2d(9, 8)
    lo, hi = 20, 47
    a, b = int(A.indptr[lo]), int(A.indptr[hi])
    local, ghosts = _renumber(A.indices[a:b], lo, hi)
    own = hi - lo
    rows = sp.csr_matrix((A.data[a:b], local, A.indptr[lo:hi + 1] - a), shape=(own, own + ghosts.size))
    rng = np.random.default_rng(11)
    xg = rng.normal(size=A.shape[0])
    rhs = rng.normal(size=A.shape[0])
    x = np.concatenate([xg[lo:hi], xg[ghosts]])
    gs = GaussSeidel(chains)
    for forward in (True, False):
        ref = xg.copy()
        order = [lo + i for i in chain_order(own, chains)]
        python_sweep(A, ref, rhs, order if forward else order[::-1])
        (gs.forward if forward else gs.backward)(rows, x, rhs[lo:hi])
        assert np.array_equal(x[:own], ref[lo:hi])
        assert np.array_equal(x[own:], xg[ghosts])       # the ghosts are read, not written
        xg = ref
