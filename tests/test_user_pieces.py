"""A user's own ρ or φ written as a numba function runs inside the compiled step (issue 26, item 6).

``rho=numba.njit(lambda Z, t: ...)`` (``Z = [e; ė]`` in the law's coordinates) and ``phi=numba.njit(lambda t: ...)``
reach the step the way the built-in pieces do (their ``compiled_form``), with no ``PythonPathWarning``: the same τ
as the built-in :class:`PolynomialBound` and :class:`ExponentialDecay` with the same numbers. Timing:
``benchmarks/test_user_pieces_bench.py``.
"""

from __future__ import annotations

import warnings

import numba
import numpy as np
import pytest
from numba.core.caching import NullCache

import robust_ts as rts
from robust_ts.contracts import CompilablePiece, CompiledPiece
from robust_ts.control import GainDesignWarning
from robust_ts.control.engine import PythonPathWarning
from robust_ts.control.phi import CompiledPhi
from robust_ts.errors import NumericalBreakdown
from robust_ts.kernels.abi import Param, PhiKind, RhoKind
from robust_ts.uncertainty.rho import CompiledRho

C0, C1, C2 = 300.0, 65.0, 65.0  # the paper's ρ (Eq. 55)


@numba.njit
def paper_rho(Z, t):
    """The paper's ρ = 300 + 65‖Z‖ + 65‖Z‖², as a user writes it."""
    z = np.sqrt(np.sum(Z * Z))
    return C0 + z * (C1 + C2 * z)


@numba.njit
def layer(t):
    """φ = max(2 e^{−0.7 t}, 0.05), as a user writes it."""
    return max(2.0 * np.exp(-0.7 * t), 0.05)


def _compiled(build):
    """``build()`` with every PythonPathWarning an error: the pieces it builds run compiled."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", PythonPathWarning)
        ctrl = build()
    assert ctrl.engine.fused and not ctrl.engine.python_pieces, ctrl.engine.python_pieces
    return ctrl


def _states(ctrl, q0, rng, count=5, spread=0.1):
    nv = ctrl.model.nv
    return [(float(rng.uniform(0.0, 6.0)), q0 + rng.normal(0.0, spread, q0.size), rng.normal(0.0, 0.5, nv))
            for _ in range(count)]  # fmt: skip


def _assert_same_torque(reference, other, states):
    for t, q, v in states:
        tau = reference(t, q, v).copy()
        np.testing.assert_allclose(other(t, q, v), tau, rtol=1e-12, atol=1e-12)
        assert other.last.rho == pytest.approx(reference.last.rho, rel=1e-12)
        assert other.last.phi == pytest.approx(reference.last.phi, rel=1e-12)


@pytest.fixture(scope="module")
def two_link():
    sc = rts.scenarios.paper_two_link(duration=1.0)
    assert sc.controller.rho == rts.PolynomialBound(C0, C1, C2)
    return sc


@pytest.fixture(scope="module")
def panda():
    """The Panda's pose law (normalised task metric, payload bound, null space) with a polynomial ρ."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GainDesignWarning)  # the shipped gains' saturation note: not the point here
        sc = rts.scenarios.pose_scenario("panda", duration=0.2)
    ctrl = sc.controller.replace(rho=rts.PolynomialBound(20.0, 5.0, 2.0))
    assert ctrl.task_metric is not None  # Z is in the law's coordinates: S e, S ė
    return sc.with_controller(ctrl)


def test_a_compiled_rho_gives_the_polynomial_bounds_torque_on_the_paper_case(two_link, rng):
    ref = two_link.controller
    user = _compiled(lambda: ref.replace(rho=paper_rho))
    assert isinstance(user.rho, CompiledRho) and user.engine._rho_kind == RhoKind.USER
    _assert_same_torque(ref, user, _states(ref, two_link.q0, rng))


