r"""An arm's limits, and the joint accelerations that respect them at the next sample.

:class:`JointLimits` holds, per joint,

- the torque box ``τ_min ≤ τ ≤ τ_max`` (the URDF's ``effort``, times ``effort_scale``);
- a torque-rate limit ``|τ_k − τ_{k−1}| ≤ τ̇_max dt`` (none by default; a Franka's is 1000 N·m/s);
- the position limits ``q_min ≤ q ≤ q_max`` and the velocity limit ``|q̇| ≤ q̇_max`` (the URDF's);
- the deceleration ``ā`` the viability constraint assumes the joint can brake with,

and the control period ``dt`` the constraints are stated at. Built from the model
(:meth:`JointLimits.from_model`), with per-joint overrides.

**The joint constraints** (Del Prete, *Joint Position and Velocity Bounds in Discrete-Time Acceleration/Torque
Control of Robot Manipulators*, IEEE Robotics and Automation Letters 3(1):281–288, 2018,
doi:10.1109/LRA.2017.2738321). With the acceleration ``q̈`` held over one period,

.. math::
    q^+ = q + dt\,\dot q + \tfrac12 dt^2 \ddot q, \qquad \dot q^+ = \dot q + dt\,\ddot q ,

each joint's ``q̈`` is bounded so that at the next sample

1. **position**: ``q_min ≤ q⁺ ≤ q_max``;
2. **velocity**: ``|q̇⁺| ≤ q̇_max``;
3. **viability**: the joint can still stop inside its limits braking at ``ā``,
   ``q̇⁺ ≤ sqrt(2ā(q_max − q⁺))`` and ``−q̇⁺ ≤ sqrt(2ā(q⁺ − q_min))``, which solved for ``q̈`` is

   .. math::  \ddot q \le \frac{-(2\dot q + \bar a\,dt) + \sqrt{\bar a\,(\bar a\,dt^2 - 4\,dt\,\dot q
              + 8(q_{max} - q))}}{2\,dt}

   and its mirror image at ``q_min`` (:func:`~robust_ts.kernels.viability.viability_bounds`).

Position bounds alone let a fast joint arrive at its stop unable to brake (the position constraint of the next
sample is met, the one after cannot be); the viability bound is Del Prete's cure, in its continuous-time braking
form applied at the next sample. The three are acceleration bounds ``a_lo ≤ q̈ ≤ a_hi``; the torque-controlled
law meets them through the known dynamics ``M_k q̈ + h_k = τ`` (:mod:`robust_ts.control.constrained`). The
constraints use ``q_min + margin``, ``q_max − margin`` and ``(1 − velocity_margin) q̇_max``: the plant is not
the known model, so the margins take up what ``M_k`` and ``h_k`` mispredict of one period's motion; violations
are counted against the limits themselves (:meth:`JointLimits.violations`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pinocchio as pin

from robust_ts._validate import positive
from robust_ts.errors import InvalidArgument
from robust_ts.kernels.limit_layout import LimitBit, LimitBlocks, LimitField
from robust_ts.kernels.viability import acceleration_bounds
from robust_ts.model.robot import RobotModel

#: A limit per joint: ``None`` (the model's), a number (every joint), ``n`` numbers, or ``{joint: value}`` (a joint
#: name or its index in ``v``) over the model's values.
PerJoint = float | npt.ArrayLike | Mapping[str | int, float] | None

#: The default share of a joint's torque limit the viability constraint assumes it can brake with.
STOP_SHARE = 0.5

#: The largest finite position limit (Pinocchio marks an unlimited joint with ±1.79e308).
_UNLIMITED = 1e30


def _names(model: RobotModel) -> tuple[str, ...]:
    """The name of the joint of each velocity index (1-DoF joints; a joint of several velocities repeats)."""
    m = model.model
    out = [""] * m.nv
    for j in range(1, m.njoints):
        for k in range(m.idx_vs[j], m.idx_vs[j] + m.nvs[j]):
            out[k] = m.names[j]
    return tuple(out)


def _override(base: np.ndarray, value: PerJoint, names: tuple[str, ...], what: str) -> np.ndarray:
    """``base`` with ``value`` applied (see :data:`PerJoint`)."""
    out = base.astype(float).copy()
    if value is None:
        return out
    if isinstance(value, Mapping):
        for key, x in value.items():
            if isinstance(key, str):
                if key not in names:
                    raise InvalidArgument(f"`{what}`: no joint {key!r}; joints: {', '.join(dict.fromkeys(names))}")
                idx = [i for i, name in enumerate(names) if name == key]
            elif isinstance(key, int | np.integer) and 0 <= int(key) < len(names):
                idx = [int(key)]
            else:
                raise InvalidArgument(f"`{what}`: a joint is a name or an index in 0..{len(names) - 1}, got {key!r}")
            out[idx] = float(x)
        return out
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        return np.full(len(names), float(arr))
    if arr.shape != (len(names),):
        raise InvalidArgument(f"`{what}` must be a number, {len(names)} numbers or {{joint: value}}, got {value!r}")
    return arr.copy()


def _limited(x: np.ndarray) -> np.ndarray:
    """``x`` where it is a limit (finite, > 0), else ``inf``."""
    return np.where(np.isfinite(x) & (x > 0), x, np.inf)


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Torque, torque-rate, joint position and velocity limits of an arm, per joint (velocity index order).

    Build it with :meth:`from_model`. Arrays are ``(nv,)``; ``inf`` (``±inf`` for positions) means no limit.

    Attributes:
        names: The joint of each velocity index.
        effort_lower, effort_upper: The torque box [N·m] (or [N] for a prismatic joint).
        rate: ``τ̇_max`` [N·m/s].
        position_lower, position_upper: ``q_min``, ``q_max`` [rad] (±inf where the joint has none, or nq ≠ nv).
        velocity: ``q̇_max`` [rad/s].
        stop_acceleration: ``ā`` [rad/s²] of the viability constraint.
        control_period: ``dt`` [s] the constraints are stated at.
        position_margin: Kept off each position limit by the constraints [rad].
        velocity_margin: Share of ``q̇_max`` kept off by the constraints.
        effort_scale: The factor the model's effort limits were scaled by.
    """

    names: tuple[str, ...]
    effort_lower: np.ndarray
    effort_upper: np.ndarray
    rate: np.ndarray
    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    stop_acceleration: np.ndarray
    control_period: float = 1e-3
    position_margin: float = 0.01
    velocity_margin: float = 0.02
    effort_scale: float = 1.0

    @classmethod
    def from_model(
        cls,
        model: RobotModel,
        *,
        effort_scale: float = 1.0,
        effort: PerJoint = None,
        rate: PerJoint = None,
        lower: PerJoint = None,
        upper: PerJoint = None,
        velocity: PerJoint = None,
        stop_acceleration: PerJoint = None,
        control_period: float = 1e-3,
        position_margin: float = 0.01,
        velocity_margin: float = 0.02,
        q_ref: npt.ArrayLike | None = None,
    ) -> JointLimits:
        r"""The model's URDF limits (``effort``, ``velocity``, ``lower``/``upper``), with overrides.

        Args:
            model: The arm (the controller's known model).
            effort_scale: Factor on the URDF's effort limits (e.g. 0.4 for an arm with 40 % of its torque).
            effort: Torque limits [N·m] instead of the URDF's (:data:`PerJoint`; not scaled by ``effort_scale``);
                the box is symmetric, ``±effort``. A joint with a zero or infinite limit has none.
            rate: ``τ̇_max`` [N·m/s] (:data:`PerJoint`; default none: ``inf``).
            lower, upper: Position limits [rad] instead of the URDF's (``±inf``: none).
            velocity: ``q̇_max`` [rad/s] instead of the URDF's.
            stop_acceleration: ``ā`` [rad/s²] (default ``½ τ_max,i / M_k,ii(q_ref)``: half the joint's torque
                limit on its own inertia; a datasheet's joint acceleration limits are a better choice).
            control_period: ``dt`` [s] of the controller the limits constrain.
            position_margin: [rad] the constraints keep off each position limit (default 0.01 rad).
            velocity_margin: Share of ``q̇_max`` the constraints keep off (default 2 %).
            q_ref: The configuration of the default ``ā`` (default the model's neutral).
        """
        names = _names(model)
        n = model.nv
        m = model.model
        scale = positive(effort_scale, "effort_scale")
        dt = positive(control_period, "control_period")
        margin = positive(position_margin, "position_margin", allow_zero=True)
        v_margin = positive(velocity_margin, "velocity_margin", allow_zero=True)
        if v_margin >= 1.0:
            raise InvalidArgument(f"`velocity_margin` is a share of the velocity limit (< 1), got {velocity_margin!r}")
        urdf_effort = _limited(np.asarray(m.effortLimit, float)) * scale
        tau_max = _limited(_override(urdf_effort, effort, names, "effort"))
        rates = _limited(_override(np.full(n, np.inf), rate, names, "rate"))
        lo = np.full(n, -np.inf)
        hi = np.full(n, np.inf)
        if model.nq == n:  # position limits of 1-DoF joints (a continuous joint's q is (cos, sin): none)
            lo = np.where(np.abs(m.lowerPositionLimit) < _UNLIMITED, m.lowerPositionLimit, -np.inf).astype(float)
            hi = np.where(np.abs(m.upperPositionLimit) < _UNLIMITED, m.upperPositionLimit, np.inf).astype(float)
            bad = ~(lo < hi)
            lo[bad], hi[bad] = -np.inf, np.inf
        lo = _override(lo, lower, names, "lower")
        hi = _override(hi, upper, names, "upper")
        if np.any(lo + 2 * margin >= hi):
            j = int(np.argmax(lo + 2 * margin >= hi))
            raise InvalidArgument(f"joint {names[j]!r}: lower {lo[j]:g} + 2 × margin {margin:g} ≥ upper {hi[j]:g}")
        vmax = _limited(_override(np.asarray(m.velocityLimit, float), velocity, names, "velocity"))
        if stop_acceleration is None or isinstance(stop_acceleration, Mapping):
            q = pin.neutral(m) if q_ref is None else np.asarray(q_ref, float)
            M = pin.crba(m, m.createData(), q)
            base = np.where(np.isfinite(tau_max), STOP_SHARE * tau_max / np.diag(M), 50.0)
            a_stop = _override(base, stop_acceleration, names, "stop_acceleration")
        else:
            a_stop = _override(np.zeros(n), stop_acceleration, names, "stop_acceleration")
        if not np.all((a_stop > 0) & np.isfinite(a_stop)):
            raise InvalidArgument(f"`stop_acceleration` must be positive and finite, got {a_stop}")
        return cls(names=names, effort_lower=-tau_max, effort_upper=tau_max, rate=rates, position_lower=lo,
                   position_upper=hi, velocity=vmax, stop_acceleration=a_stop, control_period=dt,
                   position_margin=margin, velocity_margin=v_margin, effort_scale=scale)  # fmt: skip

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> JointLimits:
        """The limits :meth:`as_dict` wrote (``None``: no limit)."""

        def arr(key: str, missing: float) -> np.ndarray:
            return np.array([missing if x is None else float(x) for x in d[key]], float)

        return cls(names=tuple(d["joints"]), effort_lower=arr("effort_lower", -np.inf),
                   effort_upper=arr("effort_upper", np.inf), rate=arr("rate", np.inf),
                   position_lower=arr("position_lower", -np.inf), position_upper=arr("position_upper", np.inf),
                   velocity=arr("velocity", np.inf), stop_acceleration=arr("stop_acceleration", np.nan),
                   control_period=float(d["control_period"]), position_margin=float(d["position_margin"]),
                   velocity_margin=float(d["velocity_margin"]), effort_scale=float(d["effort_scale"]))  # fmt: skip

    # ------------------------------------------------------------------ views
    @property
    def n(self) -> int:
        """Joints (velocity indices)."""
        return len(self.names)

    @property
    def has_rate(self) -> bool:
        """Whether a torque-rate limit is set on some joint."""
        return bool(np.any(np.isfinite(self.rate)))

    def with_control_period(self, dt: float) -> JointLimits:
        """The same limits stated at another control period."""
        from dataclasses import replace

        return replace(self, control_period=positive(dt, "control_period"))

    def as_dict(self) -> dict[str, Any]:
        """The limits as JSON-ready lists (``None`` for no limit)."""

        def listed(x: np.ndarray) -> list[float | None]:
            return [float(v) if np.isfinite(v) else None for v in x]

        return {
            "joints": list(self.names), "effort_lower": listed(self.effort_lower),
            "effort_upper": listed(self.effort_upper), "rate": listed(self.rate),
            "position_lower": listed(self.position_lower), "position_upper": listed(self.position_upper),
            "velocity": listed(self.velocity), "stop_acceleration": listed(self.stop_acceleration),
            "control_period": self.control_period, "position_margin": self.position_margin,
            "velocity_margin": self.velocity_margin, "effort_scale": self.effort_scale,
        }  # fmt: skip

    # ------------------------------------------------------------- the math
    def pack(self, blocks: LimitBlocks) -> None:
        """Write the constraints (margins applied) and the period into the constants of a limits block
        (:class:`~robust_ts.kernels.limit_layout.LimitBlocks` of ``n`` joints)."""
        margin = self.position_margin
        rows = {
            LimitField.TAU_LO: self.effort_lower, LimitField.TAU_HI: self.effort_upper,
            LimitField.RATE: self.rate * self.control_period,
            LimitField.Q_LO: self.position_lower + margin, LimitField.Q_HI: self.position_upper - margin,
            LimitField.V_MAX: self.velocity * (1.0 - self.velocity_margin), LimitField.A_STOP: self.stop_acceleration,
        }  # fmt: skip
        for field, values in rows.items():
            blocks.field(field)[:] = values
        blocks.field(LimitField.DT)[0] = self.control_period
        blocks.field(LimitField.T_PREV)[0] = -np.inf

    def acceleration_bounds(self, q: npt.ArrayLike, v: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """``(a_lo, a_hi)``: the bounds on ``q̈`` that the position, velocity and viability constraints give at
        ``(q, v)`` (the module docstring; margins applied). ``q`` holds one coordinate per joint here."""
        blocks = LimitBlocks(self.n, fill=np.nan)
        self.pack(blocks)
        q, v = (np.ascontiguousarray(x, dtype=float) for x in (q, v))
        acceleration_bounds(blocks.block, blocks.int_block, q, v)
        return blocks.field(LimitField.A_LO).copy(), blocks.field(LimitField.A_HI).copy()

    def violations(self, t: np.ndarray, q: np.ndarray, v: np.ndarray, tau: np.ndarray, *,
                   rtol: float = 1e-9) -> dict[str, int]:  # fmt: skip
        """Samples (rows) that break each limit: ``torque_limit_violations`` (``|τ|`` past the box by more than
        ``rtol`` relative), ``torque_rate_violations`` (``|τ_k − τ_{k−1}| > τ̇_max (t_k − t_{k−1})``, likewise),
        ``joint_position_limit_violations`` (``q`` outside ``[q_min, q_max]``) and
        ``joint_velocity_limit_violations`` (``|q̇| > q̇_max``), against the limits themselves (no margins)."""
        t, q, v, tau = (np.asarray(x, float) for x in (t, q, v, tau))
        slack = rtol * np.maximum(np.abs(self.effort_upper), 1.0)
        torque = np.any((tau > self.effort_upper + slack) | (tau < self.effort_lower - slack), axis=1)
        rate = np.zeros(len(t), bool)
        if self.has_rate and len(t) > 1:
            dt = np.diff(t)[:, None]
            allowed = self.rate * dt
            rate[1:] = np.any(np.abs(np.diff(tau, axis=0)) > allowed * (1 + rtol) + rtol, axis=1) & (dt[:, 0] > 0)
        position = np.zeros(len(t), bool)
        if q.shape[1] == self.n:
            position = np.any((q < self.position_lower) | (q > self.position_upper), axis=1)
        velocity = np.any(np.abs(v) > self.velocity, axis=1)
        return {
            "torque_limit_violations": int(np.count_nonzero(torque)),
            "torque_rate_violations": int(np.count_nonzero(rate)),
            "joint_position_limit_violations": int(np.count_nonzero(position)),
            "joint_velocity_limit_violations": int(np.count_nonzero(velocity)),
        }

    def closest_approach(self, q: np.ndarray) -> tuple[int, float]:
        """The joint that came closest to a position limit over the rows of ``q``, and how close [rad] (negative:
        past it)."""
        q = np.asarray(q, float)
        gap = np.minimum(q - self.position_lower, self.position_upper - q)
        worst = np.min(gap, axis=0)
        j = int(np.argmin(worst))
        return j, float(worst[j])

    def __repr__(self) -> str:
        rate = f", rate={self.rate.max():g}" if self.has_rate else ""
        return f"JointLimits({self.n} joints, effort_scale={self.effort_scale:g}{rate}, dt={self.control_period:g})"


def describe_bits(bits: int) -> list[str]:
    """The names of the :class:`~robust_ts.kernels.limit_layout.LimitBit` bits set in ``bits`` (lower case)."""
    return [b.name.lower() for b in LimitBit if int(bits) & int(b)]


__all__ = ["JointLimits", "LimitBit", "PerJoint", "describe_bits"]
