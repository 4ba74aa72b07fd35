"""CollisionBatch: one kernel call for all obstacle (or self-collision) hinges of a trajectory.

Checked against the per-factor reference (the generic hinge factors of
:mod:`manip_planner.factors.collision` on the checkers' per-state queries, one gtsam
callback per factor): errors and Gauss-Newton normal equations equal to 1e-12; the gtsam
factors of the batch against central differences and against the reference factors;
and a batch solve with and without the groups gives the same result.
"""

from functools import partial

import gtsam
import numpy as np
import pytest

from manip_planner.collision.arm import ArmCollisionChecker
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.collision.self_collision import SelfCollisionChecker
from manip_planner.exceptions import InvalidInputError
from manip_planner.factors.collision import collision_factor, interpolated_collision_factor
from manip_planner.factors.collision_batch import CollisionBatch
from manip_planner.io.srdf_file import load_srdf
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.solvers.chain_lm import LMSettings, _normal_blocks, optimize_chain
from manip_planner.solvers.graph import X, states_to_values
from manip_planner.trajectory.gp import GPInterpolator

N_SUPPORT = 4
OBSTACLES = (
    Box(center=(0.6, -0.1, 0.5), size=(0.6, 0.6, 0.05), name="table"),
    Sphere(center=(0.4, 0.4, 0.7), radius=0.15, name="ball"),
    Cylinder(center=(0.2, -0.6, 0.4), radius=0.1, length=0.8, name="post"),
)


@pytest.fixture(scope="module")
def panda():
    return RobotModel.panda()


@pytest.fixture(scope="module", params=["obstacles", "self_ur10", "self_panda"])
def case(request, ur10, panda):
    """(robot, kernel, eps, sigma): margins large enough that many pairs are active."""
    if request.param == "obstacles":
        return ur10, ArmCollisionChecker(ur10, derive_link_capsules(ur10), OBSTACLES), 0.15, 0.03
    robot = ur10 if request.param == "self_ur10" else panda
    return robot, SelfCollisionChecker.for_robot(robot, srdf_xml=load_srdf("", robot)), 0.2, 0.05


def _trajectory(robot, rng, scale=0.4):
    """Random support states near a random configuration (a smooth-ish trajectory)."""
    n = robot.n_dof
    q = robot.random_configuration(rng)
    steps = np.cumsum(rng.normal(scale=scale, size=(N_SUPPORT + 1, n)), axis=0)
    Q = np.clip(q + steps, robot.limits.lower, robot.limits.upper)
    return np.concatenate((Q, rng.normal(scale=0.5, size=Q.shape)), axis=1)


def _batch(robot, kernel, eps, sigma, interp):
    batch = CollisionBatch(
        [X(i) for i in range(N_SUPPORT + 1)], range(1, N_SUPPORT + 1), range(N_SUPPORT), interp, kernel, eps, sigma
    )
    factors = batch.factors()
    batch.set_indices(range(len(factors)))
    return batch, factors


def _reference(robot, kernel, eps, sigma, interp):
    """The per-factor reference: one generic hinge factor per state / interval on per-state queries."""
    data = robot.create_data()
    fn = partial(kernel.signed_distances, data)
    out = [collision_factor(X(i), fn, eps, sigma, n_pairs=kernel.n_pairs) for i in range(1, N_SUPPORT + 1)]
    out += [
        interpolated_collision_factor(X(i), X(i + 1), interp, fn, eps, sigma, n_pairs=kernel.n_pairs)
        for i in range(N_SUPPORT)
    ]
    return out


def _graph(factors):
    g = gtsam.NonlinearFactorGraph()
    for f in factors:
        g.add(f)
    return g


def _normal(batch, states):
    n_blocks, D = states.shape
    Dg, U, Atb = np.zeros((n_blocks, D, D)), np.zeros((n_blocks - 1, D, D)), np.zeros((n_blocks, D))
    batch.add_normal(states, Dg, U, Atb)
    return Dg, U, Atb


