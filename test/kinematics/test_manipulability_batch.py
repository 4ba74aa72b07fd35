"""Batched singularity cost and gradient (ManipulabilityModel.costs, .costs_and_gradients)."""

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.kinematics.spatial_jacobian import strict_ancestor_mask


@pytest.fixture(scope="module")
def full(ur10):
    return ManipulabilityModel(ur10)


@pytest.fixture(scope="module")
def trans(ur10):
    return ManipulabilityModel(ur10, kind="translation")


def _configs(robot, n, seed):
    rng = np.random.default_rng(seed)
    return np.array([robot.random_configuration(rng) for _ in range(n)])


@pytest.mark.parametrize("kind", ["full", "translation"])
def test_batch_matches_per_state(ur10, ur10_data, full, trans, kind):
    model = full if kind == "full" else trans
    Q = _configs(ur10, 60, seed=11)
    h, G = model.costs_and_gradients(ur10_data, Q)
    assert h.shape == (60,) and G.shape == (60, 6)
    np.testing.assert_allclose(model.costs(ur10_data, Q), h, rtol=1e-12, atol=1e-12)
    for k, q in enumerate(Q):
        h_k, g_k = model.cost_and_gradient(ur10_data, q)
        assert h[k] == pytest.approx(h_k, rel=1e-11, abs=1e-12)
        np.testing.assert_allclose(G[k], g_k, rtol=1e-8, atol=1e-10 * max(1.0, np.abs(g_k).max()))


def test_batch_gradient_matches_finite_differences(ur10, ur10_data, full):
    Q = _configs(ur10, 20, seed=12)
    lam = full.values(ur10_data, Q)
    Q = Q[lam > 1e-2]
    _, G = full.costs_and_gradients(ur10_data, Q)
    eps = 1e-6
    for q, g in zip(Q, G):
        fd = np.array(
            [
                (full.costs(ur10_data, (q + eps * e)[None])[0] - full.costs(ur10_data, (q - eps * e)[None])[0])
                / (2 * eps)
                for e in np.eye(6)
            ]
        )
        np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6)


def test_near_singular_rows_take_the_exact_path(ur10, ur10_data, full):
    """Rows too ill-conditioned for the inverse use the SVD form of cost_and_gradient."""
    Q = np.array([[0.0, -1.2, 1e-2, 0.4, q5, 0.3] for q5 in (1e-5, 1e-3, 0.3)] + [[0.0] * 6])
    h, G = full.costs_and_gradients(ur10_data, Q)
    assert np.all(np.isfinite(h)) and np.all(np.isfinite(G))
    for k, q in enumerate(Q):
        h_k, g_k = full.cost_and_gradient(ur10_data, q)
        assert h[k] == pytest.approx(h_k, rel=1e-9)
        np.testing.assert_allclose(G[k], g_k, rtol=1e-6, atol=1e-9 * max(1.0, np.abs(g_k).max()))


def test_cost_is_zero_above_lambda_max(ur10, ur10_data):
    Q = _configs(ur10, 30, seed=13)
    low = ManipulabilityModel(ur10, lambda_max=1e-3)  # most samples exceed this
    h, G = low.costs_and_gradients(ur10_data, Q)
    above = low.values(ur10_data, Q) > 1e-3
    assert above.any()
    assert np.all(h[above] == 0.0) and np.all(G[above] == 0.0)


def test_rotated_base_gives_the_same_batch(ur10, ur10_data, full):
    rotated = RobotModel.ur10(base_frame="base")
    model_r = ManipulabilityModel(rotated, lambda_max=full.lambda_max)
    Q = _configs(ur10, 10, seed=14)
    h, G = full.costs_and_gradients(ur10_data, Q)
    h_r, G_r = model_r.costs_and_gradients(rotated.create_data(), Q)
    np.testing.assert_allclose(h_r, h, rtol=1e-11)
    np.testing.assert_allclose(G_r, G, rtol=1e-8, atol=1e-10)


def test_ancestor_mask_of_a_serial_chain(ur10):
    mask = strict_ancestor_mask(ur10)
    np.testing.assert_array_equal(mask, np.triu(np.ones((6, 6)), k=1))


@pytest.mark.parametrize("bad", [np.zeros(6), np.zeros((3, 5)), np.full((2, 6), np.nan), [["a"] * 6]])
def test_batch_rejects_bad_input(ur10_data, full, bad):
    with pytest.raises(InvalidInputError):
        full.costs_and_gradients(ur10_data, bad)
    with pytest.raises(InvalidInputError):
        full.costs(ur10_data, bad)


def test_empty_batch(ur10_data, full):
    h, G = full.costs_and_gradients(ur10_data, np.zeros((0, 6)))
    assert h.shape == (0,) and G.shape == (0, 6)
