"""Tests of the singularity factors: chain rule through the GP interpolation (METHOD.md 2, 4, 5)."""

from functools import partial

import gtsam
import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.singularity import interpolated_singularity_factor, singularity_factor
from manip_planner.trajectory.gp import GPInterpolator, interpolation_matrices

N_DOF = 4
A = np.array([0.7, -1.3, 0.4, 2.0])


def smooth_cost(q):
    """h(q) = a . sin(q) + 1/2 ln(1 + |q|^2) and its exact gradient."""
    s = 1.0 + q @ q
    return float(A @ np.sin(q) + 0.5 * np.log(s)), A * np.cos(q) + q / s


def smooth_cost_only(q):
    return smooth_cost(q)[0]


def ur10_log_manipulability(robot, data, floor, q):
    """h(q) = ln(1 / sqrt(det(J J^T) + f^2)) with its analytic gradient (kinematic Hessian)."""
    J, Hk = robot.tool_jacobian_hessian(data, q)
    M = J @ J.T
    det = np.linalg.det(M)
    Minv = np.linalg.inv(M)
    # d det / dq_k = det tr(M^-1 (H_k J^T + J H_k^T)) = 2 det tr(M^-1 H_k J^T).
    ddet = 2.0 * det * np.einsum("ab,kbc,ac->k", Minv, Hk, J)
    h = -0.5 * np.log(det + floor**2)
    return float(h), -0.5 * ddet / (det + floor**2)


def test_support_factor_value_and_jacobian(fd, rng):
    f = singularity_factor(fd.X(2), smooth_cost, 0.1)
    for _ in range(5):
        x = rng.normal(size=2 * N_DOF)
        values = fd.make_values({fd.X(2): x})
        np.testing.assert_allclose(f.unwhitenedError(values), [smooth_cost(x[:N_DOF])[0]], rtol=1e-14)
        (H,) = fd.check(f, values, atol=1e-8, rtol=1e-6)
        assert H.shape == (1, 2 * N_DOF)
        np.testing.assert_array_equal(H[0, N_DOF:], 0.0)
    assert f.noiseModel().sigmas() == pytest.approx([0.1])


@pytest.mark.parametrize("n_interp", [1, 3, 6])
def test_interpolated_factor_values_and_jacobians(fd, rng, n_interp):
    dt = 0.2
    interp = GPInterpolator(dt, 1e3, N_DOF, n_interp)
    f = interpolated_singularity_factor(fd.X(0), fd.X(1), interp, smooth_cost, 0.05)
    assert f.dim() == n_interp
    for _ in range(3):
        x_i, x_j = rng.normal(size=2 * N_DOF), rng.normal(size=2 * N_DOF)
        values = fd.make_values({fd.X(0): x_i, fd.X(1): x_j})
        expected = []
        for tau in interp.taus:
            Lam, Psi = interpolation_matrices(tau, dt, 1e3, N_DOF)
            expected.append(smooth_cost((Lam @ x_i + Psi @ x_j)[:N_DOF])[0])
        np.testing.assert_allclose(f.unwhitenedError(values), expected, rtol=1e-12, atol=1e-14)
        H_i, H_j = fd.check(f, values, atol=1e-7, rtol=1e-6)
        assert H_i.shape == H_j.shape == (n_interp, 2 * N_DOF)


