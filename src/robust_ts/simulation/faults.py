r"""Faults a real robot loop suffers, as wrappers around a controller or a plant.

The simulator is not changed: a fault is a small frozen description (its size)
and :func:`apply_faults` turns a list of them into a
:class:`FaultyController` (wrapping the scenario's controller) and, for a
payload change, a :class:`SwitchedPlant` (wrapping its plant).

Controller faults act per *control period* ``dt`` (the scenario's
``control_period``; for a continuous-time scenario the noise, latency and
missed-cycle faults need ``period=`` given to :func:`apply_faults`), in this
order, on the measured state and on the torque:

1. :class:`Latency` — the controller sees ``(q, v)`` of ``d`` periods ago,
   ``(q, v)(t_k − d·dt)`` (a ring buffer; before ``d`` samples exist the
   oldest one is used).
2. :class:`EncoderNoise` — ``q̃ = q + n_q``, ``ṽ = v + n_v`` with
   ``n ~ N(0, σ²)`` per joint, drawn once per period.
3. :class:`TaskNoise` — a task-space sensor error of size ``σ`` [m]:
   ``q̃ = q + J⁺ n_x``, ``n_x ~ N(0, σ² I_m)`` with ``J`` the known model's
   task Jacobian at ``q``, so the *measured* task position is off by
   ``J J⁺ n_x = n_x`` to first order (exact for a linear map).
4. :class:`MissedCycles` — with probability ``p`` a period's torque is not
   computed and the previous torque is held (the first period always runs).
5. :class:`TorqueSaturation` — ``τ`` is clipped to ``±τ_max``.

:class:`PayloadChange` switches the plant to a copy with an extra point mass at
the end effector at ``t_c``.

All randomness is drawn when the fault is applied, from the generator passed
to :func:`apply_faults` (a sweep passes one per sample), into arrays indexed by
the period number: a run is the same whatever order the simulator evaluates
the controller in.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt

from robust_ts._validate import positive, vector
from robust_ts.contracts import SteppedController, TaskSpaceController
from robust_ts.errors import InvalidArgument
from robust_ts.plants.pinocchio import Plant
from robust_ts.plants.switched import SwitchedPlant
from robust_ts.uncertainty.perturbation import Payload, Perturbation

__all__ = [
    "EncoderNoise",
    "Fault",
    "FaultyController",
    "Latency",
    "MissedCycles",
    "PayloadChange",
    "SwitchedPlant",
    "TaskNoise",
    "TorqueSaturation",
    "apply_faults",
    "parse_faults",
]


class Fault:
    """Base of the fault descriptions (frozen dataclasses, picklable)."""

    #: Short name used in sweep tables and on the command line.
    key: str = ""

    @property
    def size(self) -> float:
        """The fault's size as one number (for tables)."""
        raise NotImplementedError


@dataclass(frozen=True)
class EncoderNoise(Fault):
    """Gaussian joint encoder noise, redrawn every control period.

    Attributes:
        std: Standard deviation on ``q`` in [rad].
        velocity_std: Standard deviation on ``v`` in [rad/s] (default 0).
    """

    std: float
    velocity_std: float = 0.0
    key = "encoder_noise"

    def __post_init__(self) -> None:
        positive(self.std, "EncoderNoise.std", allow_zero=True)
        positive(self.velocity_std, "EncoderNoise.velocity_std", allow_zero=True)

    @property
    def size(self) -> float:
        return self.std


@dataclass(frozen=True)
class TaskNoise(Fault):
    """Task-space sensor noise of standard deviation ``std`` [m] per task coordinate.

    Applied as a joint offset ``J⁺ n_x`` (see the module docstring).

    Attributes:
        std: Standard deviation in task units ([m] for position tasks).
    """

    std: float
    key = "task_noise"

    def __post_init__(self) -> None:
        positive(self.std, "TaskNoise.std", allow_zero=True)

    @property
    def size(self) -> float:
        return self.std


@dataclass(frozen=True)
class Latency(Fault):
    """Measurement latency: the controller sees the state of ``periods`` control periods ago.

    Attributes:
        periods: ``d ≥ 0``, in control periods.
    """

    periods: int
    key = "latency"

    def __post_init__(self) -> None:
        if int(self.periods) != self.periods or self.periods < 0:
            raise InvalidArgument(f"`Latency.periods` must be a non-negative integer, got {self.periods!r}")

    @property
    def size(self) -> float:
        return float(self.periods)


