"""Tests of the linear factors (GP prior, state prior, end at rest), METHOD.md sections 3, 5."""

import gtsam
import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.linear import (
    end_velocity_factor,
    gp_prior_factor,
    linear_container_factor,
    state_prior_factor,
)
from manip_planner.solvers.graph import X
from manip_planner.trajectory import gp


def make_values(states):
    values = gtsam.Values()
    for key, x in states.items():
        values.insert(key, np.asarray(x, dtype=float))
    return values


def _blocks(factor, values):
    """(A blocks per key, b) of factor.linearize(values)."""
    A, b = factor.linearize(values).jacobian()
    blocks, col = [], 0
    for key in factor.keys():
        d = values.atVector(key).size
        blocks.append(A[:, col : col + d])
        col += d
    return blocks, b


def _fd_gradient(factor, values, eps=1e-6):
    grads = []
    for key in factor.keys():
        x0 = values.atVector(key)
        g = np.empty(x0.size)
        for c in range(x0.size):
            plus, minus = gtsam.Values(values), gtsam.Values(values)
            dx = np.zeros(x0.size)
            dx[c] = eps
            plus.update(key, x0 + dx)
            minus.update(key, x0 - dx)
            g[c] = (factor.error(plus) - factor.error(minus)) / (2 * eps)
        grads.append(g)
    return np.concatenate(grads)


@pytest.mark.parametrize("qc", [1e3, np.array([1e3, 10.0, 1.0])])
@pytest.mark.parametrize("scale", [1.0, 100.0])
def test_gp_prior_error_and_jacobians(rng, qc, scale):
    n, dt = 3, 0.2
    f = gp_prior_factor(X(0), X(1), dt, qc, n)
    x_i, x_j = scale * rng.normal(size=2 * n), scale * rng.normal(size=2 * n)
    values = make_values({X(0): x_i, X(1): x_j})
    Phi = gp.transition_matrix(dt, n)
    Qinv = np.linalg.inv(gp.process_covariance(dt, qc, n))
    e = Phi @ x_i - x_j
    assert f.error(values) == pytest.approx(0.5 * e @ Qinv @ e, rel=1e-12)
    (A_i, A_j), b = _blocks(f, values)
    W = gp.whitening_matrix(dt, qc, n)
    np.testing.assert_allclose(A_i, W @ Phi, rtol=1e-14)
    np.testing.assert_allclose(A_j, -W, rtol=1e-14)
    np.testing.assert_allclose(b, -W @ e, rtol=1e-12, atol=1e-12 * scale)
    # The information of the linearized factor is the GP prior's precision.
    A = np.hstack([A_i, A_j])
    M = np.hstack([Phi, -np.eye(2 * n)])
    np.testing.assert_allclose(A.T @ A, M.T @ Qinv @ M, rtol=1e-10, atol=1e-10 * np.abs(Qinv).max())
    # Gradient of the error, analytically A^T (A x - b0) = -A^T b, against central differences.
    np.testing.assert_allclose(_fd_gradient(f, values), -A.T @ b, rtol=1e-6, atol=1e-4 * scale)


def test_state_prior_error_and_jacobian(rng):
    n = 6
    target = rng.normal(size=2 * n)
    sigma = np.linspace(1e-3, 2e-3, 2 * n)
    f = state_prior_factor(X(3), target, sigma)
    x = target + 0.01 * rng.normal(size=2 * n)
    values = make_values({X(3): x})
    r = (x - target) / sigma
    assert f.error(values) == pytest.approx(0.5 * r @ r, rel=1e-12)
    (A,), b = _blocks(f, values)
    np.testing.assert_allclose(A, np.diag(1 / sigma), rtol=1e-15)
    np.testing.assert_allclose(b, -r, rtol=1e-10)
    # Scalar sigma.
    f1 = state_prior_factor(X(3), target, 1e-6)
    assert f1.error(values) == pytest.approx(0.5 * np.sum(((x - target) / 1e-6) ** 2), rel=1e-12)


