"""The kernel's interface: the name of every parameter slot, buffer offset and flag."""

from __future__ import annotations

#: Layout of the parameter block at the head of the constants vector ``fc``.
PARAMS = (
    "K", "alpha", "epsilon", "phi", "c0", "c1", "c2", "lo", "hi", "known", "sigma0", "max_damping",
    "control_period", "max_loop_gain", "null", "fixed_upper", "fixed_lower", "kp", "kd", "payload_mass",
    "weighted", "rotation_scale", "phi_scale", "phi_rate", "phi_floor",
)  # fmt: skip
NP = len(PARAMS)

#: Layout of the scalar diagnostics written by :func:`robust_law`.
DIAG_SCALARS = ("rho", "phi", "A_upper", "A_lower", "V", "gain", "sigma", "damping")

#: Integer layout head of ``ic``: ``[n, m, pose, reference kind, metric, payload bound]``, then rows, column mask.
IC_HEAD = 6
