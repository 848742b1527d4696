"""The robot: one Pinocchio model and its data, the terms ``M, h, J, J̇q̇`` of any frame."""

from robust_ts.model.robot import RobotModel, Terms, bundled_urdf

__all__ = ["RobotModel", "Terms", "bundled_urdf"]
