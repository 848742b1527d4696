r"""The robust law's hot path: two Pinocchio calls and one compiled (numba) call per step.

:class:`~robust_ts.control.robust.RobustTaskSpaceController` is the readable
reference; :class:`CompiledController` is its hot path. A step calls

1. ``pin.crba`` in the world convention: ``M_k``, every joint placement and
   the world joint Jacobians ``data.J``;
2. ``pin.nonLinearEffects``: ``h_k``, and on the way each joint's velocity and
   bias acceleration;
3. :func:`~robust_ts.control.kernels.task_step` on views of those buffers: the
   frame's placement, Jacobian and ``J̇q̇``, the reference (circle and
   figure-eight compiled), φ(t), the task error, the task metric, the payload
   bound, the null-space posture and Eq. 18 + 42, into preallocated buffers.

So a step does less Pinocchio work than the six calls of the benchmark's floor
(no ``forwardKinematics``, no frame calls). Tasks other than
:class:`~robust_ts.tasks.PositionTask` and :class:`~robust_ts.tasks.PoseTask`
take a generic branch: the task state in Python, the law compiled.
``tests/test_compiled.py`` checks every branch against the reference to round-off.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from robust_ts.kernels.abi import DIAG_SCALARS, IC_HEAD, PARAMS
from robust_ts.kernels.law import robust_law
from robust_ts.kernels.step import BUFFERS, PACKED_HEAD, task_step_packed, work_size
from robust_ts.trajectories import CIRCLE, FIGURE_EIGHT

__all__ = ["DIAG_SCALARS", "PARAMS", "CompiledController"]


class CompiledController:
    """The hot path of a :class:`~robust_ts.control.robust.RobustTaskSpaceController`.

    Same call ``ctrl(t, q, v) -> tau``, same ``.model``, ``.task``,
    ``.reference``, gains and ``.last`` diagnostics. Built by
    :meth:`RobustTaskSpaceController.compiled`. Supports ρ given as a
    :class:`~robust_ts.uncertainty.rho.PolynomialBound` (or 0), mass-interval, payload or
    fixed bounds and, for the posture term, Euclidean configurations (nq = nv).

    The returned ``tau`` is a buffer reused by the next call: copy it to keep it.
    """

    def __init__(self, reference_controller: object) -> None:
        import pinocchio as pin

        from robust_ts._validate import vector
        from robust_ts.control.phi import ExponentialDecay
        from robust_ts.errors import InvalidArgument
        from robust_ts.tasks.pose import PoseTask
        from robust_ts.tasks.position import PositionTask
        from robust_ts.uncertainty.bounds import FixedBounds, MassIntervalBounds, PayloadBounds
        from robust_ts.uncertainty.rho import PolynomialBound

        c: Any = reference_controller
        self._pin, self._vector = pin, vector
        self.source = c
        # The reference controller's settings, readable under the same names.
        self.model: Any = c.model
        self.task: Any = c.task
        self.reference: Any = c.reference
        self.frame: str = c.frame
        self.K: float = c.K
        self.alpha: float = c.alpha
        self.epsilon: float = c.epsilon
        self.phi: Any = c.phi
        self.rho: Any = c.rho
        self.bounds: Any = c.bounds
        self.known_dynamics: bool = c.known_dynamics
        self.posture: Any = c.posture
        self.robust: bool = c.robust
        self.control_period: float | None = c.control_period
        self.max_loop_gain: float = c.max_loop_gain
        self.task_metric: np.ndarray | None = c.task_metric
        if not isinstance(self.rho, PolynomialBound):
            raise InvalidArgument(f"the compiled path needs rho as a PolynomialBound or a number, got {self.rho!r}")
        if not isinstance(self.bounds, (MassIntervalBounds, FixedBounds, PayloadBounds)):
            raise InvalidArgument(
                f"the compiled path needs mass-interval, payload or fixed bounds, got {self.bounds!r}"
            )
        robot = self.model
        if c.posture is not None and robot.nq != robot.nv:
            raise InvalidArgument("the compiled path's posture term needs nq == nv")
        model = robot.model
        self._model, self._data = model, model.createData()
        self._fid = fid = c._fid
        n, m = robot.nv, self.task.m
        bounds: Any = self.bounds
        fixed = isinstance(bounds, FixedBounds)
        payload = bounds.payload if isinstance(bounds, PayloadBounds) else None
        weighted = c.posture is not None and getattr(c.posture, "inertia_weighted", False)
        phi_decay = isinstance(self.phi, ExponentialDecay)
        params = dict.fromkeys(PARAMS, 0.0)
        params.update(
            K=c.K, alpha=c.alpha, epsilon=c.epsilon, c0=self.rho.c0, c1=self.rho.c1, c2=self.rho.c2,
            lo=0.0 if fixed else bounds.lo, hi=0.0 if fixed else bounds.hi,
            known=float(c.known_dynamics), sigma0=c.singular_threshold, max_damping=c.max_damping,
            control_period=c.control_period or 0.0, max_loop_gain=c.max_loop_gain,
            null=float(c.redundant and c.posture is not None),
            fixed_upper=bounds.upper if fixed else 0.0, fixed_lower=bounds.lower if fixed else 0.0,
            kp=c.posture.stiffness if c.posture is not None else 0.0,
            kd=c.posture.damping if c.posture is not None else 0.0,
            payload_mass=payload.mass if payload is not None else 0.0,
            weighted=float(weighted), rotation_scale=getattr(self.task, "rotation_scale", 1.0),
            phi_scale=self.phi.scale if phi_decay else 0.0, phi_rate=self.phi.rate if phi_decay else 0.0,
            phi_floor=self.phi.floor if phi_decay else 0.0,
        )  # fmt: skip
        self._phi_in_python = not phi_decay
        self._pose = isinstance(self.task, PoseTask)
        # The fused step handles position and pose tasks; anything else takes the generic branch.
        self._fused = isinstance(self.task, (PositionTask, PoseTask)) and self._data.J.shape[1] == n
        kind, packed = self.reference.packed() if hasattr(self.reference, "packed") else (0, np.zeros(0))
        kind_fits = kind == (FIGURE_EIGHT if self._pose else CIRCLE)
        self._ref_in_python = not kind_fits
        if not kind_fits:
            kind, packed = 0, np.zeros(0)
        frame = model.frames[fid]
        joint = frame.parentJoint
        mask = np.zeros(n, dtype=np.int64)
        for j in model.supports[joint]:
            mask[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = 1
        q_rest = np.asarray(c.posture.q_rest, float) if c.posture is not None else np.zeros(n)
        metric = np.zeros((m, m)) if self.task_metric is None else np.asarray(self.task_metric, float)
        armature = np.asarray(getattr(model, "armature", np.zeros(n)), float)
        offset = np.asarray(payload.offset if payload is not None else np.zeros(3), float)
        # Constants; the Jacobian convention of the payload bound is the frame's own (LOCAL_WORLD_ALIGNED).
        self._fc = np.concatenate((
            [params[k] for k in PARAMS], frame.placement.rotation.ravel(), frame.placement.translation,
            model.gravity.linear, offset, armature if armature.size == n else np.zeros(n),
            q_rest if q_rest.size == n else np.zeros(n), metric.ravel(), packed,
        ))  # fmt: skip
        rows = np.asarray(getattr(self.task, "rows", range(m)), dtype=np.int64)
        # Payload bound: 1 = Woodbury inside the law (no armature), 2 = M_up formed and factorised.
        payload_mode = 0 if payload is None else (2 if np.any(armature != 0.0) else 1)
        head = [n, m, int(self._pose), kind, int(self.task_metric is not None), payload_mode]
        ic = np.concatenate((np.array(head, dtype=np.int64), rows, mask))
        assert ic.size == IC_HEAD + m + n
        # One float block [fc | out | work]; out = [τ | e, ė, r, u_r, f | diagnostics | the task's x, x_d, e, ė,
        # drift and J (for the log) | reference] (see kernels.task_step).
        nf, no = self._fc.size, n + 10 * m + m * n + len(DIAG_SCALARS) + (24 if self._pose else 3 * m)
        self._block = np.concatenate((self._fc, np.zeros(no + work_size(n, m))))
        self._fc = self._block[:nf]
        self._params = self._fc[: len(PARAMS)]
        self._out = self._block[nf : nf + no]
        self._work = self._block[nf + no :]
        self._tau = self._out[:n]
        self._vec = self._out[n : n + 5 * m]
        self._scal = self._out[n + 5 * m : n + 5 * m + len(DIAG_SCALARS)]
        ref = self._out[n + 10 * m + m * n + len(DIAG_SCALARS) :]
        self._ref = ref.reshape(3, m) if not self._pose else None
        self._pose_ref = (ref[0:3], ref[3:12].reshape(3, 3), ref[12:18], ref[18:24]) if self._pose else None
        data = self._data
        self._world = pin.Convention.WORLD
        # Views into Data that Pinocchio updates in place (checked by tests/test_compiled.py): the kernel
        # reads them through their addresses, which hold while `self._data` lives (it never reallocates).
        oMi = data.oMi[joint]
        self._buffers = (data.M, data.nle, data.J, oMi.rotation, oMi.translation, data.v[joint].vector,
                         data.a_gf[joint].vector)  # fmt: skip
        layouts = ("F", "C", "F", "F", "C", "C", "C")
        for name, buf, order in zip(BUFFERS, self._buffers, layouts, strict=True):
            if not buf.flags[order + "_CONTIGUOUS"] or buf.dtype != np.float64:
                raise InvalidArgument(f"the compiled path expects data.{name} {order}-contiguous float64")
        addresses = [buf.ctypes.data for buf in self._buffers]
        self._ints = np.concatenate((np.array([*addresses, nf, no], dtype=np.int64), ic))
        self._ic = self._ints[PACKED_HEAD:]
        self._no_jc = np.zeros((3, n))
        self._t: float | None = None
        self.compute = self._fused_compute() if self._fused else self._generic_compute

    @property
    def m(self) -> int:
        """Task dimension."""
        return int(self.task.m)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        q = self._vector(q, self.model.nq, "q")
        v = self._vector(v, self.model.nv, "v")
        return self.compute(float(t), q, v)

    def _fused_compute(self) -> Any:
        """The hot path as a closure (no attribute lookups): ``crba``, ``nonLinearEffects``, one kernel call."""
        crba, nle, kernel = self._pin.crba, self._pin.nonLinearEffects, task_step_packed
        model, data, world, block, ints, tau, params = (self._model, self._data, self._world, self._block,
                                                        self._ints, self._tau, self._params)  # fmt: skip
        phi = self.phi if self._phi_in_python else None
        fill = self._fill_reference if self._ref_in_python else None
        contiguous = np.ascontiguousarray
        me = self

        def compute(t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
            """One step, no input checks (hot path); returns the reused τ buffer."""
            if not (q.flags.c_contiguous and v.flags.c_contiguous):  # e.g. a column of an ODE solution
                q, v = contiguous(q), contiguous(v)
            me._t = t
            if phi is not None:
                params[3] = phi(t)
            crba(model, data, q, world)
            nle(model, data, q, v)
            if fill is not None:
                fill(t)
            kernel(t, q, v, block, ints)
            return tau

        return compute

    def _fill_reference(self, t: float) -> None:
        """Evaluate a reference with no compiled form into the kernel's reference buffer."""
        if self._pose_ref is not None:
            X_d, nu_d, acc_d = self.reference(t)
            p_d, R_d, nu, acc = self._pose_ref
            p_d[:], R_d[:], nu[:], acc[:] = X_d.translation, X_d.rotation, nu_d, acc_d
        else:
            ref: Any = self._ref
            ref[0], ref[1], ref[2] = self.reference(t)

    def _generic_compute(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Any other task: its ``state`` in Python on the model's one-pass terms, then the compiled law."""
        if not (q.flags.c_contiguous and v.flags.c_contiguous):
            q, v = np.ascontiguousarray(q), np.ascontiguousarray(v)
        self._t = t
        if self._phi_in_python:
            self._params[3] = self.phi(t)

        terms = self.model._terms(q, v, self._fid)
        ts = self.task.state(terms, v, self.reference(t))
        e, de, J, drift = ts.e, ts.de, ts.J, ts.drift
        S = self.task_metric
        if S is not None:
            e, de, J, drift = S @ e, S @ de, S @ J, S @ drift
        A_lower = 0.0
        if self._params[19] > 0.0:  # PayloadBounds: A̲ = λmin(J M_up⁻¹ Jᵀ)
            A_lower = self.bounds.at_state(q, J, 0.0, 1.0)[1]
        params, n = self._params, self.model.nv
        tau0 = np.zeros(n)
        if params[14] > 0.5:
            tau0 = self.posture.torque(self._model, q, v, terms.M)
        phi = params[3] if self._phi_in_python else float(self.phi(t))
        e, de, J, drift, tau0 = (np.ascontiguousarray(a, dtype=float) for a in (e, de, J, drift, tau0))
        m = e.shape[0]
        self._vec[:m], self._vec[m : 2 * m] = e, de
        robust_law(terms.M, terms.h, J, drift, e, de, tau0, params, phi, A_lower, self._no_jc, 0.0, self._tau,
                   self._vec[2 * m :], self._scal, self._work)  # fmt: skip
        return self._tau

    @property
    def last(self) -> object:
        """Diagnostics of the last call (a fresh :class:`ControllerDiagnostics`)."""
        if self._t is None:
            return None
        return _diagnostics(self._t, self._out, self.model.nv, self.task.m)

    def new_log(self, capacity: int) -> DiagnosticsLog:
        """An empty :class:`DiagnosticsLog` of this controller's steps (``capacity`` rows)."""
        return DiagnosticsLog(self, capacity)

    def __reduce__(self) -> tuple[Any, tuple[Any]]:
        """Pickle and copy by rebuilding from the reference controller (new buffers, new addresses)."""
        return CompiledController, (self.source,)

    def __repr__(self) -> str:
        return f"CompiledController({self.source!r})"


def _diagnostics(t: float, row: np.ndarray, n: int, m: int) -> Any:
    """A :class:`~robust_ts.control.robust.ControllerDiagnostics` (fresh arrays) from a row of the out buffer."""
    from robust_ts.control.diagnostics import ControllerDiagnostics

    vec, s = row[n : n + 5 * m], row[n + 5 * m : n + 5 * m + len(DIAG_SCALARS)]
    return ControllerDiagnostics(
        t=float(t), e=vec[:m].copy(), de=vec[m : 2 * m].copy(), r=vec[2 * m : 3 * m].copy(),
        u_r=vec[3 * m : 4 * m].copy(), f=vec[4 * m :].copy(), rho=float(s[0]), phi=float(s[1]),
        A_upper=float(s[2]), A_lower=float(s[3]), V=float(s[4]), gain=float(s[5]), sigma=float(s[6]),
        damping=float(s[7]), tau=row[:n].copy(),
    )  # fmt: skip


class DiagnosticsLog:
    """The diagnostics of many steps of a :class:`CompiledController`, as rows of one array.

    :func:`~robust_ts.simulation.simulate.simulate` appends one row per control step
    (τ, ``e, ė, r, u_r, f``, the scalars of :data:`DIAG_SCALARS` and, for position
    and pose tasks, the task coordinates ``x, x_d, e, ė``) instead of building a
    :class:`~robust_ts.control.robust.ControllerDiagnostics` per step. Indexing
    gives those objects on demand; :meth:`column` gives one quantity for all rows.
    """

    def __init__(self, controller: CompiledController, capacity: int) -> None:
        self.n, self.m = controller.model.nv, controller.task.m
        self._width = self.n + 10 * self.m + self.m * self.n + len(DIAG_SCALARS)
        self._row = controller._out[: self._width]
        self._data = np.empty((int(capacity), self._width))
        self._t = np.empty(int(capacity))
        self._count = 0
        self.has_task_coordinates = controller._fused

    def append(self, t: float) -> None:
        """Copy the controller's last step as row ``len(self)`` (time ``t``)."""
        k = self._count
        self._data[k] = self._row
        self._t[k] = t
        self._count = k + 1

    def take(self, index: Any) -> DiagnosticsLog:
        """The rows ``index`` (an integer array or slice) as a new log."""
        out = object.__new__(DiagnosticsLog)
        out.n, out.m, out._width, out._row = self.n, self.m, self._width, self._row
        out.has_task_coordinates = self.has_task_coordinates
        out._data = self._data[: self._count][index]
        out._t = self._t[: self._count][index]
        out._count = out._data.shape[0]
        return out

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return self.take(i)
        if not -self._count <= i < self._count:
            raise IndexError(f"row {i} of a log of {self._count}")
        return _diagnostics(self._t[i], self._data[i], self.n, self.m)

    def column(self, name: str) -> np.ndarray:
        """One quantity for every row: ``"t"``, ``"tau"``, ``"e"``, ``"de"``, ``"r"``, ``"u_r"``, ``"f"``, a name
        of :data:`DIAG_SCALARS`, or the task's ``"x"``, ``"x_des"``, ``"task_e"``, ``"task_de"``,
        ``"task_drift"`` and ``"task_J"`` (rows × m × n) before the task metric."""
        n, m, d = self.n, self.m, self._data[: self._count]
        if name == "t":
            return self._t[: self._count]
        if name == "tau":
            return d[:, :n]
        if name == "task_J":
            start = n + 10 * m + len(DIAG_SCALARS)
            return d[:, start : start + m * n].reshape(-1, m, n)
        vectors = ("e", "de", "r", "u_r", "f", "x", "x_des", "task_e", "task_de", "task_drift")
        if name in vectors:
            k = vectors.index(name)
            start = n + k * m if k < 5 else n + 5 * m + len(DIAG_SCALARS) + (k - 5) * m
            return d[:, start : start + m]
        if name in DIAG_SCALARS:
            return d[:, n + 5 * m + DIAG_SCALARS.index(name)]
        raise KeyError(f"no column {name!r}")
