"""Steps of an incremental update without iSAM2: the pin blend."""

import numpy as np

from manip_planner.solvers.replan_steps import blend_pin


def test_blend_pin_moves_the_pinned_support_and_keeps_the_end():
    rng = np.random.default_rng(0)
    N, n, k = 200, 2, 50
    times = np.linspace(0.0, 2.0, N + 1)
    states = rng.normal(size=(N + 1, 2 * n))
    target = rng.normal(size=2 * n)
    out = blend_pin(states, times, k, target)
    np.testing.assert_allclose(out[k], target)
    np.testing.assert_allclose(out[-1], states[-1], atol=1e-12)
    np.testing.assert_array_equal(out[:k], states[:k])  # the past is left to extrapolate_past
    # the added change is one smooth curve per joint: its velocities are its positions' derivative
    dq = (out - states)[k:, :n]
    dqd = (out - states)[k:, n:]
    np.testing.assert_allclose(np.gradient(dq, times[k:], axis=0, edge_order=2), dqd, atol=1e-3)
    np.testing.assert_allclose(dqd[-1], 0.0, atol=1e-12)


def test_blend_pin_at_the_last_support_only_sets_it():
    times = np.linspace(0.0, 1.0, 5)
    states = np.zeros((5, 4))
    out = blend_pin(states, times, 4, np.ones(4))
    np.testing.assert_array_equal(out[:4], 0.0)
    np.testing.assert_array_equal(out[4], 1.0)
