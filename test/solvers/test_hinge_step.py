"""The damped steps of one linearization (solvers/hinge_step.py) against a dense reference."""

import numpy as np
import pytest

from manip_planner.solvers.chain_lm import HingeRows, LinearHinge
from manip_planner.solvers.hinge_step import DampedSteps, _quad


def _problem(rng, N, D, m=5, scale=3.0):
    """A random block-tridiagonal smooth system and hinge rows with tight bounds (many violated)."""
    n = N + 1
    A = rng.normal(size=(3 * n * D, n * D))
    for r in range(A.shape[0]):
        k = r % N
        A[r, : k * D] = 0.0
        A[r, (k + 2) * D :] = 0.0
    H = A.T @ A + 0.1 * np.eye(n * D)
    Dg = np.stack([H[k * D : (k + 1) * D, k * D : (k + 1) * D] for k in range(n)])
    U = np.stack([H[k * D : (k + 1) * D, (k + 1) * D : (k + 2) * D] for k in range(N)])
    Atb = rng.normal(scale=scale, size=(n, D))
    hinges = []
    for t in range(N):
        lower = -rng.uniform(0.05, 0.5, size=m)
        upper = rng.uniform(0.05, 0.5, size=m)
        lower[0] = -np.inf  # one-sided rows too
        hinges.append(
            LinearHinge(t, t, rng.normal(size=(m, D)), rng.normal(size=(m, D)), lower, upper, rng.uniform(1, 30, m))
        )
    rows = HingeRows(hinges, n, D)
    X = rng.normal(scale=0.3, size=(n, D))
    return H, Dg, U, Atb, rows, rows.z(X)


def _dense_step(H, Atb, rows, z0, mu, max_solves):
    """The semismooth Newton step of METHOD.md section 8 with dense matrices: the reference."""
    n, D = Atb.shape
    N = n - 1
    M = np.zeros((N * rows.size, n * D))  # every hinge row on the stacked unknowns
    for t in range(N):
        M[t * rows.size : (t + 1) * rows.size, t * D : (t + 2) * D] = rows.M[t]
    z0f, lo, hi, w2 = z0.ravel(), rows.lo.ravel(), rows.hi.ravel(), rows.w2.ravel()
    b = Atb.ravel()

    def phi_parts(d):
        z = z0f + M @ d
        e = z - np.clip(z, lo, hi)
        return e, 0.5 * float(np.sum(w2 * e * e))

    e, base = phi_parts(np.zeros(n * D))
    best, seen = None, []
    for _ in range(max_solves):
        active = e != 0.0
        if any(np.array_equal(active, a) for a in seen):
            break
        seen.append(active)
        target = np.where(e > 0.0, hi, lo)
        W = w2 * active
        K = H + mu * np.eye(n * D) + M.T @ (W[:, None] * M)
        d = np.linalg.solve(K, b - M.T @ (W * np.where(active, z0f - target, 0.0)))
        e, cost = phi_parts(d)
        predicted = float(b @ d) - 0.5 * float(d @ H @ d) + base - cost
        damped = predicted - 0.5 * mu * float(d @ d)
        if best is None or damped > best[2]:
            best = (d, predicted, damped)
    return best[0].reshape(n, D), best[1]


@pytest.mark.parametrize("N, D, mu", [(1, 2, 0.5), (4, 3, 0.1), (6, 4, 10.0), (10, 12, 1.0)])
def test_steps_match_the_dense_semismooth_newton(rng, N, D, mu):
    H, Dg, U, Atb, rows, z0 = _problem(rng, N, D)
    steps = DampedSteps(Dg, U, Atb, rows, z0, max_solves=4)
    for trial_mu in (mu, 2 * mu, 8 * mu):  # several trials share one set-up
        d, predicted = steps.step(trial_mu)
        d_ref, predicted_ref = _dense_step(H, Atb, rows, z0, trial_mu, 4)
        np.testing.assert_allclose(d, d_ref, rtol=1e-8, atol=1e-10)
        assert predicted == pytest.approx(predicted_ref, rel=1e-8, abs=1e-9)


def test_steps_without_hinges_are_the_damped_gauss_newton_step(rng):
    H, Dg, U, Atb, _, _ = _problem(rng, 5, 3)
    empty = HingeRows([], 6, 3)
    d, predicted = DampedSteps(Dg, U, Atb, empty, None, max_solves=4).step(0.3)
    expected = np.linalg.solve(H + 0.3 * np.eye(18), Atb.ravel())
    np.testing.assert_allclose(d.ravel(), expected, rtol=1e-10)
    assert predicted == pytest.approx(float(Atb.ravel() @ expected) - 0.5 * expected @ H @ expected, rel=1e-10)


def test_interval_windows_fold_into_the_band_storage_of_the_gram_matrices(rng):
    N, D = 5, 3
    H, Dg, U, Atb, rows, z0 = _problem(rng, N, D)
    steps = DampedSteps(np.zeros_like(Dg), np.zeros_like(U), Atb, rows, z0, max_solves=4)
    idx, ea, wa = steps.first
    windows, r = steps._terms(idx, ea, wa)
    band = np.zeros(steps.ab_H.size)
    steps._fold(band, windows)
    # dense Gram matrix of the active rows, in LAPACK upper band storage ab[kd + i - j, j]
    n, kd = N + 1, 2 * D - 1
    G = np.zeros((n * D, n * D))
    for i in idx:
        t, row = divmod(int(i), rows.size)
        g = np.zeros(n * D)
        g[t * D : (t + 2) * D] = rows.M[t, row]
        G += rows.w2f[i] * np.outer(g, g)
    ab = band.reshape(n * D, 2 * D).T
    for j in range(n * D):
        for i in range(max(0, j - kd), j + 1):
            assert ab[kd + i - j, j] == pytest.approx(G[i, j], rel=1e-12, abs=1e-12)
    assert np.all(ab[:kd, :kd][np.add.outer(np.arange(kd), np.arange(kd)) < kd] == 0.0)


def test_quad_is_the_block_tridiagonal_quadratic_form(rng):
    H, Dg, U, _, _, _ = _problem(rng, 4, 3)
    d = rng.normal(size=(5, 3))
    assert _quad(Dg, U, d) == pytest.approx(d.ravel() @ H @ d.ravel(), rel=1e-12)