def test_end_velocity_error_and_jacobian(rng):
    n = 6
    f = end_velocity_factor(X(10), n, 1e-4)
    x = rng.normal(size=2 * n)
    values = make_values({X(10): x})
    assert f.error(values) == pytest.approx(0.5 * np.sum((x[n:] / 1e-4) ** 2), rel=1e-12)
    (A,), b = _blocks(f, values)
    assert A.shape == (n, 2 * n)
    np.testing.assert_array_equal(A[:, :n], 0.0)
    np.testing.assert_allclose(A[:, n:], np.eye(n) / 1e-4)
    np.testing.assert_allclose(b, -x[n:] / 1e-4)


def test_container_without_linearization_point_is_wrong_ours_is_right():
    """Documents the gtsam pitfall the zero linearization point avoids."""
    jf = gtsam.JacobianFactor(X(0), np.eye(2), np.array([1.0, 2.0]), gtsam.noiseModel.Unit.Create(2))
    values = make_values({X(0): np.array([5.0, -1.0])})
    assert gtsam.LinearContainerFactor(jf).error(values) == 0.0
    ours = linear_container_factor([(X(0), np.eye(2))], np.array([1.0, 2.0]))
    assert ours.error(values) == pytest.approx(0.5 * (16.0 + 9.0))


