"""Numba kernels of the hot paths, split by concern; they import nothing else of robust_ts.

- :mod:`~robust_ts.kernels.layout`, :mod:`~robust_ts.kernels.pointers`: buffers declared once, bounds-checked
  views (the one place a pointer is formed, from the array it views);
- :mod:`~robust_ts.kernels.abi`: the names of every parameter slot, flag and the joint table's and state's columns;
- :mod:`~robust_ts.kernels.step_layout`: the control step's two blocks, every field declared once;
- :mod:`~robust_ts.kernels.linalg`: Cholesky, triangular solves, Gram matrices, extreme eigenvalues;
- :mod:`~robust_ts.kernels.so3`: ``log3``, ``J_log`` and its derivative;
- :mod:`~robust_ts.kernels.frames`: a frame's placement, Jacobian and ``J̇q̇`` from joint buffers;
- :mod:`~robust_ts.kernels.tasks`: position and pose task errors, the task metric;
- :mod:`~robust_ts.kernels.law`: Eq. 18 + 42 with the operational-space core;
- :mod:`~robust_ts.kernels.body_shares`: each body's share of ``h`` and the derived ρ's buffer layouts;
- :mod:`~robust_ts.kernels.kinematics`: the control step's ``crba``: placements, world joint Jacobians and ``M``;
- :mod:`~robust_ts.kernels.rnea`: the control step's ``h = C q̇ + g`` on those kinematics (Newton–Euler);
- :mod:`~robust_ts.kernels.derived_rho`: the derived ρ of Eq. 26–27 (m = n) and its buffers' holder;
- :mod:`~robust_ts.kernels.general_rho`: the general derived ρ (m ≤ n, a payload);
- :mod:`~robust_ts.kernels.step`: one control step and its entries (one per configuration, on the two blocks);
- :mod:`~robust_ts.kernels.pieces`: a user's own compiled ρ and φ, as the step calls them;
- :mod:`~robust_ts.kernels.aba`: the plant's forward dynamics (articulated-body algorithm);
- :mod:`~robust_ts.kernels.plant`: RK4 stages and the whole substep of the simulated plant;
- :mod:`~robust_ts.kernels.closed_loop`: the sampled-data loop's control periods (step, log, samples, substep)
  and a continuous-time run's samples (step, log, samples);
- :mod:`~robust_ts.kernels.limit_layout`: the limits layer's two blocks, every field declared once;
- :mod:`~robust_ts.kernels.viability`: Del Prete's joint-acceleration bounds (position, velocity, viability);
- :mod:`~robust_ts.kernels.limit_check`: whether the law's torque meets every limit (one call per step);
- :mod:`~robust_ts.kernels.limit_qp`: the posture's share given way first, else the QP's terms; the active set.

What the step produces is checked: a τ that is not finite from a finite ``t, q, v`` (an overflow) sets
:attr:`~robust_ts.kernels.abi.Status.NONFINITE_TORQUE`, and ``ctrl(t, q, v)`` raises
:class:`~robust_ts.errors.NumericalBreakdown` (as it does for a division by zero, which numba raises as
``ZeroDivisionError``).

The control step inlines (``inline="always"``) the three helpers it calls with the most arrays: the frame's terms
and task error (16 arrays), the posture and the step's status. numba passes an array as seven machine words, so
those calls cost more than their work (about 0.5 µs of the Panda pose step's 5). Inlining more (the task errors'
and SO(3) helpers, the operational-space core, the bias forces) gained nothing measurable and cost 40–50 s more
of cold compile for the Panda.
"""

from robust_ts.kernels.caching import install as _install_cache_locator

_install_cache_locator()  # before any kernel is defined: cached kernels are identified by their content