def test_a_compiled_rho_gives_the_polynomial_bounds_torque_on_a_pose_task(panda, rng):
    ref = panda.controller

    @numba.njit
    def rho(Z, t):
        z = np.linalg.norm(Z)
        return 20.0 + 5.0 * z + 2.0 * z * z

    user = _compiled(lambda: ref.replace(rho=CompiledRho(rho)))  # the wrapper, or the dispatcher itself
    _assert_same_torque(ref, user, _states(ref, panda.q0, rng, spread=0.05))


def test_a_compiled_phi_gives_the_exponential_decays_torque(two_link, rng):
    ref = two_link.controller.replace(phi=rts.ExponentialDecay(2.0, 0.7, 0.05))
    user = _compiled(lambda: ref.replace(phi=layer))
    assert isinstance(user.phi, CompiledPhi) and user.engine._phi_kind == PhiKind.USER
    states = [*_states(ref, two_link.q0, rng), (10.0, two_link.q0, np.zeros(2))]  # the floor too
    _assert_same_torque(ref, user, states)
    both = _compiled(lambda: ref.replace(phi=layer, rho=paper_rho))
    _assert_same_torque(ref, both, states)


def test_a_run_with_compiled_pieces_is_the_built_in_run(two_link):
    """The compiled sampled-data loop runs the user's step too (no Python between steps), to the same samples."""
    ref = two_link.controller.replace(phi=rts.ExponentialDecay(2.0, 0.7, 0.05), control_period=1e-3)
    user = _compiled(lambda: ref.replace(phi=layer, rho=paper_rho))
    assert user.compiled_step(user.new_log(1)) is not None
    a = two_link.with_controller(ref).run(control_period=1e-3, analyse=False)
    b = two_link.with_controller(user).run(control_period=1e-3, analyse=False)
    np.testing.assert_allclose(b.q, a.q, rtol=0.0, atol=1e-9)
    np.testing.assert_allclose(b.tau, a.tau, rtol=1e-9, atol=1e-6)


def test_the_entry_over_a_users_function_is_never_cached_on_disk(two_link):
    """Its identity is the user's function, not its content (issue 26): only the configuration's step is cached."""
    user = _compiled(lambda: two_link.controller.replace(rho=paper_rho))
    assert isinstance(user.engine.entry._cache, NullCache)
    assert not isinstance(two_link.controller.engine.entry._cache, NullCache)
    assert user.replace(K=2.0).engine.entry is user.engine.entry  # one entry per function and configuration


def test_a_users_own_piece_that_answers_compiled_form_runs_compiled(two_link, rng):
    """The engine asks the piece, not its class: a bound of one's own with a polynomial compiled form."""

    class Quadratic:
        def at(self, ctx):
            z = float(np.linalg.norm(np.concatenate((ctx.task.e, ctx.task.de))))
            return C0 + C1 * z + C2 * z * z

        def compiled_form(self, model, m):
            return CompiledPiece(RhoKind.POLYNOMIAL, {Param.RHO_C0: C0, Param.RHO_C1: C1, Param.RHO_C2: C2})

    assert isinstance(Quadratic(), CompilablePiece)
    ref = two_link.controller
    _assert_same_torque(ref, _compiled(lambda: ref.replace(rho=Quadratic())), _states(ref, two_link.q0, rng))


def test_a_plain_python_function_keeps_the_python_path():
    ctrl = rts.scenarios.paper_two_link(duration=1.0).controller
    with pytest.warns(PythonPathWarning, match="rho"):
        ctrl.replace(rho=lambda Z, t: paper_rho(Z, t))


