r"""SciPy's Radau IIA with its linear algebra called straight from LAPACK.

Continuous-time runs (the paper's proof setting) integrate a stiff right-hand side with
:class:`scipy.integrate.Radau`. Each Newton iteration of its collocation system solves
``(μ/h I − J) ΔW = f`` twice (a real and a complex system) with the LU factors of those
matrices; on the paper's two-link arm these systems are 4×4 and 2×2, and
``scipy.linalg.lu_solve`` spent ~9 µs per call in argument checks and dispatch around a
0.7 µs LAPACK ``getrs``, which made it the largest single cost of a sweep sample.

:class:`Radau` is SciPy's solver, step for step: only its two linear-algebra hooks are
replaced, by the same LAPACK routines (``getrf``/``getrs``) on the same arrays with the same
flags, so every number is bit-identical to SciPy's (``tests/test_simulate.py``). A
non-finite right-hand side still raises as SciPy's ``check_finite`` does.
"""

from __future__ import annotations

import cmath
import warnings
from typing import Any

import numpy as np
import scipy.integrate
import scipy.linalg
import scipy.sparse
from scipy.linalg import LinAlgWarning
from scipy.linalg.lapack import dgetrf, dgetrs, zgetrf, zgetrs

_LAPACK = {np.dtype(np.float64): (dgetrf, dgetrs), np.dtype(np.complex128): (zgetrf, zgetrs)}


class Radau(scipy.integrate.Radau):
    """:class:`scipy.integrate.Radau` (same arguments, same steps and results) with direct LAPACK LU calls."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if scipy.sparse.issparse(self.J):
            return  # a sparse Jacobian keeps SciPy's splu
        self.lu = self._lu
        self.solve_lu = self._solve_lu

    def _lu(self, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``lu_factor(A, overwrite_a=True)``: LAPACK ``getrf`` in place."""
        self.nlu += 1
        fns = _LAPACK.get(A.dtype)
        if fns is None or not cmath.isfinite(A.sum()):
            return scipy.linalg.lu_factor(A, overwrite_a=True)  # SciPy's checks and message
        lu, piv, info = fns[0](A, overwrite_a=True)
        if info < 0:
            raise ValueError(f"illegal value in {-info}th argument of internal getrf (lu_factor)")
        if info > 0:
            warnings.warn(f"Diagonal number {info} is exactly zero. Singular matrix.", LinAlgWarning, stacklevel=2)
        return lu, piv

    @staticmethod
    def _solve_lu(LU: tuple[np.ndarray, np.ndarray], b: np.ndarray) -> np.ndarray:
        """``lu_solve(LU, b, overwrite_b=True)``: LAPACK ``getrs`` in place."""
        lu, piv = LU
        fns = _LAPACK.get(lu.dtype)
        if fns is None or b.dtype != lu.dtype or b.shape[0] != lu.shape[0] or not cmath.isfinite(b.sum()):
            return scipy.linalg.lu_solve(LU, b, overwrite_b=True)  # SciPy's checks and message
        x, info = fns[1](lu, piv, b, overwrite_b=True)
        if info != 0:
            raise ValueError(f"illegal value in {-info}th argument of internal gesv|posv")
        return x
