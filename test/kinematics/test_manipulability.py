"""Manipulability, singularity cost and gradient (METHOD.md sections 1-2).

Oracle: roboticstoolbox-python's DH model of the UR10 (``manipulability``, ``jacobm``),
an implementation independent of pinocchio and of this package.
"""

import math
import time

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics import manipulability as manip_mod
from manip_planner.kinematics.manipulability import ManipulabilityModel, estimate_lambda_max, yoshikawa
from manip_planner.kinematics.robot_model import RobotModel

EPS = 1e-6  # rad, central differences


@pytest.fixture(scope="module")
def dh_ur10():
    rtb = pytest.importorskip("roboticstoolbox")
    return rtb.models.DH.UR10()


@pytest.fixture(scope="module")
def full(ur10):
    return ManipulabilityModel(ur10)


@pytest.fixture(scope="module")
def trans(ur10):
    return ManipulabilityModel(ur10, kind="translation")


def _configs(robot, n, seed, min_lambda=None, model=None):
    """Random configurations; with min_lambda, only those with lambda >= min_lambda."""
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    out = []
    while len(out) < n:
        q = robot.random_configuration(rng)
        if min_lambda is None or model.value(data, q) >= min_lambda:
            out.append(q)
    return out


def _lambda_gradient(model, data, q):
    """dlambda/dq recovered from the log-gradient: d ln(lambda_eff) = lambda dlambda / (lambda^2 + f^2)."""
    _, g = model.log_lambda_and_gradient(data, q)
    lam = model.value(data, q)
    return g * (lam**2 + model.lambda_floor**2) / lam


# ---------------------------------------------------------------------------- yoshikawa
def test_yoshikawa_matches_determinant_formula(rng):
    for shape in [(6, 6), (3, 6), (2, 5)]:
        J = rng.normal(size=shape)
        assert yoshikawa(J) == pytest.approx(math.sqrt(np.linalg.det(J @ J.T)), rel=1e-12)


def test_yoshikawa_of_rank_deficient_and_tall_jacobians():
    J = np.array([[1.0, 2.0, 3.0], [2.0, 4.0, 6.0]])
    assert yoshikawa(J) == pytest.approx(0.0, abs=1e-12)
    assert yoshikawa(np.ones((4, 2))) == 0.0


@pytest.mark.parametrize("bad", [np.zeros(6), np.full((3, 6), np.nan), [["a"]], np.zeros((0, 3))])
def test_yoshikawa_rejects_bad_input(bad):
    with pytest.raises(InvalidInputError):
        yoshikawa(bad)


# ---------------------------------------------------------------------------- oracle
def test_dh_model_is_the_urdf_rotated_180_deg_about_z(ur10, ur10_data, dh_ur10):
    Rz = np.diag([-1.0, -1.0, 1.0])
    for q in _configs(ur10, 10, seed=1):
        np.testing.assert_allclose(dh_ur10.fkine(q).t, Rz @ ur10.tool_position(ur10_data, q), atol=1e-9)