@pytest.mark.parametrize(
    ("role", "fn", "match"),
    [
        ("rho", numba.njit(lambda Z, t: (1.0, 2.0)), r"No conversion from UniTuple\(float64 x 2\) to float64"),
        ("rho", numba.njit(lambda Z: 1.0), "2 argument types given, but function takes 1"),
        ("rho", numba.njit("float64(float64)")(lambda t: 1.0), r"not available and compilation disabled"),
        ("phi", numba.njit(lambda t: 1j), "No conversion from complex128 to float64"),
        ("phi", numba.njit(lambda t, s: 1.0), "1 argument types given, but function takes 2"),
    ],
)
def test_a_bad_dispatcher_is_named_in_one_line(role, fn, match):
    ctrl = rts.scenarios.paper_two_link(duration=1.0).controller
    call = "rho(Z: float64[::1], t: float64) -> float" if role == "rho" else "phi(t: float64) -> float"
    with pytest.raises(rts.InvalidArgument, match=match) as info:
        ctrl.replace(**{role: fn})
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"`{role}` (") and f"does not compile as {call}: " in message


def test_a_wrapper_takes_only_a_numba_function():
    with pytest.raises(rts.InvalidArgument, match=r"`rho` must be a numba function \(numba.njit\)"):
        CompiledRho(lambda Z, t: 1.0)
    with pytest.raises(rts.InvalidArgument, match=r"`phi` must be a numba function \(numba.njit\)"):
        CompiledPhi(lambda t: 1.0)


def test_a_users_function_failing_in_the_step_is_named(two_link):
    """A division by zero in the user's φ inside the step is the law's breakdown (as a Python φ's is); a wrong
    ``v`` is still the input check's (the step's exceptions cross the user's entry)."""
    ctrl = _compiled(lambda: two_link.controller.replace(phi=numba.njit(lambda t: 1.0 / (t - 0.5))))
    q = two_link.q0
    assert np.all(np.isfinite(ctrl(0.1, q, np.zeros(2))))
    with pytest.raises(NumericalBreakdown, match="a division by zero in the law"):
        ctrl(0.5, q, np.zeros(2))
    with pytest.raises(rts.InvalidArgument, match=r"`v` must have shape \(2,\)"):
        ctrl(0.1, q, np.zeros(3))


def test_the_pieces_evaluate_in_python_as_in_the_step(two_link):
    """``CompiledRho`` and ``CompiledPhi`` are callables too (the analysis and a Python task call them)."""
    rho, phi = CompiledRho(paper_rho), CompiledPhi(layer)
    Z = np.array([0.1, -0.2, 0.3, 0.05])
    assert rho(Z, 0.0) == pytest.approx(rts.PolynomialBound(C0, C1, C2)(Z, 0.0), rel=1e-15)
    assert phi(1.0) == pytest.approx(rts.ExponentialDecay(2.0, 0.7, 0.05)(1.0), rel=1e-15)
    assert rho == CompiledRho(paper_rho) and repr(rho) == "CompiledRho('paper_rho')"


def test_a_controller_with_compiled_pieces_pickles(two_link):
    """A sweep's worker gets a copy (numba pickles a dispatcher by value, a lambda too); the copy runs compiled."""
    import pickle

    user = _compiled(lambda: two_link.controller.replace(rho=paper_rho, phi=numba.njit(lambda t: 0.5)))
    q, v = two_link.q0, np.array([0.1, -0.2])
    copy = pickle.loads(pickle.dumps(user))
    assert copy.engine._rho_kind == RhoKind.USER and copy.engine._phi_kind == PhiKind.USER
    np.testing.assert_array_equal(copy(0.3, q, v), user(0.3, q, v).copy())


def test_a_step_with_compiled_pieces_is_checked_against_the_reference_law(two_link):
    """The entry over a user's function reaches the cached step through its code's address (``pieces.user_entry``):
    the self-check at construction runs that entry against the reference law (which calls the user's functions from
    Python), so a wrong step behind the address is refused, not run."""
    ref = two_link.controller
    user = _compiled(lambda: ref.replace(rho=paper_rho, phi=layer))
    check = user.step_check
    assert check.skipped is None and check.states == 3 and check.max_error < 1e-12, check
