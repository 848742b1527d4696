r"""The compiled RK4 stage of the MuJoCo plant: :func:`~robust_ts.kernels.plant.rk4_stage` with MuJoCo's buffers.

The stage arithmetic is the Pinocchio plant's, unchanged (same rows :class:`~robust_ts.kernels.abi.RK4Row`,
same order of operations, so both plants integrate the same ODE the same way); the stage's
acceleration is read from MuJoCo's ``data.qacc`` and the next stage's state and external torque
are written straight into ``data.qpos``, ``data.qvel`` and ``data.qfrc_applied`` by address.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np
from numba import carray, njit

from robust_ts.kernels.abi import RK4Int, RK4Row
from robust_ts.kernels.plant import rk4_stage
from robust_ts.kernels.pointers import as_pointer


class MuJoCoInt(IntEnum):
    """Slots of the int64 ``sizes`` array of :func:`mujoco_stage`: :class:`~robust_ts.kernels.abi.RK4Int`, then
    MuJoCo's buffers (``RK4Int.DDQ_ADDRESS`` holds ``data.qacc``'s address)."""

    N = RK4Int.N
    QACC = RK4Int.DDQ_ADDRESS  #: address of ``data.qacc`` (the stage's acceleration)
    SINUSOID = RK4Int.SINUSOID
    QPOS = len(RK4Int)  #: address of ``data.qpos``
    QVEL = len(RK4Int) + 1  #: address of ``data.qvel``
    QFRC = len(RK4Int) + 2  #: address of ``data.qfrc_applied``
    CTRL = len(RK4Int) + 3  #: address of ``data.ctrl`` (the motors' torques: the held τ)


#: Length of the ``sizes`` array (the RK4 slots this plant leaves unused included).
N_MUJOCO_INTS = max(MuJoCoInt) + 1


@njit(cache=True)
def mujoco_stage(k: int, X: np.ndarray, sizes: np.ndarray) -> None:  # pragma: no cover - compiled
    r"""Finish RK4 stage ``k`` (``k = −1``: none) from ``data.qacc`` and load stage ``k + 1`` into MuJoCo.

    :func:`~robust_ts.kernels.plant.rk4_stage` with row ``TAU`` zero (the held τ is MuJoCo's
    ``ctrl``), then ``qpos ← q_{k+1}``, ``qvel ← v_{k+1}``, ``qfrc_applied ← −(F_d v + f_s tanh(v/w) + T_d)``.
    After ``k = 3`` the substep is done and nothing is loaded.
    """
    rk4_stage(k, X, sizes)
    if k == 3:
        return
    n = sizes[MuJoCoInt.N]
    qpos = carray(as_pointer(sizes[MuJoCoInt.QPOS]), (n,))
    qvel = carray(as_pointer(sizes[MuJoCoInt.QVEL]), (n,))
    qfrc = carray(as_pointer(sizes[MuJoCoInt.QFRC]), (n,))
    for i in range(n):
        qpos[i] = X[RK4Row.Q_STAGE, i]
        qvel[i] = X[RK4Row.V_STAGE, i]
        qfrc[i] = X[RK4Row.NET, i]


@njit(cache=True)
def mujoco_begin(X: np.ndarray, sizes: np.ndarray, tau: np.ndarray) -> None:  # pragma: no cover - compiled
    """Hold ``tau`` (into ``data.ctrl``) and load RK4 stage 0 into MuJoCo: :func:`mujoco_stage` ``(−1, …)``."""
    n = sizes[MuJoCoInt.N]
    ctrl = carray(as_pointer(sizes[MuJoCoInt.CTRL]), (n,))
    for i in range(n):
        ctrl[i] = tau[i]
    mujoco_stage(-1, X, sizes)