def test_batch_equals_the_per_factor_reference(case, rng):
    robot, kernel, eps, sigma = case
    interp = GPInterpolator(0.3, 1e3, robot.n_dof, 3)
    batch, _ = _batch(robot, kernel, eps, sigma, interp)
    reference = _graph(_reference(robot, kernel, eps, sigma, interp))
    active = 0
    for _ in range(5):
        states = _trajectory(robot, rng)
        values = states_to_values(states)
        expected = float(reference.error(values))
        active += expected > 0.0
        assert batch.error(states) == pytest.approx(expected, rel=1e-12, abs=1e-300)
        Dg, U, Atb = _normal(batch, states)
        Dg_r, U_r, Atb_r, _ = _normal_blocks(reference.linearize(values), N_SUPPORT + 1, states.shape[1])
        scale = max(np.abs(Dg_r).max(), 1e-300)
        np.testing.assert_allclose(Dg, Dg_r, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(U, U_r, rtol=0, atol=1e-12 * scale)
        np.testing.assert_allclose(Atb, Atb_r, rtol=0, atol=1e-12 * max(np.abs(Atb_r).max(), 1e-300))
    assert active >= 3


def test_gtsam_factors_of_the_batch_equal_the_reference_factors(fd, case, rng):
    robot, kernel, eps, sigma = case
    interp = GPInterpolator(0.3, 1e3, robot.n_dof, 3)
    batch, factors = _batch(robot, kernel, eps, sigma, interp)
    reference = _reference(robot, kernel, eps, sigma, interp)
    for _ in range(3):
        values = states_to_values(_trajectory(robot, rng))
        before = batch.evaluations
        for f, g in zip(factors, reference):
            np.testing.assert_allclose(f.unwhitenedError(values), g.unwhitenedError(values), rtol=0, atol=1e-13)
            (Hf, _), (Hg, _) = fd.linearized_jacobians(f, values), fd.linearized_jacobians(g, values)
            for a, b in zip(Hf, Hg):
                np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)
        assert batch.evaluations == before + 1  # one kernel evaluation served every factor
    # a factor whose values lack the other supports evaluates its own states
    partial_values = fd.make_values({X(1): values.atVector(X(1)), X(2): values.atVector(X(2))})
    for f, g in ((factors[0], reference[0]), (factors[N_SUPPORT + 1], reference[N_SUPPORT + 1])):
        np.testing.assert_allclose(f.unwhitenedError(partial_values), g.unwhitenedError(partial_values), atol=1e-13)
        for a, b in zip(fd.linearized_jacobians(f, partial_values)[0], fd.linearized_jacobians(g, partial_values)[0]):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def _away_from_kinks(kernel, Q, eps):
    """No hinge switching within the FD step, and no crossing cores (self-collision)."""
    d = kernel.evaluate(Q).d
    ok = np.min(np.abs(eps - d)) > 1e-4
    if isinstance(kernel, SelfCollisionChecker):
        ok &= np.min(np.abs(d + kernel._rsum)) > 1e-3
    return ok


def test_gtsam_factors_of_the_batch_match_central_differences(fd, case, rng):
    robot, kernel, eps, sigma = case
    interp = GPInterpolator(0.3, 1e3, robot.n_dof, 3)
    batch, factors = _batch(robot, kernel, eps, sigma, interp)
    tested = active = 0
    while tested < 3:
        states = _trajectory(robot, rng)
        if not _away_from_kinks(kernel, batch._configurations(states), eps):
            continue
        values = states_to_values(states)
        for f in (factors[1], factors[N_SUPPORT + 1]):  # support X(2), interval (1, 2)
            fd.check(f, values, atol=2e-6, rtol=1e-6)
            active += int(np.any(f.unwhitenedError(values) > 0.0))
        tested += 1
    assert active >= 1


def test_batch_solve_equals_the_solve_through_the_gtsam_factors(ur10):
    """optimize_chain with the group (one kernel call per linearization) and without it (the
    group's gtsam factors, one callback each) takes the same steps."""
    n = ur10.n_dof
    interp = GPInterpolator(0.4, 1e3, n, 3)
    kernel = ArmCollisionChecker(ur10, derive_link_capsules(ur10), OBSTACLES[:1])
    batch, factors = _batch(ur10, kernel, 0.1, 0.03, interp)
    from manip_planner.factors import linear

    q0 = np.array([0.0, -1.2, 1.2, -1.5, -1.5, 0.0])
    q1 = np.array([-0.8, -0.6, 0.9, -1.9, -1.5, 0.4])
    g = gtsam.NonlinearFactorGraph()
    g.add(linear.state_prior_factor(X(0), np.concatenate((q0, np.zeros(n))), 1e-3))
    g.add(linear.state_prior_factor(X(N_SUPPORT), np.concatenate((q1, np.zeros(n))), 1e-3))
    for i in range(N_SUPPORT):
        g.add(linear.gp_prior_factor(X(i), X(i + 1), 0.4, 1e3, n))
    first = g.size()
    for f in factors:
        g.add(f)
    batch.set_indices(range(first, first + len(factors)))
    s = np.linspace(0.0, 1.0, N_SUPPORT + 1)[:, None]
    initial = np.concatenate((q0 + s * (q1 - q0), np.zeros((N_SUPPORT + 1, n))), axis=1)
    assert batch.error(initial) > 0.0
    settings = LMSettings(max_iterations=15)
    fast = optimize_chain(g, (), initial, settings, batched=[batch])
    slow = optimize_chain(g, (), initial, settings)
    assert fast.iterations == slow.iterations and fast.iterations > 0
    np.testing.assert_allclose(fast.states, slow.states, rtol=0, atol=1e-9)
    assert fast.error == pytest.approx(slow.error, rel=1e-9)


