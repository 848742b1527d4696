"""Models the compiled dynamics passes are checked on against Pinocchio (``test_aba.py``, ``test_rnea.py``)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robust_ts as rts
from robust_ts.scenarios import ARMS, LOCKED_JOINTS


def states(model: pin.Model, rng: np.random.Generator, count: int):
    """Joint angles and offsets (nv: a continuous joint's θ), velocities and torques."""
    lo, hi = np.full(model.nv, -np.pi), np.full(model.nv, np.pi)  # no limit (±inf or ±max float): a turn
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == joint.nv:
            k, r = joint.idx_v, joint.idx_q
            lo[k : k + joint.nv] = np.maximum(model.lowerPositionLimit[r : r + joint.nq], -np.pi)
            hi[k : k + joint.nv] = np.minimum(model.upperPositionLimit[r : r + joint.nq], np.pi)
    for _ in range(count):
        yield rng.uniform(lo, hi), 3.0 * rng.standard_normal(model.nv), 20.0 * rng.standard_normal(model.nv)


def unaligned_chain() -> pin.Model:
    """Revolute and prismatic joints about skew axes, random placements and inertias, a branch, armature."""
    rng = np.random.default_rng(3)
    model = pin.Model()
    parent = 0
    joints = [pin.JointModelRevoluteUnaligned(*(a := rng.standard_normal(3)) / np.linalg.norm(a)),
              pin.JointModelPrismaticUnaligned(*(b := rng.standard_normal(3)) / np.linalg.norm(b)),
              pin.JointModelRY(), pin.JointModelPX(), pin.JointModelRevoluteUnaligned(0.0, 0.6, 0.8)]  # fmt: skip
    for k, joint in enumerate(joints):
        placement = pin.SE3(pin.exp3(rng.standard_normal(3)), rng.standard_normal(3) * 0.3)
        jid = model.addJoint(1 if k == 4 else parent, joint, placement, f"j{k}")  # j4 branches off j0's body
        A = rng.standard_normal((3, 3))
        model.appendBodyToJoint(jid, pin.Inertia(rng.uniform(0.5, 3.0), rng.standard_normal(3) * 0.2,
                                                 A @ A.T + 0.1 * np.eye(3)), pin.SE3.Identity())  # fmt: skip
        parent = jid
    model.armature[:] = rng.uniform(0.0, 0.2, model.nv)
    model.gravity.linear = np.array([0.3, -1.0, -9.81])
    return model


def loaded(name: str) -> pin.Model:
    import example_robot_data

    return example_robot_data.load(name).model


#: Every shipped arm as ``any_arm`` loads it (fingers locked), the full Panda (its fingers are prismatic, one
#: about a skew axis), Talos' arm (rotor armature) and a hand-built model with skew axes and a branch.
MODELS = {
    **{
        name: lambda name=name: (
            rts.RobotModel.from_example_robot_data(name, locked_joints=LOCKED_JOINTS.get(name, ())).model
        )
        for name in ARMS
    },
    "panda with fingers (prismatic)": lambda: loaded("panda"),
    "talos_arm (armature)": lambda: loaded("talos_arm"),
    "unaligned axes, a branch": unaligned_chain,
}


def configuration(model: pin.Model, theta: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration of the joint angles and offsets ``theta`` (``(cos θ, sin θ)``: continuous joints)."""
    q = np.empty(model.nq)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        th = theta[joint.idx_v]
        q[joint.idx_q : joint.idx_q + joint.nq] = (np.cos(th), np.sin(th)) if joint.nq == 2 else th
    return q
