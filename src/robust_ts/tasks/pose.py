"""SE(3) pose tasks: position rows and the ``log3`` orientation error with its exact derivatives."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from robust_ts._validate import positive
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.tasks import pose_state
from robust_ts.model.robot import Terms
from robust_ts.tasks.base import AxesTask, TaskState, check_vectors

_POSE_ROWS = {"x": 0, "y": 1, "z": 2, "rx": 3, "ry": 4, "rz": 5}


#: Named row selections of :class:`PoseTask`.
POSE_AXES_PRESETS: dict[str, tuple[str, ...]] = {
    "position": ("x", "y", "z"),
    "position+yaw": ("x", "y", "z", "rz"),
    "full": ("x", "y", "z", "rx", "ry", "rz"),
}


class PoseTask(AxesTask):
    r"""Position and orientation (SE(3)) of a frame, on chosen rows.

    The reference is ``(X_d, ν_d, a_d)``: an ``SE3`` pose, its twist
    ``ν_d = [ṗ_d; ω_d]`` and ``a_d = [p̈_d; ω̇_d]``, all world-aligned
    (``ω_d`` is the angular velocity in the world frame).

    **Error.** Position ``e_p = p_d − p``; orientation, with the world-frame
    rotation error ``R_e = R_d Rᵀ``,

    .. math::  e_R = L\,\log_3(R_d R^\top)

    (``L`` = ``rotation_scale`` in [m], so that all rows have length units and
    ``J M⁻¹ Jᵀ`` is well conditioned; ``L = 1`` gives radians).

    **Exact first derivative.** ``Ṙ = [ω]R``, ``Ṙ_d = [ω_d]R_d`` give
    ``Ṙ_e = R_e [w_e]`` with the *body* angular velocity of ``R_e``

    .. math::  w_e = R_e^\top \omega_d - \omega ,

    and ``J_log`` (Pinocchio's ``Jlog3``) is the derivative of ``log3`` along a
    body velocity, so

    .. math::  \dot e_R = L\,J_{\log}(R_e)\,(R_e^\top\omega_d - J_\omega \dot q),
               \qquad J_x^{R} = L\,J_{\log}(R_e)\,J_\omega .

    **Exact second derivative.** With ``ω̇ = J_ω q̈ + (J̇q̇)_ω`` and
    ``d/dt R_eᵀ = −[w_e] R_eᵀ``:

    .. math::  \dot w_e = R_e^\top\dot\omega_d - w_e\times(R_e^\top\omega_d) - (\dot J\dot q)_\omega - J_\omega\ddot q

    .. math::  \ddot e_R = L\,\big[H_{\log}(R_e, w_e)\,w_e + J_{\log}(R_e)\,(\dot w_e + J_\omega \ddot q)\big]
               - J_x^{R}\ddot q

    where ``H_log(R_e, w_e) = d/dt J_log(R_e(t))`` (Pinocchio's ``Hlog3``).
    The first bracket is the ``drift``; ``ë = drift − J_x q̈`` exactly.

    ``J_log(θ) = I + ½[θ] + c(‖θ‖)[θ]²`` and its derivative are evaluated in
    closed form (:mod:`robust_ts.kernels.so3`, with series where ``c`` would
    cancel): accurate to round-off at every angle, where ``pin.Jlog3`` and
    ``pin.Hlog3`` lose digits for errors of about 1e-4 … 2e-3 rad (``Hlog3``
    ~4e-4 relative at 1e-3 rad). :meth:`state` is the control step's own
    compiled kernel (:func:`~robust_ts.kernels.tasks.pose_state`).

    Args:
        axes: Rows to track: a preset (``"position"``, ``"position+yaw"``,
            ``"full"``) or a sequence of ``"x", "y", "z", "rx", "ry", "rz"``
            (``"rz"`` is the world-z component of ``log3(R_d Rᵀ)``: the yaw
            error when roll and pitch are on target).
        frame: Frame name; ``None`` means the model's end effector.
        rotation_scale: ``L`` in [m] (> 0). It sets the relative weight of
            orientation and position rows, hence the conditioning of
            ``J M⁻¹ Jᵀ`` and the controller's σ monitor (a mixed-unit task with
            ``L = 1`` can look "near singular" at a regular pose; ``L`` ≈ 0.2–0.3 m
            suits arms of about 1 m reach). Results report orientation errors
            in [rad] whatever ``L`` is (:func:`~robust_ts.analysis.metrics.task_errors`).
    """

    def __init__(
        self, axes: str | Sequence[str] = "full", frame: str | None = None, *, rotation_scale: float = 1.0
    ) -> None:
        if isinstance(axes, str):
            if axes not in POSE_AXES_PRESETS:
                raise InvalidArgument(
                    f"`axes` must be one of {sorted(POSE_AXES_PRESETS)} or a sequence of "
                    f"{list(_POSE_ROWS)}, got {axes!r}"
                )
            names = POSE_AXES_PRESETS[axes]
        else:
            names = tuple(axes)
        if not names or any(a not in _POSE_ROWS for a in names) or len(set(names)) != len(names):
            raise InvalidArgument(f"`axes` must be distinct names of {list(_POSE_ROWS)}, got {axes!r}")
        super().__init__(tuple(names), [_POSE_ROWS[a] for a in names], frame)
        self.rotation_scale = positive(rotation_scale, "rotation_scale")

    @property
    def position_rows(self) -> np.ndarray:
        return np.nonzero(self.rows < 3)[0]

    @property
    def rotation_rows(self) -> np.ndarray:
        return np.nonzero(self.rows >= 3)[0]

    def check_reference(self, sample: tuple) -> None:
        """``x_d`` must be a ``pin.SE3``, ``ẋ_d`` and ``ẍ_d`` finite 6-vectors ``[linear; angular]``."""
        check_vectors(self, sample, (0, 6, 6), "a 6-D twist [linear; angular]")
        if not isinstance(sample[0], pin.SE3):
            raise InvalidArgument(
                f"{self!r} needs a reference returning a pinocchio.SE3 pose (e.g. PoseWaypoints, PoseFigureEight), "
                f"got x_d of type {type(sample[0]).__name__}"
            )

    def coordinates(self, terms: Terms) -> np.ndarray:
        """``[p; L·log3(R)]`` on the chosen rows (the rotation vector is for plots only)."""
        pose = terms.pose
        x6 = np.concatenate((pose.translation, self.rotation_scale * pin.log3(pose.rotation)))
        return x6[self.rows]

    def state(self, terms: Terms, v: np.ndarray, reference: tuple) -> TaskState:
        """``e, ė, J, drift`` (see the class docstring) and ``x, x_d`` on the task's rows, by the compiled kernel."""
        X_d, nu_d, a_d = reference
        if not isinstance(X_d, pin.SE3):
            raise InvalidArgument(
                f"PoseTask needs a reference returning a pinocchio.SE3 pose, got {type(X_d).__name__}"
            )
        nu_d, a_d = np.asarray(nu_d, dtype=float), np.asarray(a_d, dtype=float)
        if nu_d.shape != (6,) or a_d.shape != (6,):
            raise InvalidArgument(f"PoseTask needs a 6-D twist and acceleration, got shapes {nu_d.shape}, {a_d.shape}")
        J6, dJv = np.ascontiguousarray(terms.J, dtype=float), np.ascontiguousarray(terms.dJv, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        if v.ndim != 1 or J6.shape != (6, v.shape[0]) or dJv.shape != (6,):
            raise InvalidArgument(f"PoseTask needs a 6 × nv frame Jacobian and nv velocities, got J of shape "
                                  f"{J6.shape} and v of shape {v.shape}")  # fmt: skip
        pose = terms.pose
        e, de, J, drift, x, x_des = pose_state(
            J6, dJv, pose.translation, pose.rotation, self._rows, X_d.translation, X_d.rotation, nu_d, a_d, v,
            self.rotation_scale,
        )  # fmt: skip
        return TaskState(x=x, e=e, de=de, J=J, drift=drift, x_des=x_des)

    def __repr__(self) -> str:
        return f"PoseTask(axes={self.axes!r}, frame={self.frame!r}, rotation_scale={self.rotation_scale})"
