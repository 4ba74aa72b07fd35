"""The interpolated singularity factor with batched cost callables (ManipulabilityModel.costs_and_gradients)."""

from functools import partial

import numpy as np
import pytest

from manip_planner.factors.singularity import interpolated_singularity_factor
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.trajectory.gp import GPInterpolator


def _pair(model, data, interp, X, huber_k):
    per_state = interpolated_singularity_factor(
        X(0),
        X(1),
        interp,
        partial(model.cost_and_gradient, data),
        0.01,
        cost_only_fn=partial(model.cost, data),
        huber_k=huber_k,
    )
    batched = interpolated_singularity_factor(
        X(0),
        X(1),
        interp,
        None,
        0.01,
        huber_k=huber_k,
        batch_cost_fn=partial(model.costs_and_gradients, data),
        batch_cost_only_fn=partial(model.costs, data),
    )
    return per_state, batched


def _values(fd, robot, rng):
    n = robot.n_dof
    q_i, q_j = robot.random_configuration(rng), robot.random_configuration(rng)
    x_i = np.concatenate([q_i, 0.3 * rng.normal(size=n)])
    x_j = np.concatenate([0.5 * (q_i + q_j), 0.3 * rng.normal(size=n)])
    return fd.make_values({fd.X(0): x_i, fd.X(1): x_j})


def test_batched_and_per_state_factors_agree(fd, ur10_robot, rng):
    model = ManipulabilityModel(ur10_robot)
    data = ur10_robot.create_data()
    interp = GPInterpolator(0.2, 1e3, ur10_robot.n_dof, 4)
    per_state, batched = _pair(model, data, interp, fd.X, None)
    for _ in range(3):
        values = _values(fd, ur10_robot, rng)
        np.testing.assert_allclose(batched.unwhitenedError(values), per_state.unwhitenedError(values), rtol=1e-11)
        H_b, _ = fd.linearized_jacobians(batched, values)
        H_p, _ = fd.linearized_jacobians(per_state, values)
        for A, B in zip(H_b, H_p):
            np.testing.assert_allclose(A, B, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(B).max()))
        fd.check(batched, values, atol=1e-4, rtol=1e-4)


def test_batched_factor_with_huber_kernel(fd, ur10_robot, rng):
    model = ManipulabilityModel(ur10_robot)
    data = ur10_robot.create_data()
    interp = GPInterpolator(0.2, 1e3, ur10_robot.n_dof, 3)
    per_state, batched = _pair(model, data, interp, fd.X, 30.0)
    for _ in range(3):
        values = _values(fd, ur10_robot, rng)
        assert batched.error(values) == pytest.approx(per_state.error(values), rel=1e-10)
        Ab, bb = batched.linearize(values).jacobian()
        Ap, bp = per_state.linearize(values).jacobian()
        np.testing.assert_allclose(bb, bp, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(Ab, Ap, rtol=1e-7, atol=1e-9 * max(1.0, np.abs(Ap).max()))