@dataclass(frozen=True)
class MissedCycles(Fault):
    """Each control cycle is missed with probability ``probability``; the last torque is then held.

    Attributes:
        probability: ``p ∈ [0, 1)``.
    """

    probability: float
    key = "missed_cycles"

    def __post_init__(self) -> None:
        if not (0.0 <= float(self.probability) < 1.0):
            raise InvalidArgument(f"`MissedCycles.probability` must be in [0, 1), got {self.probability!r}")

    @property
    def size(self) -> float:
        return float(self.probability)


@dataclass(frozen=True)
class TorqueSaturation(Fault):
    """Actuator limits: ``τ_i`` clipped to ``[−limit_i, limit_i]``.

    Attributes:
        limit: ``τ_max`` in [N·m], a scalar or one per joint.
    """

    limit: float | tuple[float, ...]
    key = "saturation"

    def __post_init__(self) -> None:
        lim = np.atleast_1d(np.asarray(self.limit, dtype=float))
        if lim.ndim != 1 or not np.all(np.isfinite(lim)) or np.any(lim <= 0):
            raise InvalidArgument(f"`TorqueSaturation.limit` must be positive and finite, got {self.limit!r}")

    @property
    def size(self) -> float:
        return float(np.min(np.atleast_1d(self.limit)))

    def limits(self, nv: int) -> np.ndarray:
        """``τ_max`` per joint. ``(nv,)``"""
        lim = np.atleast_1d(np.asarray(self.limit, dtype=float))
        if lim.size == 1:
            return np.full(nv, float(lim[0]))
        return vector(lim, nv, "TorqueSaturation.limit")


@dataclass(frozen=True)
class PayloadChange(Fault):
    """A point mass grasped (rigidly attached to the end effector) at time ``time``.

    Attributes:
        time: Switch time ``t_c`` in [s].
        mass: Payload mass in [kg].
        offset: Its position in the end-effector frame in [m].
    """

    time: float
    mass: float
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    key = "payload_change"

    def __post_init__(self) -> None:
        positive(self.time, "PayloadChange.time", allow_zero=True)
        positive(self.mass, "PayloadChange.mass", allow_zero=True)
        vector(self.offset, 3, "PayloadChange.offset")

    @property
    def size(self) -> float:
        return float(self.mass)


# ---------------------------------------------------------------- wrappers


def _with_payload(plant: Plant, change: PayloadChange) -> Plant:
    """A copy of ``plant`` holding the payload (same friction and disturbance)."""
    offset = (float(change.offset[0]), float(change.offset[1]), float(change.offset[2]))
    robot = Perturbation(payload=Payload(change.mass, offset)).apply(plant.robot)
    return plant.with_robot(robot)


