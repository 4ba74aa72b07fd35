"""Shared finite-difference helpers for the factor tests."""

from types import SimpleNamespace

import gtsam
import numpy as np
import pytest

from manip_planner.solvers.graph import X

FD_EPS = 1e-6


def make_values(states):
    """gtsam.Values from {key: vector}."""
    values = gtsam.Values()
    for key, x in states.items():
        values.insert(key, np.asarray(x, dtype=float))
    return values


def numeric_jacobians(factor, values, eps=FD_EPS):
    """Central differences of ``factor.unwhitenedError`` w.r.t. each of its keys."""
    blocks = []
    for key in factor.keys():
        x0 = values.atVector(key)
        cols = []
        for c in range(x0.size):
            plus, minus = gtsam.Values(values), gtsam.Values(values)
            dx = np.zeros(x0.size)
            dx[c] = eps
            plus.update(key, x0 + dx)
            minus.update(key, x0 - dx)
            cols.append((factor.unwhitenedError(plus) - factor.unwhitenedError(minus)) / (2 * eps))
        blocks.append(np.column_stack(cols))
    return blocks


def linearized_jacobians(factor, values):
    """Unwhitened Jacobian blocks and error from ``factor.linearize(values)``.

    The linearized factor holds ``A = diag(1/sigma) H`` and ``b = -diag(1/sigma) e``.
    """
    linear = factor.linearize(values)
    A, b = linear.jacobian()
    sigmas = factor.noiseModel().sigmas()
    H = sigmas[:, None] * A
    e = -sigmas * b
    blocks, col = [], 0
    for key in factor.keys():
        d = values.atVector(key).size
        blocks.append(H[:, col : col + d])
        col += d
    assert col == A.shape[1]
    return blocks, e


def direct_jacobians(factor_error_fn, factor, values):
    """Call a CustomFactor error function directly with a Jacobian list."""
    H = [None] * len(factor.keys())
    e = factor_error_fn(factor, values, H)
    return H, e


def check_factor_jacobians(factor, values, atol=1e-6, rtol=1e-6, eps=FD_EPS):
    """Assert linearize() matches central differences and returns the blocks."""
    analytic, e = linearized_jacobians(factor, values)
    np.testing.assert_allclose(e, factor.unwhitenedError(values), rtol=1e-12, atol=1e-12)
    numeric = numeric_jacobians(factor, values, eps)
    for A, N in zip(analytic, numeric):
        np.testing.assert_allclose(A, N, atol=atol, rtol=rtol)
    return analytic


@pytest.fixture
def fd():
    """Finite-difference helpers (namespace of functions)."""
    return SimpleNamespace(
        X=X,
        make_values=make_values,
        numeric_jacobians=numeric_jacobians,
        linearized_jacobians=linearized_jacobians,
        check=check_factor_jacobians,
        eps=FD_EPS,
    )


@pytest.fixture(scope="session")
def ur10_robot():
    from manip_planner.kinematics.robot_model import RobotModel

    return RobotModel.ur10()


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