def test_base_rotation_changes_neither_lambda_nor_its_gradient(ur10, full, trans):
    rotated = RobotModel.ur10(base_frame="base")
    data, data_r = ur10.create_data(), rotated.create_data()
    for kind, model in (("full", full), ("translation", trans)):
        model_r = ManipulabilityModel(rotated, kind=kind, lambda_max=model.lambda_max)
        for q in _configs(ur10, 10, seed=2):
            assert model_r.value(data_r, q) == pytest.approx(model.value(data, q), rel=1e-12)
            h, g = model.cost_and_gradient(data, q)
            h_r, g_r = model_r.cost_and_gradient(data_r, q)
            assert h_r == pytest.approx(h, rel=1e-12)
            np.testing.assert_allclose(g_r, g, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("kind, axes", [("full", "all"), ("translation", "trans")])
def test_value_matches_roboticstoolbox(ur10, ur10_data, dh_ur10, kind, axes):
    model = ManipulabilityModel(ur10, kind=kind, lambda_max=1.0)
    Q = np.array(_configs(ur10, 50, seed=3))
    expected = np.array([dh_ur10.manipulability(q, axes=axes) for q in Q])
    np.testing.assert_allclose(model.values(ur10_data, Q), expected, rtol=1e-9, atol=1e-13)
    for q, lam in zip(Q[:10], expected[:10]):
        assert model.value(ur10_data, q) == pytest.approx(lam, rel=1e-9, abs=1e-13)


@pytest.mark.parametrize("kind, axes", [("full", "all"), ("translation", "trans")])
def test_gradient_matches_roboticstoolbox_jacobm(ur10, ur10_data, dh_ur10, kind, axes):
    model = ManipulabilityModel(ur10, kind=kind, lambda_max=1.0, lambda_floor=1e-12)
    for q in _configs(ur10, 30, seed=4, min_lambda=1e-3, model=model):
        expected = dh_ur10.jacobm(q, axes=axes).ravel()
        np.testing.assert_allclose(_lambda_gradient(model, ur10_data, q), expected, rtol=1e-7, atol=1e-10)


# ---------------------------------------------------------------------------- cost and gradient
def _fd_cost(model, data, q, eps=EPS):
    return np.array(
        [(model.cost(data, q + eps * e) - model.cost(data, q - eps * e)) / (2 * eps) for e in np.eye(q.size)]
    )


@pytest.mark.parametrize("kind", ["full", "translation"])
def test_cost_gradient_matches_finite_differences(ur10, ur10_data, full, trans, kind):
    model = full if kind == "full" else trans
    for q in _configs(ur10, 30, seed=5, min_lambda=1e-2, model=model):
        h, g = model.cost_and_gradient(ur10_data, q)
        assert h == pytest.approx(model.cost(ur10_data, q), abs=1e-13)
        lam_eff = math.hypot(model.value(ur10_data, q), model.lambda_floor)
        assert h == pytest.approx(math.log(model.lambda_max / lam_eff), rel=1e-12)
        assert g.shape == (6,)
        # ln(lambda) has curvature ~ 1/lambda^2 <= 1e4: truncation error ~ 1e4 * EPS^2.
        np.testing.assert_allclose(g, _fd_cost(model, ur10_data, q), rtol=1e-6, atol=1e-6)


def test_near_singular_gradient_matches_fd(ur10, ur10_data, full, monkeypatch):
    # Elbow and wrist nearly singular, like the start of METHOD.md section 8. The
    # smallest lambda go through the SVD form, the last one through the LU inverse.
    svd_calls = []
    real_svd = manip_mod._svd_lambda_gradient
    monkeypatch.setattr(manip_mod, "_svd_lambda_gradient", lambda J, H: svd_calls.append(1) or real_svd(J, H))
    for q5 in (1e-5, 1e-4, 1e-3, 1e-2):
        q = np.array([0.0, -1.2, 1e-2, 0.4, q5, 0.3])
        lam = full.value(ur10_data, q)
        assert 1e-8 < lam < 1e-4
        h, g = full.cost_and_gradient(ur10_data, q)
        eps = 1e-3 * q5  # lambda is proportional to q5: stay well inside its scale
        g_fd = _fd_cost(full, ur10_data, q, eps=eps)
        np.testing.assert_allclose(g, g_fd, rtol=1e-5, atol=1e-6 * np.abs(g_fd).max())
    assert len(svd_calls) == 3


def test_lu_and_svd_gradient_paths_agree(ur10, ur10_data, full):
    for q in _configs(ur10, 10, seed=6, min_lambda=1e-2, model=full):
        J, H = ur10.tool_jacobian_hessian(ur10_data, q)
        phi, half_dphi = full._phi_and_half_gradient(J, H)
        lam, dlam = manip_mod._svd_lambda_gradient(J, H)
        assert lam**2 == pytest.approx(phi, rel=1e-10)
        np.testing.assert_allclose(lam * dlam, half_dphi, rtol=1e-9, atol=1e-14)


UPRIGHT = np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])