def test_cutoff_keeps_the_hinge_exact(case, rng):
    """Beyond the cutoff the kernel returns a lower bound (>= cutoff); below it the exact distance."""
    robot, kernel, eps, _ = case
    Q = np.array([robot.random_configuration(rng) for _ in range(200)])
    exact = kernel.evaluate(Q).d
    cut = kernel.evaluate(Q, cutoff=eps)
    near = exact < eps
    assert np.any(near) and np.any(~near)
    np.testing.assert_array_equal(cut.d[near], exact[near])
    assert np.all(cut.d[~near] >= eps) and np.all(cut.d[~near] <= exact[~near] + 1e-15)
    np.testing.assert_array_equal(np.maximum(eps - cut.d, 0.0), np.maximum(eps - exact, 0.0))
    for cutoff in (-0.05, 0.0, 0.3):  # a lower bound at every cutoff, penetrating pairs included
        cut = kernel.evaluate(Q, cutoff=cutoff)
        near = exact < cutoff
        np.testing.assert_array_equal(cut.d[near], exact[near])
        assert np.all(cut.d <= exact + 1e-15) and np.all(cut.d[~near] >= cutoff)


def test_invalid_batches_are_refused(ur10):
    kernel = ArmCollisionChecker(ur10, derive_link_capsules(ur10), OBSTACLES)
    interp = GPInterpolator(0.3, 1e3, ur10.n_dof, 3)
    keys = [X(i) for i in range(3)]
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [3], [], None, kernel, 0.05, 0.03)  # support out of range
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [1], [2], interp, kernel, 0.05, 0.03)  # interval out of range
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [1], [0], None, kernel, 0.05, 0.03)  # intervals without interpolator
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [1], [], None, object(), 0.05, 0.03)  # not a kernel
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [1], [], None, kernel, -0.05, 0.03)
    with pytest.raises(InvalidInputError):
        CollisionBatch(keys, [1], [], None, kernel, 0.05, 0.0)
    batch = CollisionBatch(keys, [1, 2], [0], interp, kernel, 0.05, 0.03)
    with pytest.raises(InvalidInputError):
        batch.set_indices([0, 1])  # three factors
    bad = np.zeros((3, 2 * ur10.n_dof))
    bad[1, 0] = np.nan
    batch.set_indices([0, 1, 2])
    assert batch.error(bad) == np.inf  # the solver rejects such a step
    with pytest.raises(FloatingPointError):  # optimize_chain reports the linearization as not finite
        batch.add_normal(bad, np.zeros((3, 12, 12)), np.zeros((2, 12, 12)), np.zeros((3, 12)))


def test_planner_graph_has_one_group_per_collision_cost(ur10):
    from dataclasses import replace

    from manip_planner.config import PlannerConfig
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest
    from manip_planner.scenarios import TABLE
    from manip_planner.solvers.graph import values_to_states

    planner = Planner(ur10, PlannerConfig().with_changes(**TABLE.config), TABLE.obstacles)
    problem = planner.prepare(PlanRequest(start_q=TABLE.start, goal_position=TABLE.goal))
    tg = planner.builder.build(replace(problem.spec, sigma_singularity=0.1))
    groups = {b.kernel.__class__.__name__: b for b in tg.batched if isinstance(b, CollisionBatch)}
    assert set(groups) == {"ArmCollisionChecker", "SelfCollisionChecker"}
    for kind, name in (("collision", "ArmCollisionChecker"), ("self_collision", "SelfCollisionChecker")):
        assert sorted(groups[name].indices) == [i for i, k in enumerate(tg.types) if k == kind]
    # the group's error is the error of the gtsam factors it stands for (the straight line crosses the table)
    states = values_to_states(problem.initial, planner.config.n_support)
    values = states_to_values(states)
    for kind, name in (("collision", "ArmCollisionChecker"), ("self_collision", "SelfCollisionChecker")):
        expected = sum(float(tg.graph.at(i).error(values)) for i, k in enumerate(tg.types) if k == kind)
        assert groups[name].error(states) == pytest.approx(expected, rel=1e-12, abs=1e-300)
    assert groups["ArmCollisionChecker"].error(states) > 0.0