class FaultyController:
    """A controller ``(t, q, v) -> τ`` seen through measurement and actuation faults.

    Forwards ``task``, ``reference``, ``model``, ``K``, ``alpha``, ``epsilon``,
    ``frame``, ``rho``, ``phi``, ``bounds``, ``robust`` and ``last`` of the wrapped
    controller, so a :class:`~robust_ts.simulation.result.Result` is analysed as usual (with
    the true state and the applied, faulty torque).

    Args:
        controller: The wrapped controller.
        period: The control period ``dt`` in [s] the faults are clocked by.
        duration: Longest time the wrapper is used for in [s] (sizes the noise arrays).
        latency: Delay ``d`` in periods.
        encoder_std, velocity_std: Encoder noise in [rad], [rad/s].
        task_std: Task-space sensor noise in task units.
        missed_probability: Probability of a missed cycle.
        torque_limit: ``τ_max`` per joint, or ``None``.
        rng: The generator every random draw comes from.
        nv: Joint velocities of the arm (default: from the controller's model).

    Attributes:
        missed: ``missed[k]``: whether period ``k`` is missed.
        measured: The last ``(t, q, v)`` handed to the wrapped controller.
    """

    _FORWARD = (
        "task",
        "reference",
        "model",
        "K",
        "alpha",
        "epsilon",
        "frame",
        "rho",
        "phi",
        "bounds",
        "robust",
        "task_metric",
    )

    def __init__(
        self,
        controller: Any,
        period: float,
        duration: float,
        *,
        latency: int = 0,
        encoder_std: float = 0.0,
        velocity_std: float = 0.0,
        task_std: float = 0.0,
        missed_probability: float = 0.0,
        torque_limit: npt.ArrayLike | None = None,
        rng: np.random.Generator | None = None,
        nv: int | None = None,
    ) -> None:
        self.controller = controller
        self._compute = controller.compute if isinstance(controller, SteppedController) else controller
        self.period = positive(period, "period")
        duration = positive(duration, "duration")
        self.latency = int(latency)
        rng = rng if rng is not None else np.random.default_rng()
        space = controller if isinstance(controller, TaskSpaceController) else None
        model = space.model if space is not None else None
        nv = nv if nv is not None else (model.nv if model is not None else None)
        n_periods = int(np.ceil(duration / self.period + 1e-9)) + 2
        self._q_noise: np.ndarray | None = None
        self._v_noise: np.ndarray | None = None
        self._x_noise: np.ndarray | None = None
        if encoder_std > 0 or velocity_std > 0:
            if nv is None:
                raise InvalidArgument("encoder noise needs `nv` (or a task-space controller, whose model gives it)")
            self._q_noise = rng.normal(0.0, 1.0, (n_periods, nv)) * encoder_std
            self._v_noise = rng.normal(0.0, 1.0, (n_periods, nv)) * velocity_std
        if task_std > 0:
            if space is None or model is None:
                raise InvalidArgument("task noise needs a task-space controller (its `task`, `frame` and `model`)")
            self._x_noise = rng.normal(0.0, 1.0, (n_periods, space.task.m)) * task_std
            self._fid = model.frame_id(space.frame)
        self.missed = np.zeros(n_periods, dtype=bool)
        if missed_probability > 0:
            self.missed = rng.random(n_periods) < missed_probability
            self.missed[0] = False
        self.torque_limit = None if torque_limit is None else np.asarray(torque_limit, dtype=float)
        self._buffer: deque[tuple[int, np.ndarray, np.ndarray]] = deque(maxlen=self.latency + 1)
        self._k_last: int | None = None
        self._held = False
        self._tau: np.ndarray | None = None
        self.measured: tuple[float, np.ndarray, np.ndarray] | None = None

    def __getattr__(self, name: str) -> Any:
        inner = self.__dict__.get("controller")
        if inner is not None and (name in FaultyController._FORWARD or name == "last"):
            return getattr(inner, name)
        raise AttributeError(name)

    def _index(self, t: float) -> int:
        return int(np.floor(t / self.period + 1e-6))

    def _task_offset(self, q: np.ndarray, v: np.ndarray, k: int) -> np.ndarray:
        model, task = self.controller.model, self.controller.task
        terms = model._terms(q, v, self._fid)
        J = task.state(terms, v, self.controller.reference(k * self.period)).J
        noise = self._x_noise
        if noise is None:  # only called with task noise on
            return np.zeros_like(q)
        return np.linalg.pinv(J) @ noise[min(k, len(noise) - 1)]

    def measure(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state the controller sees at ``t`` (latency, then noise)."""
        k = self._index(t)
        if not self._buffer or self._buffer[-1][0] != k:
            self._buffer.append((k, np.array(q, dtype=float), np.array(v, dtype=float)))
        _, qm, vm = self._buffer[0]
        if self._q_noise is not None and self._v_noise is not None:
            i = min(k, len(self._q_noise) - 1)
            qm, vm = qm + self._q_noise[i], vm + self._v_noise[i]
        if self._x_noise is not None:
            qm = qm + self._task_offset(qm, vm, k)
        return qm, vm

    def compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The applied torque at ``t``: measured state → wrapped controller (or held) → clip."""
        k = self._index(t)
        qm, vm = self.measure(t, q, v)
        if k != self._k_last:  # a new control period: compute, unless this cycle is missed
            self._k_last = k
            self._held = self._tau is not None and bool(self.missed[min(k, len(self.missed) - 1)])
        if not self._held:  # (several calls in one period only happen in continuous time)
            self._tau = np.asarray(self._compute(t, qm, vm), dtype=float)
            self.measured = (t, qm, vm)
        tau: np.ndarray = self._tau  # type: ignore[assignment]  # set on the first call
        if self.torque_limit is not None:
            tau = np.clip(tau, -self.torque_limit, self.torque_limit)
        return tau

    def __call__(self, t: float, q: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        return self.compute(float(t), np.asarray(q, dtype=float), np.asarray(v, dtype=float))

    def __repr__(self) -> str:
        return (
            f"FaultyController({self.controller!r}, period={self.period}, latency={self.latency}, "
            f"torque_limit={self.torque_limit})"
        )


def apply_faults(
    scenario: Any, faults: Sequence[Fault] | None, rng: np.random.Generator, *, period: float | None = None
) -> Any:
    """The scenario with its controller and plant wrapped by ``faults``.

    Args:
        scenario: A :class:`~robust_ts.scenarios.Scenario`.
        faults: Fault descriptions (at most one of each kind); ``None`` or empty
            returns ``scenario`` unchanged.
        rng: Generator for every random draw of the faults.
        period: Clock of the controller faults in [s]; default the scenario's
            ``control_period`` (needed for a continuous-time scenario with noise,
            latency or missed cycles).

    Returns:
        A new scenario (the input is not changed).
    """
    faults = list(faults or [])
    if not faults:
        return scenario
    kinds: dict[type, Fault] = {}
    for f in faults:
        if not isinstance(f, Fault):
            raise InvalidArgument(f"`faults` must hold Fault objects, got {type(f).__name__}")
        if type(f) in kinds:
            raise InvalidArgument(f"`faults` holds two {type(f).__name__}")
        kinds[type(f)] = f
    plant = scenario.plant
    change = kinds.get(PayloadChange)
    if isinstance(change, PayloadChange):
        plant = SwitchedPlant(plant, _with_payload(plant, change), change.time)
    ctrl_kinds = [k for k in kinds if k is not PayloadChange]
    controller = scenario.controller
    if ctrl_kinds:
        clocked = [k for k in ctrl_kinds if k is not TorqueSaturation]
        dt = period if period is not None else scenario.control_period
        if dt is None:
            if clocked:
                names = ", ".join(k.__name__ for k in clocked)
                raise InvalidArgument(
                    f"`faults` {names} need a control period: the scenario is continuous-time; "
                    "build it with control_period=DT or pass period=DT"
                )
            dt = scenario.duration  # saturation only: no clock needed
        enc = kinds.get(EncoderNoise)
        sat = kinds.get(TorqueSaturation)
        controller = FaultyController(
            controller,
            dt,
            scenario.duration,
            latency=kinds[Latency].periods if Latency in kinds else 0,  # type: ignore[attr-defined]
            encoder_std=enc.std if enc else 0.0,  # type: ignore[attr-defined]
            velocity_std=enc.velocity_std if enc else 0.0,  # type: ignore[attr-defined]
            task_std=kinds[TaskNoise].std if TaskNoise in kinds else 0.0,  # type: ignore[attr-defined]
            missed_probability=kinds[MissedCycles].probability if MissedCycles in kinds else 0.0,  # type: ignore[attr-defined]
            torque_limit=sat.limits(plant.nv) if sat else None,  # type: ignore[attr-defined]
            rng=rng,
            nv=plant.nv,
        )
    return replace(scenario, plant=plant, controller=controller)


_PARSERS: dict[str, Callable[[str], Fault]] = {
    "latency": lambda s: Latency(int(s)),
    "noise": lambda s: EncoderNoise(float(s)),
    "encoder_noise": lambda s: EncoderNoise(float(s)),
    "task_noise": lambda s: TaskNoise(float(s)),
    "missed": lambda s: MissedCycles(float(s)),
    "missed_cycles": lambda s: MissedCycles(float(s)),
    "saturation": lambda s: TorqueSaturation(float(s)),
    "payload": lambda s: PayloadChange(float(s.split("@")[1]) if "@" in s else 0.0, float(s.split("@")[0])),
}


def parse_faults(text: str | None) -> list[Fault]:
    """Faults from a command-line string such as ``"latency=2,noise=1e-3,missed=0.05,saturation=80,payload=2@5"``.

    Keys: ``latency`` (periods), ``noise`` / ``encoder_noise`` (rad),
    ``task_noise`` (m), ``missed`` / ``missed_cycles`` (probability),
    ``saturation`` (N·m), ``payload`` (``MASS@TIME``, kg at s).
    """
    if not text:
        return []
    out: list[Fault] = []
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        key, sep, value = item.partition("=")
        key = key.strip().lower()
        if not sep or key not in _PARSERS:
            keys = ", ".join(_PARSERS)
            raise InvalidArgument(f"`faults`: cannot read {item!r}; use KEY=VALUE with KEY one of {keys}")
        try:
            out.append(_PARSERS[key](value.strip()))
        except (ValueError, IndexError) as exc:
            raise InvalidArgument(f"`faults`: bad value in {item!r}: {exc}") from exc
    return out