@pytest.mark.parametrize(
    "kind, q",
    [
        ("full", np.zeros(6)),  # elbow straight and wrist singular
        ("full", np.array([0.3, -1.0, 1.2, -0.7, 0.0, 0.4])),  # wrist singular (q5 = 0)
        ("full", np.array([0.3, -1.0, 0.0, -0.7, 1.1, 0.4])),  # elbow singular (q3 = 0)
        ("full", UPRIGHT),
        ("translation", UPRIGHT),  # translation rank 2
    ],
    ids=["full-zero", "full-wrist", "full-elbow", "full-upright", "translation-upright"],
)
def test_exact_singularities_give_finite_cost_and_gradient(ur10, ur10_data, full, trans, kind, q):
    model = full if kind == "full" else trans
    lam = model.value(ur10_data, q)
    assert lam < 1e-12
    h, g = model.cost_and_gradient(ur10_data, q)
    assert math.isfinite(h) and np.all(np.isfinite(g))
    assert h == pytest.approx(model.cost(ur10_data, q), abs=1e-12)
    # At lambda = 0 the floor caps the cost at ln(lambda_max / lambda_floor); lambda^2 = det(J J^T)
    # has a minimum there, so the gradient (lambda dlambda/dq / lambda_f^2) all but vanishes.
    assert h == pytest.approx(math.log(model.lambda_max / model.lambda_floor), abs=1e-9)
    assert np.abs(g).max() < 1e-4


@pytest.mark.parametrize("kind", ["full", "translation"])
def test_gradient_formulas_at_rank_deficient_jacobians(ur10, full, trans, kind, rng):
    """phi = det(J J^T) and (1/2) dphi along random Hessians, for J of rank m - 1 (no robot)."""
    model = full if kind == "full" else trans
    m = 6 if kind == "full" else 3
    for _ in range(5):
        J = rng.normal(size=(6, 6))
        J[m - 1, :] = rng.normal(size=m - 1) @ J[: m - 1, :]  # row m-1 in the span of the others
        H = rng.normal(size=(6, 6, 6))
        phi, half_dphi = model._phi_and_half_gradient(J, H)
        assert phi == pytest.approx(0.0, abs=1e-18) and np.all(np.isfinite(half_dphi))
        # phi >= 0 has a minimum at a rank-deficient J: its derivative vanishes there,
        # relative to its size at a nearby full-rank J.
        J_full = J.copy()
        J_full[m - 1] += 0.1 * rng.normal(size=6)
        _, half_dphi_full = model._phi_and_half_gradient(J_full, H)
        assert np.abs(half_dphi).max() < 1e-10 * np.abs(half_dphi_full).max()


def test_cost_is_one_sided_above_lambda_max(ur10, ur10_data, full):
    q = _configs(ur10, 1, seed=7, min_lambda=0.1, model=full)[0]
    lam = full.value(ur10_data, q)
    low = ManipulabilityModel(ur10, lambda_max=0.5 * lam)
    h, g = low.cost_and_gradient(ur10_data, q)
    assert h == 0.0 and low.cost(ur10_data, q) == 0.0
    np.testing.assert_array_equal(g, np.zeros(6))
    # At the maximum itself the cost and the gradient vanish as well.
    h, g = full.cost_and_gradient(ur10_data, full.lambda_max_configuration)
    assert h == pytest.approx(0.0, abs=1e-9) and np.abs(g).max() < 1e-6


# ---------------------------------------------------------------------------- lambda_max
def test_lambda_max_of_the_ur10(ur10, ur10_data, full):
    assert 0.35 < full.lambda_max < 0.36  # METHOD.md section 8: about 0.35
    assert full.value(ur10_data, full.lambda_max_configuration) == pytest.approx(full.lambda_max, rel=1e-12)
    assert ur10.limits.contains(full.lambda_max_configuration)
    # A maximum: the log-gradient vanishes there.
    _, g = full.log_lambda_and_gradient(ur10_data, full.lambda_max_configuration)
    assert np.abs(g).max() < 1e-7


