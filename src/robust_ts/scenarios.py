"""Ready-made closed-loop cases: a plant, a controller, an initial state and a duration."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from robust_ts.bounds import DerivedRho, MassIntervalBounds, PolynomialBound
from robust_ts.control.robust import ExponentialDecay, RobustTaskSpaceController
from robust_ts.model import RobotModel, bundled_urdf
from robust_ts.simulate import Controller, simulate
from robust_ts.tasks import PositionTask
from robust_ts.trajectories import Circle
from robust_ts.uncertainty import Friction, Perturbation, Plant, SplitModel, UncertaintySet


@dataclass
class Scenario:
    """Everything :func:`~robust_ts.simulate.simulate` needs, with a name.

    Attributes:
        name: Label for reports.
        plant: The true robot.
        controller: The controller under test.
        q0, v0: Initial state.
        duration: Simulated time in [s].
        control_period: ``None`` (continuous time) or the ZOH period in [s].
        split: The split model the plant and the controller's model came from.
        settings: The keyword values the scenario was built with.
    """

    name: str
    plant: Plant
    controller: Controller
    q0: np.ndarray
    v0: np.ndarray
    duration: float
    control_period: float | None = None
    split: SplitModel | None = None
    settings: dict[str, Any] = field(default_factory=dict)

    def run(self, **kwargs: Any) -> Any:
        """Simulate the scenario; keywords go to :func:`~robust_ts.simulate.simulate`."""
        kwargs.setdefault("control_period", self.control_period)
        return simulate(self.plant, self.controller, self.q0, self.v0, self.duration, **kwargs)

    def with_controller(self, controller: Controller, name: str | None = None) -> Scenario:
        """The same case with another controller (e.g. a baseline)."""
        return replace(self, controller=controller, name=name or self.name)


def paper_two_link(
    *,
    known_mass_factor: float = 0.75,
    viscous: float = 2.0,
    coulomb: float = 1.0,
    disturbance: float = 5.0,
    mass_interval: tuple[float, float] = (0.5, 1.5),
    K: float = 1.0,
    alpha: float = 0.3,
    epsilon: float = 30.0,
    phi: Any = None,
    rho: Any = None,
    robust: bool = True,
    center: tuple[float, float] = (1.2, 0.4),
    radius: float = 0.3,
    omega: float = 1.0,
    duration: float = 10.0,
    control_period: float | None = None,
    known_dynamics: bool = True,
    plant: Plant | None = None,
    start_offset: tuple[float, float] = (0.0, 0.0),
    controller_period: float | None = None,
) -> Scenario:
    """The case study of the paper (Table 1, Eq. 54–55) on the bundled two-link arm.

    The true plant is Table 1 (l = 1 m, m = 10 kg and 5 kg) with F_d = 2,
    F_s = 1 and T_d = 5 on both joints; the controller knows both masses at
    ``known_mass_factor`` of the truth and no friction or disturbance. The
    eigenvalue bounds come from the mass-factor interval ``mass_interval``
    relative to the known model (it holds the truth, 1/0.75). Gains K = 1,
    α = 0.3, ε = 30, φ = e^{−0.2t}, ρ = 300 + 65(‖Z‖ + ‖Z‖²); ``robust=False``
    sets ρ = 0 (the computed-torque baseline); ``rho="derived"`` uses
    :class:`~robust_ts.bounds.DerivedRho` from :func:`paper_uncertainty`. The
    reference is a circle in the x–z plane; the arm starts at rest, elbow-up, at
    the circle's first point (shifted by ``start_offset`` [m]).

    ``plant`` replaces the true plant (e.g. one sampled from
    :func:`paper_uncertainty`); ``controller_period`` builds the controller with
    the boundary-layer floor for that period (see :mod:`robust_ts.sampling`).
    """
    robot = RobotModel.from_urdf(bundled_urdf("two_link_elbow"), ee_frame="tool", gravity=(0.0, 0.0, -9.8))
    split = SplitModel(
        robot,
        known=Perturbation(mass_scale=known_mass_factor),
        friction=Friction(viscous=viscous, coulomb=coulomb),
        disturbance=disturbance,
    )
    reference = Circle(center, radius, omega)
    task = PositionTask("xz")
    if not robust:
        rho_fn: Any = 0.0
    elif rho is None:
        rho_fn = PolynomialBound(300.0, 65.0, 65.0)
    elif isinstance(rho, str) and rho == "derived":
        rho_fn = DerivedRho(split.known, paper_uncertainty(mass_interval, viscous, coulomb, disturbance))
    else:
        rho_fn = rho
    controller = RobustTaskSpaceController(
        split.known,
        task,
        reference,
        K=K,
        alpha=alpha,
        epsilon=epsilon,
        phi=phi if phi is not None else ExponentialDecay(1.0, 0.2),
        rho=rho_fn,
        bounds=MassIntervalBounds(*mass_interval),
        known_dynamics=known_dynamics,
        control_period=controller_period,
    )
    x0 = reference(0.0)[0] + np.asarray(start_offset, dtype=float)
    q0 = split.true.robot.inverse_kinematics((x0[0], 0.0, x0[1]), q_seed=(1.0, -1.4), axes=(0, 2))
    settings = {k: v for k, v in locals().items() if k in _PAPER_KEYS}
    return Scenario(
        name="paper_two_link" if robust else "paper_two_link_rho0",
        plant=plant if plant is not None else split.true,
        controller=controller,
        q0=q0,
        v0=np.zeros(2),
        duration=duration,
        control_period=control_period,
        split=split,
        settings=settings,
    )


def paper_uncertainty(
    mass_interval: tuple[float, float] = (0.5, 1.5),
    viscous: float = 2.0,
    coulomb: float = 1.0,
    disturbance: float = 5.0,
) -> UncertaintySet:
    """The paper's uncertainty set relative to the known model (Eq. 54, Table 1 as maxima)."""
    return UncertaintySet(
        mass_lo=mass_interval[0], mass_hi=mass_interval[1], viscous_max=viscous, coulomb_max=coulomb,
        disturbance_max=disturbance,
    )  # fmt: skip


def tuned_two_link(
    *,
    control_period: float = 1e-3,
    K: float = 400.0,
    alpha: float = 20.0,
    epsilon: float = 1e-3,
    start_offset: tuple[float, float] = (0.1, 0.0),
    duration: float = 10.0,
    **kwargs: Any,
) -> Scenario:
    """The paper's arm and uncertainty at 1 kHz, tuned not to chatter.

    Same plant, known model and reference as :func:`paper_two_link`, with the
    derived state-dependent ρ (:class:`~robust_ts.bounds.DerivedRho`), faster
    gains (poles −α ± i√K of the nominal error dynamics) and the boundary-layer
    floor of :mod:`robust_ts.sampling` for ``control_period``. ε is small so
    that the floor, not φ(t), sets the boundary layer from the start. The arm
    starts ``start_offset`` [m] off the path.
    """
    sc = paper_two_link(
        K=K, alpha=alpha, epsilon=epsilon, rho="derived", control_period=control_period,
        controller_period=control_period, start_offset=start_offset, duration=duration, **kwargs,
    )  # fmt: skip
    sc.name = "tuned_two_link"
    sc.settings.update({"K": K, "alpha": alpha, "epsilon": epsilon, "rho": "derived", "start_offset": start_offset})
    return sc


_PAPER_KEYS = (
    "known_mass_factor", "viscous", "coulomb", "disturbance", "mass_interval", "K", "alpha", "epsilon",
    "robust", "center", "radius", "omega", "duration", "control_period", "known_dynamics", "start_offset",
)  # fmt: skip
