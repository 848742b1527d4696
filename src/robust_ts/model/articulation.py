"""The joints of a Pinocchio model as the compiled passes read them: placement, axis, inertia and armature.

:func:`articulated_model` gives the model block of the plant's articulated-body pass
(:mod:`~robust_ts.kernels.aba`) and of the control step's kinematics and joint-space inertia
(:mod:`~robust_ts.kernels.kinematics`): one row of :class:`~robust_ts.kernels.abi.BodyColumn` per joint.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from robust_ts.kernels.abi import N_BODY_COLUMNS, N_BODY_INTS, BodyColumn, JointKind

#: Pinocchio's joint models the compiled articulated-body pass knows, with their kind and axis (``None``: the
#: joint's own ``axis``).
_JOINTS: dict[str, tuple[JointKind, tuple[float, float, float] | None]] = {
    "JointModelRX": (JointKind.REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRY": (JointKind.REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRZ": (JointKind.REVOLUTE, (0.0, 0.0, 1.0)),
    "JointModelRevoluteUnaligned": (JointKind.REVOLUTE, None),
    "JointModelPX": (JointKind.PRISMATIC, (1.0, 0.0, 0.0)),
    "JointModelPY": (JointKind.PRISMATIC, (0.0, 1.0, 0.0)),
    "JointModelPZ": (JointKind.PRISMATIC, (0.0, 0.0, 1.0)),
    "JointModelPrismaticUnaligned": (JointKind.PRISMATIC, None),
    # continuous joints, q = (cos θ, sin θ): the pass takes θ (the RK4 substep keeps it, PinocchioSubstepper)
    "JointModelRUBX": (JointKind.REVOLUTE, (1.0, 0.0, 0.0)),
    "JointModelRUBY": (JointKind.REVOLUTE, (0.0, 1.0, 0.0)),
    "JointModelRUBZ": (JointKind.REVOLUTE, (0.0, 0.0, 1.0)),
}


def knows_every_joint(model: pin.Model) -> bool:
    """Whether :func:`articulated_model` knows every joint of ``model`` (it then returns its blocks, else ``None``)."""
    return all(model.joints[j].shortname() in _JOINTS for j in range(1, model.njoints))


def articulated_model(model: pin.Model) -> tuple[np.ndarray, np.ndarray] | None:
    """The model blocks of :func:`~robust_ts.kernels.aba.articulated_body_acceleration` (float rows
    :class:`~robust_ts.kernels.abi.BodyColumn`, int rows :class:`~robust_ts.kernels.abi.BodyInt`, one per joint
    in Pinocchio's order, parents first), or ``None`` if a joint is not one it knows (1-DoF revolute or prismatic,
    continuous revolute). The pass reads each joint's angle or offset at the joint's velocity index."""
    if not knows_every_joint(model):
        return None
    n = model.njoints - 1
    bodies, ints = np.zeros((n, N_BODY_COLUMNS)), np.zeros((n, N_BODY_INTS), dtype=np.int64)
    C = BodyColumn
    for j in range(1, model.njoints):
        joint = model.joints[j]
        kind, axis = _JOINTS[joint.shortname()]
        row, placement, inertia = bodies[j - 1], model.jointPlacements[j], model.inertias[j]
        a = np.asarray(joint.extract().axis).ravel() if axis is None else np.array(axis)
        R = placement.rotation
        if kind == JointKind.REVOLUTE:  # R exp(q [a]×) = R a aᵀ + cos q R (I − a aᵀ) + sin q R [a]×
            row[C.B0 : C.B0 + 9] = (R - np.outer(R @ a, a)).ravel()
            row[C.B1 : C.B1 + 9] = (R @ pin.skew(a)).ravel()
            row[C.B2 : C.B2 + 9] = np.outer(R @ a, a).ravel()
        else:
            row[C.B0 : C.B0 + 9] = R.ravel()
        row[C.P : C.P + 3], row[C.PARENT_AXIS : C.PARENT_AXIS + 3] = placement.translation, R @ a
        row[C.MASS], row[C.LEVER : C.LEVER + 3] = inertia.mass, inertia.lever
        row[C.INERTIA : C.INERTIA + 9] = inertia.inertia.ravel()
        row[C.ARMATURE] = model.armature[joint.idx_v]
        ints[j - 1] = model.parents[j] - 1, kind, joint.idx_v
    return bodies, ints
