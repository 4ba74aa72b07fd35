"""Tests of the constant-velocity GP prior and interpolation (METHOD.md sections 3-4)."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.trajectory import gp

QCS = [1e3, 1.0, np.array([1e3, 2.0, 0.5])]
DTS = [1e-3, 0.2, 7.5]


def _qc_diag(qc, n):
    return np.full(n, qc) if np.ndim(qc) == 0 else np.asarray(qc)


def _reference_Q(dt, qc, n):
    """Q(dt) = int_0^dt Phi(s) L Qc L^T Phi(s)^T ds by Gauss-Legendre quadrature."""
    nodes, weights = np.polynomial.legendre.leggauss(6)
    L = np.vstack([np.zeros((n, n)), np.eye(n)])
    Qc = np.diag(_qc_diag(qc, n))
    Q = np.zeros((2 * n, 2 * n))
    for s, w in zip(0.5 * dt * (nodes + 1.0), 0.5 * dt * weights):
        Phi = gp.transition_matrix(s, n)
        Q += w * Phi @ L @ Qc @ L.T @ Phi.T
    return Q


@pytest.mark.parametrize("n", [1, 3, 6])
def test_transition_matrix_structure_and_semigroup(n):
    Phi = gp.transition_matrix(0.3, n)
    assert Phi.shape == (2 * n, 2 * n)
    np.testing.assert_array_equal(Phi[:n, :n], np.eye(n))
    np.testing.assert_array_equal(Phi[:n, n:], 0.3 * np.eye(n))
    np.testing.assert_array_equal(Phi[n:, :n], np.zeros((n, n)))
    np.testing.assert_allclose(gp.transition_matrix(0.1, n) @ gp.transition_matrix(0.2, n), Phi, atol=1e-15)
    np.testing.assert_array_equal(gp.transition_matrix(0.0, n), np.eye(2 * n))


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("qc", QCS)
def test_process_covariance_matches_quadrature(dt, qc):
    n = 3
    Q = gp.process_covariance(dt, qc, n)
    np.testing.assert_allclose(Q, _reference_Q(dt, qc, n), rtol=1e-12, atol=0)
    np.testing.assert_allclose(Q, Q.T, rtol=0, atol=0)


@pytest.mark.parametrize("dt", DTS)
@pytest.mark.parametrize("qc", QCS)
def test_precision_and_whitening(dt, qc):
    n = 3
    Q = gp.process_covariance(dt, qc, n)
    Qinv = gp.process_precision(dt, qc, n)
    W = gp.whitening_matrix(dt, qc, n)
    I = np.eye(2 * n)
    np.testing.assert_allclose(Qinv @ Q, I, atol=1e-9)
    np.testing.assert_allclose(W.T @ W, Qinv, rtol=1e-12, atol=1e-12 * np.abs(Qinv).max())
    np.testing.assert_allclose(W @ Q @ W.T, I, atol=1e-9)
    # Same as the inverse of the Cholesky factor of Q.
    np.testing.assert_allclose(W, np.linalg.inv(np.linalg.cholesky(Q)), rtol=1e-7, atol=1e-9 * np.abs(W).max())


def _reference_interpolation(tau, dt, qc, n):
    """Psi = Q(tau) Phi(dt - tau)^T Q(dt)^-1, Lambda = Phi(tau) - Psi Phi(dt), numerically."""
    if tau == 0.0:
        Psi = np.zeros((2 * n, 2 * n))
    else:
        Psi = np.linalg.solve(
            gp.process_covariance(dt, qc, n).T,
            (gp.process_covariance(tau, qc, n) @ gp.transition_matrix(dt - tau, n).T).T,
        ).T
    Lam = gp.transition_matrix(tau, n) - Psi @ gp.transition_matrix(dt, n)
    return Lam, Psi


@pytest.mark.parametrize("qc", QCS)
@pytest.mark.parametrize("frac", [0.0, 0.1, 0.37, 0.5, 0.9, 1.0])
def test_interpolation_matrices_match_method_formula(qc, frac):
    n, dt = 3, 0.25
    tau = frac * dt
    Lam, Psi = gp.interpolation_matrices(tau, dt, qc, n)
    Lr, Pr = _reference_interpolation(tau, dt, qc, n)
    np.testing.assert_allclose(Lam, Lr, atol=1e-10)
    np.testing.assert_allclose(Psi, Pr, atol=1e-10)


def test_interpolation_endpoints_exact():
    n, dt = 6, 0.2
    L0, P0 = gp.interpolation_matrices(0.0, dt, 1e3, n)
    L1, P1 = gp.interpolation_matrices(dt, dt, 1e3, n)
    np.testing.assert_array_equal(L0, np.eye(2 * n))
    np.testing.assert_array_equal(P0, np.zeros((2 * n, 2 * n)))
    np.testing.assert_array_equal(L1, np.zeros((2 * n, 2 * n)))
    np.testing.assert_array_equal(P1, np.eye(2 * n))


def test_interpolation_reproduces_cubic_motion():
    """The GP mean between two supports is exact for any cubic q(t) (Hermite)."""
    rng = np.random.default_rng(1)
    n, dt = 4, 0.3
    c = rng.normal(size=(4, n))

    def state(t):
        q = c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3
        qd = c[1] + 2 * c[2] * t + 3 * c[3] * t**2
        return np.concatenate([q, qd])

    x_i, x_j = state(0.0), state(dt)
    for tau in np.linspace(0.0, dt, 7):
        Lam, Psi = gp.interpolation_matrices(tau, dt, 1e3, n)
        np.testing.assert_allclose(Lam @ x_i + Psi @ x_j, state(tau), atol=1e-12)


def test_interpolation_of_constant_velocity_prior_mean():
    """If x_j = Phi(dt) x_i then x(tau) = Phi(tau) x_i."""
    n, dt = 2, 0.5
    x_i = np.array([0.3, -1.0, 2.0, 0.5])
    x_j = gp.transition_matrix(dt, n) @ x_i
    for tau in (0.1, 0.25, 0.4):
        Lam, Psi = gp.interpolation_matrices(tau, dt, np.array([1.0, 50.0]), n)
        np.testing.assert_allclose(Lam @ x_i + Psi @ x_j, gp.transition_matrix(tau, n) @ x_i, atol=1e-13)


@pytest.mark.parametrize("n_interp", [1, 4, 9])
def test_interpolator_precomputes_and_interpolates(n_interp):
    n, dt, qc = 6, 0.2, 1e3
    interp = gp.GPInterpolator(dt, qc, n, n_interp)
    k = np.arange(1, n_interp + 1)
    np.testing.assert_allclose(interp.taus, k * dt / (n_interp + 1), rtol=1e-15)
    assert interp.Lambdas.shape == interp.Psis.shape == (n_interp, 2 * n, 2 * n)
    rng = np.random.default_rng(2)
    x_i, x_j = rng.normal(size=2 * n), rng.normal(size=2 * n)
    X = interp.interpolate(x_i, x_j)
    assert X.shape == (n_interp, 2 * n)
    for row, tau in enumerate(interp.taus):
        Lam, Psi = gp.interpolation_matrices(tau, dt, qc, n)
        np.testing.assert_allclose(interp.Lambdas[row], Lam, atol=1e-15)
        np.testing.assert_allclose(interp.Psis[row], Psi, atol=1e-15)
        np.testing.assert_allclose(X[row], Lam @ x_i + Psi @ x_j, atol=1e-13)
    np.testing.assert_allclose(interp.interpolate_positions(x_i, x_j), X[:, :n], atol=1e-15)
    with pytest.raises(ValueError):
        interp.Lambdas[0, 0, 0] = 1.0


def test_vectorized_coefficients_match_scalar():
    dt = 0.4
    taus = np.array([0.0, 0.1, 0.33, 0.4])
    lam, psi = gp.interpolation_coefficients(taus, dt)
    assert lam.shape == psi.shape == (4, 2, 2)
    for k, tau in enumerate(taus):
        Lam, Psi = gp.interpolation_matrices(tau, dt, 1.0, 1)
        np.testing.assert_allclose(lam[k], Lam, atol=1e-15)
        np.testing.assert_allclose(psi[k], Psi, atol=1e-15)


@pytest.mark.parametrize(
    "call",
    [
        lambda: gp.transition_matrix(-0.1, 2),
        lambda: gp.transition_matrix(0.1, 0),
        lambda: gp.process_covariance(0.0, 1.0, 2),
        lambda: gp.process_covariance(np.nan, 1.0, 2),
        lambda: gp.process_covariance(0.1, -1.0, 2),
        lambda: gp.process_covariance(0.1, [1.0, 2.0, 3.0], 2),
        lambda: gp.whitening_matrix(0.1, 0.0, 2),
        lambda: gp.whitening_matrix(0.1, "a", 2),
        lambda: gp.interpolation_matrices(0.3, 0.2, 1.0, 2),
        lambda: gp.interpolation_matrices(-1e-3, 0.2, 1.0, 2),
        lambda: gp.GPInterpolator(0.2, 1.0, 2, 0),
        lambda: gp.GPInterpolator(0.2, 1.0, 2, 2.5),
        lambda: gp.GPInterpolator(0.2, 1.0, True, 2),
    ],
)
def test_invalid_inputs_raise(call):
    with pytest.raises(InvalidInputError):
        call()


def test_error_names_field():
    with pytest.raises(InvalidInputError) as info:
        gp.process_covariance(0.1, [1.0, -2.0], 2)
    assert info.value.field == "qc"
