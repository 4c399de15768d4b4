r"""SE(2) matrix Lie group tools and the per-chain twist Jacobians of the paper (sections 2.1, 3.1-3.2).

Conventions (Murray, Li & Sastry, planar)
-----------------------------------------
* ``g = [[R, p], [0, 1]]`` in SE(2), 3 x 3 homogeneous matrices.
* Twists ``t = (v_x, v_y, omega)``; the hat map is ``[[0, -w, vx], [w, 0, vy], [0, 0, 0]]``.
* Adjoint ``Ad_g = [[R, (p_y, -p_x)^T], [0, 1]]`` maps twists in frame ``b`` to frame ``s``.
* A revolute joint at point ``q`` has spatial twist ``(q_y, -q_x, 1)``; a prismatic joint along unit
  ``e`` has ``(e_x, e_y, 0)``.
* Wrenches ``w = (f_x, f_y, m_z)`` pair with twists by ``w . t`` (power); they transform with
  ``Ad_g^T``.

Chain model (PRPR): frame ``S1`` at the rail origin with x along the rail; joint 1 translates along x
by ``l1`` (slider); joint 2 rotates by ``theta2`` at the exit point; joint 3 translates by ``l3`` along
the cable towards the platform (frame ``F`` at the attachment); joint 4 rotates by ``gamma`` to the
contact frame ``C``, whose orientation is the platform's; ``g_CO`` is the fixed offset ``-b`` to the
platform centre ``O``. This reproduces the paper's printed 3 x 4 body-twist Jacobian exactly.
An RPR chain (fixed exit point) is the same without joint 1, with ``S1`` at the anchor aligned with
the world axes.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .kinematics import inverse_kinematics
from .robot import Robot


def se2(x: float, y: float, phi: float) -> np.ndarray:
    """Homogeneous matrix of the planar rigid motion ``(x, y, phi)``, shape (3, 3)."""
    c, s = np.cos(phi), np.sin(phi)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def se2_inverse(g: np.ndarray) -> np.ndarray:
    """Inverse of an SE(2) matrix (closed form)."""
    r = g[:2, :2]
    out = np.eye(3)
    out[:2, :2] = r.T
    out[:2, 2] = -r.T @ g[:2, 2]
    return out


def adjoint(g: np.ndarray) -> np.ndarray:
    r"""Planar adjoint ``Ad_g = [[R, (p_y, -p_x)^T], [0, 1]]``, shape (3, 3)."""
    out = np.eye(3)
    out[:2, :2] = g[:2, :2]
    out[0, 2] = g[1, 2]
    out[1, 2] = -g[0, 2]
    return out


def twist_hat(t: Any) -> np.ndarray:
    """se(2) matrix of the twist ``(v_x, v_y, omega)``."""
    vx, vy, w = np.asarray(t, dtype=float)
    return np.array([[0.0, -w, vx], [w, 0.0, vy], [0.0, 0.0, 0.0]])


def twist_vee(m: np.ndarray) -> np.ndarray:
    """Inverse of :func:`twist_hat`."""
    return np.array([m[0, 2], m[1, 2], m[1, 0]])


def exp_twist(t: Any, theta: float = 1.0) -> np.ndarray:
    """Matrix exponential ``exp(hat(t) theta)`` in closed form, shape (3, 3)."""
    vx, vy, w = np.asarray(t, dtype=float) * theta
    if abs(w) < 1e-12:
        return np.array([[1.0, 0.0, vx], [0.0, 1.0, vy], [0.0, 0.0, 1.0]])
    s, c = np.sin(w), np.cos(w)
    a, b = s / w, (1.0 - c) / w
    return np.array([[c, -s, a * vx - b * vy], [s, c, b * vx + a * vy], [0.0, 0.0, 1.0]])


#: Local joint twists in their own frames: prismatic along local x, revolute about the local origin.
PRISMATIC_X = np.array([1.0, 0.0, 0.0])
REVOLUTE_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class ChainModel:
    """Serial-chain description of chain ``i`` at a configuration.

    Attributes
    ----------
    base : ndarray (3, 3)
        ``g_{P S1}``: the chain base frame in the world.
    joint_types : str
        ``'PRPR'`` or ``'RPR'``.
    q : ndarray
        Joint values in chain order (``l1, theta2, l3, gamma`` or ``theta2, l3, gamma``).
    contact : ndarray (2,)
        Attachment ``(x_oc, y_oc)`` in the platform frame.
    """

    base: np.ndarray
    joint_types: str
    q: np.ndarray
    contact: np.ndarray


def chain_model(robot: Robot, pose: Any, sliders: Any, i: int) -> ChainModel:
    """The serial chain ``i`` at ``pose`` and ``sliders`` (joint values from inverse kinematics)."""
    ij = inverse_kinematics(robot, pose, sliders)
    chain = robot.chains[i]
    if chain.slider is not None:
        o = chain.slider.rail.origin
        d = chain.slider.rail.direction
        base = se2(o[0], o[1], float(np.arctan2(d[1], d[0])))
        q = np.array([ij.l1[i], ij.theta2[i], ij.l3[i], ij.gamma[i]])
        types = 'PRPR'
    else:
        base = se2(chain.anchor[0], chain.anchor[1], 0.0)
        q = np.array([ij.theta2[i], ij.l3[i], ij.gamma[i]])
        types = 'RPR'
    return ChainModel(base=base, joint_types=types, q=q, contact=ij.contact[:, i].copy())


def _joint_motion(kind: str, value: float) -> np.ndarray:
    return se2(value, 0.0, 0.0) if kind == 'P' else se2(0.0, 0.0, value)


def chain_frames(model: ChainModel, q: Any = None) -> list:
    """Frames ``g_{S1 Sk}`` before each joint k and ``g_{S1 O}`` last (chain base frame)."""
    q = model.q if q is None else np.asarray(q, dtype=float)
    frames = []
    g = np.eye(3)
    for kind, value in zip(model.joint_types, q):
        frames.append(g)
        g = g @ _joint_motion(kind, value)
    g_co = se2(-model.contact[0], -model.contact[1], 0.0)
    frames.append(g @ g_co)
    return frames


def chain_pose(model: ChainModel, q: Any = None) -> np.ndarray:
    """``g_{P O}``: the platform pose produced by the chain at joint values ``q``."""
    return model.base @ chain_frames(model, q)[-1]


def chain_spatial_jacobian(model: ChainModel) -> np.ndarray:
    r"""Structure Jacobian ``J_s`` of the chain in its base frame ``S1`` (paper section 3.1).

    Column k is ``Ad_{g_{S1 Sk}} t_k`` with ``t_k`` the local joint twist; shape (3, n_joints).
    """
    frames = chain_frames(model)
    cols = [adjoint(g) @ (PRISMATIC_X if kind == 'P' else REVOLUTE_Z)
            for kind, g in zip(model.joint_types, frames[:-1])]
    return np.stack(cols, axis=1)


def chain_body_jacobian(model: ChainModel) -> np.ndarray:
    r"""Body-twist Jacobian of the chain at the platform frame: ``Ad_{g_{S1 O}}^{-1} J_s``.

    Returns the (3, n_joints) matrix mapping joint rates to the platform body twist (paper 3.2).
    """
    g_s1o = chain_frames(model)[-1]
    return adjoint(se2_inverse(g_s1o)) @ chain_spatial_jacobian(model)


def paper_body_jacobian(l3: float, theta2: float, gamma: float, x_oc: float, y_oc: float) -> np.ndarray:
    r"""The paper's printed body-twist Jacobian of one PRPR chain (section 3.2), columns
    ``(l1, theta2, l3, gamma)``:

    .. math::
        \begin{bmatrix} \cos(\gamma+\theta_2) & y_{oc} + l_3\sin\gamma & \cos\gamma & y_{oc} \\
        -\sin(\gamma+\theta_2) & l_3\cos\gamma - x_{oc} & -\sin\gamma & -x_{oc} \\
        0 & 1 & 0 & 1 \end{bmatrix}
    """
    return np.array([
        [np.cos(gamma + theta2), y_oc + l3 * np.sin(gamma), np.cos(gamma), y_oc],
        [-np.sin(gamma + theta2), l3 * np.cos(gamma) - x_oc, -np.sin(gamma), -x_oc],
        [0.0, 1.0, 0.0, 1.0],
    ])


def body_jacobian_finite_difference(model: ChainModel, eps: float = 1e-7) -> np.ndarray:
    """Body twist per unit joint rate by central differences of ``g_{S1 O}(q)`` (for tests)."""
    g0 = chain_frames(model)[-1]
    g0_inv = se2_inverse(g0)
    cols = []
    for k in range(len(model.q)):
        dq = np.zeros(len(model.q))
        dq[k] = eps
        gp = chain_frames(model, model.q + dq)[-1]
        gm = chain_frames(model, model.q - dq)[-1]
        cols.append(twist_vee(g0_inv @ (gp - gm) / (2 * eps)))
    return np.stack(cols, axis=1)


@dataclass(frozen=True)
class AccommodationReport:
    """Case 1 (all joints passive): can each chain accommodate any platform twist?

    Attributes
    ----------
    ranks : ndarray (n,)
        Rank of each chain's body Jacobian (3 means every platform twist is accommodated).
    dependent_triples : list of list of tuple
        Per chain, the 3-joint subsets (joint names) whose columns are linearly dependent.
    singular : ndarray of bool (n,)
        ``sin(theta2) = 0`` (cable along the rail) or ``l3 = 0`` on a PRPR chain: two of the four
        3-column subsets become dependent, the rank stays 3 (it drops to 2 only when both hold).
    """

    ranks: np.ndarray
    dependent_triples: list
    singular: np.ndarray


def accommodation_report(robot: Robot, pose: Any, sliders: Any = None, tol: float = 1e-9) -> AccommodationReport:
    """Rank analysis of the passive accommodation Jacobians (paper Case 1).

    The paper states that the rank drops to 2 when ``l3 = 0`` or ``theta2 = 0``. In fact the full
    3 x 4 Jacobian keeps rank 3 there: at ``sin(theta2) = 0`` the slider and cable columns are
    parallel, so the two triples containing both (``l1, theta2, l3`` and ``l1, l3, gamma``) become
    dependent while ``(l1, theta2, gamma)`` and ``(theta2, l3, gamma)`` stay independent; at ``l3 = 0``
    the pivot and contact revolutes coincide, so the two triples containing ``theta2`` and ``gamma``
    become dependent. The rank drops to 2 only when both conditions hold at once: the chain then
    spans only translation along the rail and rotation about the coincident pivot and contact point.
    """
    from itertools import combinations
    ranks, triples, singular = [], [], []
    for i in range(robot.n_cables):
        m = chain_model(robot, pose, sliders, i)
        jac = chain_body_jacobian(m)
        ranks.append(int(np.linalg.matrix_rank(jac, tol=tol)))
        names = ('l1', 'theta2', 'l3', 'gamma') if m.joint_types == 'PRPR' else ('theta2', 'l3', 'gamma')
        dep = [tuple(names[c] for c in cols) for cols in combinations(range(jac.shape[1]), 3)
               if abs(np.linalg.det(jac[:, cols])) < tol * max(1.0, np.abs(jac).max() ** 3)]
        triples.append(dep)
        th = m.q[1] if m.joint_types == 'PRPR' else m.q[0]
        l3 = m.q[2] if m.joint_types == 'PRPR' else m.q[1]
        singular.append(bool(abs(np.sin(th)) < 1e-9 or abs(l3) < 1e-9) and m.joint_types == 'PRPR')
    return AccommodationReport(ranks=np.array(ranks), dependent_triples=triples, singular=np.array(singular))
