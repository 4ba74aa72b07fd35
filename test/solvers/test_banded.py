"""Banded LAPACK solves of block-tridiagonal systems, against dense numpy."""

import numpy as np
import pytest

from manip_planner.solvers import banded


def _system(rng, n, D):
    A = rng.normal(size=(3 * n * D, n * D))
    for r in range(A.shape[0]):  # each row touches two neighbouring blocks
        k = r % max(n - 1, 1)
        A[r, : k * D] = 0.0
        A[r, (k + 2) * D :] = 0.0
    H = A.T @ A + np.eye(n * D)
    Dg = np.stack([H[k * D : (k + 1) * D, k * D : (k + 1) * D] for k in range(n)])
    U = np.stack([H[k * D : (k + 1) * D, (k + 1) * D : (k + 2) * D] for k in range(n - 1)]) if n > 1 else None
    return H, Dg, U if U is not None else np.zeros((0, D, D))


@pytest.mark.parametrize("n, D", [(1, 3), (2, 3), (7, 4), (11, 12), (30, 2)])
def test_block_tridiagonal_solve_matches_dense(rng, n, D):
    H, Dg, U = _system(rng, n, D)
    rhs = rng.normal(size=(n, D))
    d = banded.solve_block_tridiagonal(Dg, U, rhs)
    np.testing.assert_allclose(d.ravel(), np.linalg.solve(H, rhs.ravel()), rtol=1e-9, atol=1e-10)


@pytest.mark.parametrize("n, D", [(2, 3), (5, 2), (6, 12)])
def test_pair_blocks_add_the_interval_matrices(rng, n, D):
    H, Dg, U = _system(rng, n, D)
    G = rng.normal(size=(n - 1, 2 * D, 2 * D))
    G = G @ G.transpose(0, 2, 1)
    H2 = H.copy()
    for t in range(n - 1):
        H2[t * D : (t + 2) * D, t * D : (t + 2) * D] += G[t]
    ab = banded.band_storage(Dg, U)
    banded.add_pair_blocks(ab, G)
    rhs = rng.normal(size=(n, D))
    np.testing.assert_allclose(banded.solve_band(ab, rhs).ravel(), np.linalg.solve(H2, rhs.ravel()), rtol=1e-9)


def test_band_storage_layout_is_lapacks_upper_band(rng):
    n, D = 3, 2
    H, Dg, U = _system(rng, n, D)
    ab = banded.band_storage(Dg, U)
    kd = 2 * D - 1
    for i in range(n * D):
        for j in range(i, min(n * D, i + kd + 1)):
            expected = H[i, j] if j // D - i // D <= 1 else 0.0
            assert ab[kd + i - j, j] == pytest.approx(expected)


def test_indefinite_system_raises_linalg_error():
    Dg = np.stack([np.eye(2), -np.eye(2)])
    U = np.zeros((1, 2, 2))
    with pytest.raises(np.linalg.LinAlgError):
        banded.solve_block_tridiagonal(Dg, U, np.ones((2, 2)))


def test_thread_limit_is_restored_after_a_solve(rng):
    limit = banded._NUMPY_THREADS_LOCAL if banded._DPBSV is not None else banded._scipy_dpbsv()[1]
    if limit is None:
        pytest.skip("the LAPACK in use is not a bundled OpenBLAS")
    before = limit(0)  # 0 = back to the library default; returns the current count
    limit(before)
    H, Dg, U = _system(rng, 4, 3)
    banded.solve_block_tridiagonal(Dg, U, rng.normal(size=(4, 3)))
    after = limit(before)
    assert after == before


@pytest.mark.parametrize("n, D", [(1, 2), (4, 3), (11, 12)])
def test_direct_lapack_call_equals_scipys_dpbsv(rng, n, D, monkeypatch):
    if banded._DPBSV is None:
        pytest.skip("numpy's bundled OpenBLAS not found: scipy's dpbsv is the only path")
    H, Dg, U = _system(rng, n, D)
    rhs = rng.normal(size=(n, D))
    direct = banded.solve_block_tridiagonal(Dg, U, rhs)
    monkeypatch.setattr(banded, "_DPBSV", None)
    via_scipy = banded.solve_block_tridiagonal(Dg, U, rhs)
    np.testing.assert_allclose(direct, via_scipy, rtol=1e-12, atol=1e-14)
    with pytest.raises(np.linalg.LinAlgError):  # the fallback reports LAPACK's info too
        banded.solve_block_tridiagonal(np.stack([np.eye(2), -np.eye(2)]), np.zeros((1, 2, 2)), np.ones((2, 2)))


def test_pair_blocks_of_some_intervals(rng):
    n, D = 7, 3
    H, Dg, U = _system(rng, n, D)
    ts = np.array([0, 1, 2, 5])  # neighbours 0-1-2 share diagonal blocks
    G = rng.normal(size=(ts.size, 2 * D, 2 * D))
    G = G @ G.transpose(0, 2, 1)
    H2 = H.copy()
    for k, t in enumerate(ts):
        H2[t * D : (t + 2) * D, t * D : (t + 2) * D] += G[k]
    ab = banded.band_storage(Dg, U)
    banded.add_pair_blocks(ab, G, ts)
    rhs = rng.normal(size=(n, D))
    np.testing.assert_allclose(banded.solve_band(ab, rhs).ravel(), np.linalg.solve(H2, rhs.ravel()), rtol=1e-9)


def test_concurrent_solves_give_the_serial_results(rng):
    import threading

    systems = [_system(rng, 6, 4) for _ in range(4)]
    rhss = [rng.normal(size=(6, 4)) for _ in systems]
    serial = [banded.solve_block_tridiagonal(Dg, U, r) for (_, Dg, U), r in zip(systems, rhss)]
    results = {}

    def work(i):
        (_, Dg, U), r = systems[i % 4], rhss[i % 4]
        results[i] = [banded.solve_block_tridiagonal(Dg, U, r) for _ in range(50)]

    threads = [threading.Thread(target=work, args=(i,)) for i in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for i, out in results.items():
        for d in out:
            np.testing.assert_array_equal(d, serial[i % 4])
