r"""Spatial Jacobians of a serial chain and the gradient of ln|det J| by Lie brackets.

Used by :meth:`ManipulabilityModel.costs_and_gradients` (METHOD.md section 1) to
evaluate the singularity cost and its gradient at many configurations in a few
vectorized numpy calls, without the kinematic Hessian.

Column j of the spatial (world-frame) Jacobian is the twist ``s_j = [v_j; w_j]`` of
joint j. For a joint whose motion axis is fixed in its own frame (revolute,
prismatic, helical) moving joint k changes the twists of the joints after it by the
Lie bracket (the adjoint action of ``s_k``)

.. math::

    \frac{\partial s_j}{\partial q_k} = ad(s_k)\, s_j
        = \begin{bmatrix} w_k \times v_j + v_k \times w_j \\ w_k \times w_j \end{bmatrix}
    \quad (k \text{ before } j), \qquad 0 \text{ otherwise},

so that, with ``a_j = [alpha_j; beta_j]`` the rows of ``J^-1`` (Jacobi's formula),

.. math::

    \frac{\partial \ln|\det J|}{\partial q_k} = \operatorname{tr}(J^{-1} \partial_k J)
        = \sum_{j > k} a_j^T ad(s_k) s_j = \sum_{j > k} s_k^T u_j, \qquad
    u_j = \begin{bmatrix} w_j \times \alpha_j \\ v_j \times \alpha_j + w_j \times \beta_j \end{bmatrix} .

``|det J|`` does not depend on the frame the Jacobian is expressed in, nor on the
reference point on the tool body (the change between two such Jacobians is a 6 x 6
matrix of determinant 1), so this equals the manipulability of the tool Jacobian.
"""

from __future__ import annotations

from typing import Optional

import numpy as np
import pinocchio as pin

from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["spatial_jacobians", "log_det_gradients", "strict_ancestor_mask"]

#: pinocchio joint types whose motion axis is constant in the joint's own frame.
_FIXED_AXIS_JOINTS = ("JointModelR", "JointModelP", "JointModelH")


def spatial_jacobians(robot: RobotModel, data: pin.Data, Q: np.ndarray) -> np.ndarray:
    """Joint Jacobians in pinocchio's world frame at every row of Q.

    Parameters
    ----------
    robot : RobotModel
        Its joints all lie on the tool's chain (checked by :class:`RobotModel`).
    data : pinocchio.Data
        Work buffer (overwritten).
    Q : np.ndarray
        Shape (K, n): configurations, rad (not validated).

    Returns
    -------
    np.ndarray
        Shape (K, 6, n): column j of row k is joint j's twist ``[v_j; w_j]`` (m/rad,
        rad/rad) at ``Q[k]``.
    """
    model = robot.pin_model
    out = np.empty((Q.shape[0], 6, robot.n_dof))
    for k in range(Q.shape[0]):
        out[k] = pin.computeJointJacobians(model, data, Q[k])
    return out


def log_det_gradients(J: np.ndarray, ancestors: np.ndarray) -> np.ndarray:
    """Gradients of ln|det J| for stacked invertible spatial Jacobians (module notes).

    Parameters
    ----------
    J : np.ndarray
        Shape (K, 6, 6): spatial Jacobians, invertible.
    ancestors : np.ndarray
        Shape (6, 6): 1 where joint k (row) lies before joint j (column) on the chain.

    Returns
    -------
    np.ndarray
        Shape (K, 6): ``d ln|det J| / dq``, 1/rad.
    """
    K, _, n = J.shape
    A = np.linalg.inv(J)  # row j = a_j
    # u_j = sum_a s_j[a] Y_j[a], with Y_j[a, o] = sum_b bracket[o, (a, b)] a_j[b]: one product
    Y = (A.reshape(K * n, n) @ _BRACKET_BY_A).reshape(K, n, 6, 6)
    U = np.einsum("kaj,kjao->kjo", J, Y)
    # d ln|det J| / dq_k = s_k . sum_j ancestors[k, j] u_j
    return np.einsum("kaj,kja->kj", J, np.matmul(ancestors, U))


def _bracket_matrix() -> np.ndarray:
    """The bilinear map (s, a) -> u of the module notes as a (36, 6) matrix on vec(s a^T)."""
    eps = np.zeros((3, 3, 3))
    for a, b, c in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        eps[a, b, c], eps[a, c, b] = 1.0, -1.0
    T = np.zeros((6, 6, 6))  # T[output, index in s, index in a]
    T[0:3, 3:6, 0:3] = eps  # w x alpha
    T[3:6, 0:3, 0:3] = eps  # v x alpha
    T[3:6, 3:6, 3:6] = eps  # w x beta
    out = np.ascontiguousarray(T.reshape(6, 36).T)
    out.setflags(write=False)
    return out


_BRACKET_T = _bracket_matrix()
#: The same map as a (6, 36) matrix from a to (index in s, output): row b, column 6 a + o.
_BRACKET_BY_A = np.ascontiguousarray(_BRACKET_T.reshape(6, 6, 6).transpose(1, 0, 2).reshape(6, 36))
_BRACKET_BY_A.setflags(write=False)


def strict_ancestor_mask(robot: RobotModel) -> Optional[np.ndarray]:
    """(n, n) mask, 1 where joint k (velocity index) lies strictly before joint j on the chain.

    Returns None when a joint's motion axis is not fixed in its own frame (then the
    Lie-bracket derivative does not apply).
    """
    model = robot.pin_model
    mask = np.zeros((robot.n_dof, robot.n_dof))
    for j in range(1, model.njoints):
        if not model.joints[j].shortname().startswith(_FIXED_AXIS_JOINTS):
            return None
        a = model.parents[j]
        while a > 0:
            mask[model.joints[a].idx_v, model.joints[j].idx_v] = 1.0
            a = model.parents[a]
    mask.setflags(write=False)
    return mask