def test_cost_only_fn_is_used_without_jacobians(fd, rng):
    calls = {"full": 0, "only": 0}

    def full(q):
        calls["full"] += 1
        return smooth_cost(q)

    def only(q):
        calls["only"] += 1
        return smooth_cost_only(q)

    interp = GPInterpolator(0.2, 1e3, N_DOF, 3)
    values = fd.make_values({fd.X(0): rng.normal(size=2 * N_DOF), fd.X(1): rng.normal(size=2 * N_DOF)})
    fs = singularity_factor(fd.X(0), full, 0.1, cost_only_fn=only)
    fi = interpolated_singularity_factor(fd.X(0), fd.X(1), interp, full, 0.1, cost_only_fn=only)
    e_s, e_i = fs.error(values), fi.error(values)
    assert calls == {"full": 0, "only": 4}
    fs.linearize(values)
    fi.linearize(values)
    assert calls == {"full": 4, "only": 4}
    # Without cost_only_fn the same errors come from cost_fn.
    assert singularity_factor(fd.X(0), smooth_cost, 0.1).error(values) == pytest.approx(e_s, rel=1e-15)
    assert interpolated_singularity_factor(fd.X(0), fd.X(1), interp, smooth_cost, 0.1).error(values) == pytest.approx(
        e_i, rel=1e-15
    )


def test_ur10_log_manipulability_cost(fd, ur10_robot, rng):
    """Chain rule with a real kinematic cost: FD-accurate on the UR10."""
    data = ur10_robot.create_data()
    cost = partial(ur10_log_manipulability, ur10_robot, data, 1e-6)
    n = ur10_robot.n_dof
    # The cost's own gradient first (so a failure below points at the factor).
    q = ur10_robot.random_configuration(rng)
    h, g = cost(q)
    eps = 1e-6
    g_fd = np.array([(cost(q + eps * e)[0] - cost(q - eps * e)[0]) / (2 * eps) for e in np.eye(n)])
    np.testing.assert_allclose(g, g_fd, rtol=1e-5, atol=1e-6)
    interp = GPInterpolator(0.2, 1e3, n, 4)
    fs = singularity_factor(fd.X(0), cost, 0.1)
    fi = interpolated_singularity_factor(fd.X(0), fd.X(1), interp, cost, 0.1)
    for _ in range(3):
        q_i, q_j = ur10_robot.random_configuration(rng), ur10_robot.random_configuration(rng)
        x_i = np.concatenate([q_i, 0.3 * rng.normal(size=n)])
        x_j = np.concatenate([0.5 * (q_i + q_j), 0.3 * rng.normal(size=n)])
        values = fd.make_values({fd.X(0): x_i, fd.X(1): x_j})
        fd.check(fs, values, atol=1e-5, rtol=1e-5)
        fd.check(fi, values, atol=1e-5, rtol=1e-5)


def test_gradient_factor_descent_direction_makes_sense(fd, rng):
    """A short LM solve on the interpolated factor alone lowers its error."""
    interp = GPInterpolator(0.2, 1e3, N_DOF, 3)
    graph = gtsam.NonlinearFactorGraph()
    graph.add(interpolated_singularity_factor(fd.X(0), fd.X(1), interp, smooth_cost, 1.0))
    values = fd.make_values({fd.X(0): rng.normal(size=2 * N_DOF), fd.X(1): rng.normal(size=2 * N_DOF)})
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(5)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    assert graph.error(result) < graph.error(values)


@pytest.mark.parametrize(
    "call",
    [
        lambda X, interp: singularity_factor(X(0), smooth_cost, 0.0),
        lambda X, interp: singularity_factor(X(0), smooth_cost, np.nan),
        lambda X, interp: singularity_factor(X(0), "not callable", 0.1),
        lambda X, interp: singularity_factor(X(0), smooth_cost, 0.1, cost_only_fn=3),
        lambda X, interp: singularity_factor(-3, smooth_cost, 0.1),
        lambda X, interp: interpolated_singularity_factor(X(0), X(0), interp, smooth_cost, 0.1),
        lambda X, interp: interpolated_singularity_factor(X(0), X(1), "interp", smooth_cost, 0.1),
        lambda X, interp: interpolated_singularity_factor(X(0), X(1), interp, smooth_cost, -1.0),
    ],
)
def test_invalid_inputs(fd, call):
    with pytest.raises(InvalidInputError):
        call(fd.X, GPInterpolator(0.2, 1e3, N_DOF, 2))