def _chain(n, N, dt, qc, start, middle=None):
    """Start prior + GP priors + end velocity (+ a measured state at N//2), and its dense form."""
    graph = gtsam.NonlinearFactorGraph()
    rows, rhs = [], []
    dim = 2 * n * (N + 1)

    def add_dense(blocks, b):
        A = np.zeros((b.size, dim))
        for i, Ai in blocks:
            A[:, 2 * n * i : 2 * n * (i + 1)] = Ai
        rows.append(A)
        rhs.append(b)

    graph.add(state_prior_factor(X(0), start, 1e-6))
    add_dense([(0, np.eye(2 * n) / 1e-6)], start / 1e-6)
    W = gp.whitening_matrix(dt, qc, n)
    Phi = gp.transition_matrix(dt, n)
    for i in range(N):
        graph.add(gp_prior_factor(X(i), X(i + 1), dt, qc, n))
        add_dense([(i, W @ Phi), (i + 1, -W)], np.zeros(2 * n))
    graph.add(end_velocity_factor(X(N), n, 1e-4))
    Av = np.zeros((n, 2 * n))
    Av[:, n:] = np.eye(n) / 1e-4
    add_dense([(N, Av)], np.zeros(n))
    if middle is not None:
        graph.add(state_prior_factor(X(N // 2), middle, 1e-3))
        add_dense([(N // 2, np.eye(2 * n) / 1e-3)], middle / 1e-3)
    A, b = np.vstack(rows), np.concatenate(rhs)
    x_star, *_ = np.linalg.lstsq(A, b, rcond=None)
    cost = 0.5 * np.sum((A @ x_star - b) ** 2)
    return graph, x_star.reshape(N + 1, 2 * n), cost


def test_linear_graph_far_from_zero_with_lm_and_isam2(rng):
    """error() and linearize() stay exact after the solvers move the values far from zero."""
    n, N, dt, qc = 3, 6, 0.25, 10.0
    start = np.concatenate([[50.0, -80.0, 120.0], [3.0, -2.0, 1.0]])
    middle = np.concatenate([[60.0, -70.0, 110.0], [0.0, 0.0, 0.0]])
    graph, x_star, cost = _chain(n, N, dt, qc, start, middle)
    init = make_values({X(i): np.zeros(2 * n) for i in range(N + 1)})
    result = gtsam.LevenbergMarquardtOptimizer(graph, init, gtsam.LevenbergMarquardtParams()).optimize()
    for i in range(N + 1):
        np.testing.assert_allclose(result.atVector(X(i)), x_star[i], rtol=1e-7, atol=1e-6)
    assert graph.error(result) == pytest.approx(cost, rel=1e-6)
    # Evaluate error and linearization at an arbitrary point far from zero and from the optimum:
    # the linearization keeps A and has b = b0 - A x, b0 being the right-hand side at zero.
    probe = make_values({X(i): x_star[i] + 10.0 * rng.normal(size=2 * n) for i in range(N + 1)})
    zero = make_values({X(i): np.zeros(2 * n) for i in range(N + 1)})
    total = 0.0
    for k in range(graph.size()):
        f = graph.at(k)
        A0, b0 = f.linearize(zero).jacobian()
        A, b = f.linearize(probe).jacobian()
        x = np.concatenate([probe.atVector(key) for key in f.keys()])
        np.testing.assert_array_equal(A, A0)
        np.testing.assert_allclose(b, b0 - A0 @ x, rtol=1e-12, atol=1e-9 * np.abs(b).max())
        assert f.error(probe) == pytest.approx(0.5 * np.sum((A0 @ x - b0) ** 2), rel=1e-12)
        total += f.error(probe)
    assert graph.error(probe) == pytest.approx(total, rel=1e-12)

    # iSAM2: batch of the first graph, then add the measured state as a new factor.
    graph0, x0_star, _ = _chain(n, N, dt, qc, start)
    isam = gtsam.ISAM2()
    isam.update(graph0, init)
    est = isam.calculateEstimate()
    for i in range(N + 1):
        np.testing.assert_allclose(est.atVector(X(i)), x0_star[i], rtol=1e-7, atol=1e-6)
    extra = gtsam.NonlinearFactorGraph()
    extra.add(state_prior_factor(X(N // 2), middle, 1e-3))
    isam.update(extra, gtsam.Values())
    for _ in range(3):
        isam.update()
    est = isam.calculateEstimate()
    for i in range(N + 1):
        np.testing.assert_allclose(est.atVector(X(i)), x_star[i], rtol=1e-6, atol=1e-5)


def test_linearized_model_predicts_error_exactly(rng):
    """For a linear factor, error(x + dx) equals the linearized model at x evaluated at dx."""
    n, dt = 2, 0.3
    f = gp_prior_factor(X(0), X(1), dt, [5.0, 500.0], n)
    x = {X(0): 30 * rng.normal(size=2 * n), X(1): 30 * rng.normal(size=2 * n)}
    dx = {X(0): rng.normal(size=2 * n), X(1): rng.normal(size=2 * n)}
    values = make_values(x)
    moved = make_values({k: x[k] + dx[k] for k in x})
    delta = gtsam.VectorValues()
    for k in dx:
        delta.insert(k, dx[k])
    lin = f.linearize(values)
    assert lin.error(delta) == pytest.approx(f.error(moved), rel=1e-10)


@pytest.mark.parametrize(
    "call",
    [
        lambda: gp_prior_factor(X(0), X(0), 0.1, 1.0, 2),
        lambda: gp_prior_factor(X(0), X(1), 0.0, 1.0, 2),
        lambda: gp_prior_factor(X(0), X(1), 0.1, -1.0, 2),
        lambda: gp_prior_factor(-1, X(1), 0.1, 1.0, 2),
        lambda: gp_prior_factor("x0", X(1), 0.1, 1.0, 2),
        lambda: state_prior_factor(X(0), [1.0, 2.0, 3.0], 1e-3),
        lambda: state_prior_factor(X(0), [1.0, np.nan], 1e-3),
        lambda: state_prior_factor(X(0), [1.0, 2.0], 0.0),
        lambda: state_prior_factor(X(0), [1.0, 2.0], [1e-3, 1e-3, 1e-3]),
        lambda: end_velocity_factor(X(0), 0, 1e-3),
        lambda: end_velocity_factor(X(0), 2, -1.0),
        lambda: linear_container_factor([], np.zeros(2)),
        lambda: linear_container_factor([(X(0), np.eye(3))], np.zeros(2)),
    ],
)
def test_invalid_inputs(call):
    with pytest.raises(InvalidInputError):
        call()