@pytest.mark.parametrize("kind", ["full", "translation"])
def test_lambda_max_bounds_random_samples(ur10, ur10_data, full, trans, kind):
    model = full if kind == "full" else trans
    rng = np.random.default_rng(8)
    Q = rng.uniform(ur10.limits.lower, ur10.limits.upper, size=(5000, 6))
    lam = model.values(ur10_data, Q)
    assert lam.max() <= model.lambda_max
    assert lam.max() > 0.9 * model.lambda_max


def test_lambda_max_refinement_beats_sampling_and_local_search(ur10):
    scipy_optimize = pytest.importorskip("scipy.optimize")
    lam_max, q_max = estimate_lambda_max(ur10, seed=3)
    model = ManipulabilityModel(ur10, lambda_max=1.0, lambda_floor=1e-12)
    data = ur10.create_data()
    rng = np.random.default_rng(9)
    bounds = list(zip(ur10.limits.lower, ur10.limits.upper))

    def neg_log(q):
        f, g = model.log_lambda_and_gradient(data, q)
        return -f, -g

    for _ in range(5):
        res = scipy_optimize.minimize(
            neg_log,
            ur10.random_configuration(rng),
            jac=True,
            method="L-BFGS-B",
            bounds=bounds,
            options={"gtol": 1e-12, "ftol": 1e-15},
        )
        assert math.exp(-res.fun) <= lam_max * (1 + 1e-9)


def test_estimate_is_deterministic_fast_and_validated(ur10):
    t0 = time.perf_counter()
    a = estimate_lambda_max(ur10, seed=11)
    elapsed = time.perf_counter() - t0
    b = estimate_lambda_max(ur10, seed=11)
    assert a[0] == b[0] and np.array_equal(a[1], b[1])
    assert elapsed < 2.0
    with pytest.raises(InvalidInputError):
        estimate_lambda_max(ur10, kind="rotation")
    with pytest.raises(InvalidInputError):
        estimate_lambda_max(ur10, n_samples=0)


def test_lambda_max_is_cached_per_robot_model(ur10, monkeypatch):
    manip_mod.clear_lambda_max_cache()
    calls = []
    real = manip_mod.estimate_lambda_max

    def counting(*args, **kwargs):
        calls.append(kwargs.get("kind"))
        return real(*args, **kwargs)

    monkeypatch.setattr(manip_mod, "estimate_lambda_max", counting)
    a = ManipulabilityModel(ur10)
    b = ManipulabilityModel(RobotModel.ur10())  # same URDF and chain: cache hit
    ManipulabilityModel(ur10, kind="translation")  # other kind: a new estimate
    assert a.lambda_max == b.lambda_max
    assert calls == ["full", "translation"]
    ManipulabilityModel(ur10, lambda_max=0.3)  # explicit lambda_max: no estimate
    assert len(calls) == 2


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    "kwargs",
    [
        {"kind": "rotation"},
        {"lambda_floor": 0.0},
        {"lambda_floor": -1.0},
        {"lambda_max": 0.0},
        {"lambda_max": float("nan")},
        {"lambda_floor": "x"},
    ],
)
def test_model_rejects_bad_settings(ur10, kwargs):
    kwargs.setdefault("lambda_max", 0.35)
    with pytest.raises(InvalidInputError):
        ManipulabilityModel(ur10, **kwargs)


def test_model_rejects_bad_configurations(ur10, ur10_data, full):
    for bad in (np.zeros(5), np.array([0.0, np.nan, 0, 0, 0, 0]), np.array([np.inf] * 6)):
        for method in (full.value, full.cost, full.cost_and_gradient):
            with pytest.raises(InvalidInputError):
                method(ur10_data, bad)
    with pytest.raises(InvalidInputError):
        full.values(ur10_data, np.zeros((4, 5)))
    with pytest.raises(InvalidInputError):
        full.values(ur10_data, np.full((2, 6), np.nan))


def test_attributes(ur10, full, trans):
    assert full.robot is ur10 and full.kind == "full" and trans.kind == "translation"
    assert full.lambda_floor == 1e-6
    assert trans.lambda_max > full.lambda_max  # different quantity (3 x 6 Jacobian, m^3)
