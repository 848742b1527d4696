"""The robot: one Pinocchio model and its data, the terms ``M, h, J, J̇q̇`` of any frame, and its joints as the compiled
passes read them (:mod:`~robust_ts.model.articulation`)."""

from robust_ts.model.robot import RobotModel, Terms, bundled_urdf

__all__ = ["RobotModel", "Terms", "bundled_urdf"]
