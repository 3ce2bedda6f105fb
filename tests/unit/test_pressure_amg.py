"""The smoothed-aggregation set-up of coupling/pressure/linalg.build_hierarchy: pyamg's
operators on the finest level, Galerkin coarse levels, and aggregates kept from one set-up to
the next only while the sparsity pattern is the one they were made for."""

import numpy as np
import pyamg
import pytest
import scipy.sparse as sp

from coupling.pressure.linalg import Aggregation, build_hierarchy


def _matrix(seed, n=48, holes=False):
    """A 2D diffusion matrix with random transmissibilities and a positive diagonal excess."""
    rng = np.random.default_rng(seed)
    idx = np.arange(n * n).reshape(n, n)
    rows, cols, vals = [], [], []
    for a, b in ((idx[:, :-1], idx[:, 1:]), (idx[:-1, :], idx[1:, :])):
        t = rng.uniform(0.1, 10.0, a.size)
        if holes:
            t[::7] = 0.0                      # another sparsity pattern
        keep = t > 0
        rows += [a.ravel()[keep], b.ravel()[keep]]
        cols += [b.ravel()[keep], a.ravel()[keep]]
        vals += [-t[keep], -t[keep]]
    off = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n * n,) * 2)
    A = (off + sp.diags(-np.asarray(off.sum(axis=1)).ravel() + rng.uniform(0.01, 0.1, n * n))).tocsr()
    A.sort_indices()
    return A


def test_finest_level_is_pyamgs_and_coarse_levels_are_galerkin():
    A = _matrix(1)
    ml = build_hierarchy(A)
    ref = pyamg.smoothed_aggregation_solver(A, symmetry="symmetric", max_coarse=100, improve_candidates=None,
                                            smooth=("jacobi", {"omega": 4.0 / 3.0, "weighting": "local"}))
    P, Pr = ml.levels[0].P, ref.levels[0].P.tocsr()
    assert P.shape == Pr.shape and abs(P - Pr).max() <= 1e-14 * abs(Pr).max()
    for k, level in enumerate(ml.levels[:-1]):
        coarse = ml.levels[k + 1].A
        assert abs(coarse - level.R @ level.A @ level.P).max() <= 1e-13 * abs(coarse).max()
        assert abs(level.R - level.P.T).max() == 0.0
        # the constant is interpolated exactly by the tentative prolongator's fit
        assert coarse.shape[0] < level.A.shape[0]
    assert ml.levels[-1].A.shape[0] <= 100 < ml.levels[-2].A.shape[0]


def test_kept_aggregates_give_the_fresh_hierarchy_and_follow_the_pattern():
    agg = Aggregation()
    build_hierarchy(_matrix(1), agg)
    n_levels = len(agg.levels)
    assert agg.reused == 0 and n_levels >= 2
    B = _matrix(2)                            # other values, the same pattern
    kept, fresh = build_hierarchy(B, agg), build_hierarchy(B)
    assert agg.reused == n_levels
    for a, b in zip(kept.levels, fresh.levels):
        assert np.array_equal(a.A.toarray(), b.A.toarray())
    C = _matrix(3, holes=True)                # another pattern: aggregated afresh
    ml = build_hierarchy(C, agg)
    assert agg.reused == n_levels and np.array_equal(agg.levels[0][1], C.indices)
    assert len(agg.levels) == len(ml.levels) - 1
    build_hierarchy(C, agg)                   # and kept for it from then on
    assert agg.reused == n_levels + len(agg.levels)


@pytest.mark.parametrize("seed", [1, 2])
def test_vcycle_of_the_hierarchy_converges(seed):
    from coupling.pressure.linalg import pcg
    A = _matrix(seed)
    b = np.random.default_rng(seed).normal(size=A.shape[0])
    res = pcg(A, b, build_hierarchy(A), 1e-10, 60, np.ones_like(b), 0.0, -1.0)
    assert res.converged and res.iterations <= 20, res.iterations
