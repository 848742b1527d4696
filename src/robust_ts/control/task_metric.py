"""The task metric ``S`` and the operational-space quantities it is chosen from."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from robust_ts._validate import vector
from robust_ts.contracts import Reference
from robust_ts.errors import InvalidArgument
from robust_ts.model.robot import RobotModel
from robust_ts.tasks.base import Task


def _metric(value: npt.ArrayLike, m: int) -> np.ndarray:
    S = np.asarray(value, dtype=float)
    if S.shape != (m, m) or not np.all(np.isfinite(S)):
        raise InvalidArgument(f"`task_metric` must be a finite ({m}, {m}) matrix, got shape {S.shape}")
    if np.linalg.cond(S) > 1e12:
        raise InvalidArgument("`task_metric` must be invertible")
    return S


def inertia_metric(model: RobotModel, task: Task, q: npt.ArrayLike, reference: Reference, t: float = 0.0) -> np.ndarray:
    r"""The task metric ``S = Φ_k(q)^{-1/2}``, ``Φ_k = J M_k⁻¹ Jᵀ``, at configuration ``q``.

    In the coordinates ``x' = S x`` the known operational-space inertia is the
    identity at ``q`` (``S Φ_k Sᵀ = I``): every task direction then answers the
    same way to the robust term.
    """
    q = vector(q, model.nq, "q")
    v = np.zeros(model.nv)
    terms = model.terms(q, v)
    J = task.state(terms, v, reference(t)).J
    lam, U = np.linalg.eigh(J @ np.linalg.solve(terms.M, J.T))
    if lam[0] <= 0:
        raise InvalidArgument("J M_k⁻¹ Jᵀ is singular at `q`; choose another configuration")
    return (U / np.sqrt(lam)) @ U.T


def operational_space(
    M: np.ndarray, h: np.ndarray, J: np.ndarray, dJv: np.ndarray, *, damping: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    r"""Operational-space inertia and bias force of a task (the general m ≤ n form).

    .. math::  \Lambda = (J M^{-1} J^\top + \delta\,\lambda_{max} I)^{-1},\qquad
               \mu = \Lambda\,(J M^{-1} h - \dot J \dot q)

    For m = n and δ = 0 these are the paper's ``A_k = J⁻ᵀ M J⁻¹`` and
    ``N_k = J⁻ᵀ h − A_k J̇ q̇`` (Eq. 14–15).

    Args:
        M: Joint-space inertia. ``(n, n)``
        h: Non-linear effects in [N·m]. ``(n,)``
        J: Task Jacobian. ``(m, n)``
        dJv: ``J̇ q̇`` of the task. ``(m,)``
        damping: ``δ`` relative to ``λmax(J M⁻¹ Jᵀ)`` (0: exact inverse).

    Returns:
        ``(Λ, μ)``: ``(m, m)`` and ``(m,)``.
    """
    X = np.linalg.solve(M, J.T)  # M⁻¹ Jᵀ
    lam, U = np.linalg.eigh(J @ X)
    Lam = (U / (lam + damping * lam[-1])) @ U.T
    return Lam, Lam @ (X.T @ h - dJv)
