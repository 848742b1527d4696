"""Plants: the true robot a simulation integrates (:class:`robust_ts.contracts.Plant`)."""

from robust_ts.plants.friction import Friction, SinusoidalDisturbance
from robust_ts.plants.pinocchio import Plant
from robust_ts.plants.switched import SwitchedPlant

__all__ = ["Friction", "Plant", "SinusoidalDisturbance", "SwitchedPlant"]
