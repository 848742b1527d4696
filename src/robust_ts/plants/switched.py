"""A plant that switches to another at a given time (e.g. a payload grasped mid-run)."""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_ts.errors import InvalidArgument


class SwitchedPlant:
    """A plant that is ``before`` up to ``t_switch`` and ``after`` from then on.

    Exposes what :func:`~robust_ts.simulation.simulate.simulate` and the result analysis
    use: ``robot``, ``nq``, ``nv``, ``acceleration`` and ``external_torque``.
    ``robot`` is ``before.robot``: the post-run ΔA / eigenvalue analysis uses the
    pre-switch inertia (the kinematics are the same), while the simulated motion
    uses ``after`` from ``t_switch`` on.

    Args:
        before: The plant until ``t_switch``.
        after: The plant from ``t_switch`` on (same joints).
        t_switch: Switch time in [s].
    """

    def __init__(self, before: Any, after: Any, t_switch: float) -> None:
        if before.nv != after.nv or before.nq != after.nq:
            raise InvalidArgument("`before` and `after` must have the same nq and nv")
        self.before = before
        self.after = after
        self.t_switch = float(t_switch)

    @property
    def robot(self) -> Any:
        return self.before.robot

    @property
    def nq(self) -> int:
        return self.before.nq

    @property
    def nv(self) -> int:
        return self.before.nv

    def plant_at(self, t: float) -> Any:
        """The active plant at time ``t``."""
        return self.before if t < self.t_switch else self.after

    def external_torque(self, t: float, v: np.ndarray) -> np.ndarray:
        """``F_d q̇ + F_s(q̇) + T_d(t)`` of the active plant."""
        return self.plant_at(t).external_torque(t, v)

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """``q̈`` of the active plant under ``tau``."""
        return self.plant_at(t).acceleration(t, q, v, tau)

    def __repr__(self) -> str:
        return f"SwitchedPlant(t_switch={self.t_switch}, before={self.before!r}, after={self.after!r})"
