"""The numba kernels against Pinocchio and LAPACK: SO(3), frame terms, extreme eigenvalues."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import robust_ts as rts


def test_compiled_log3_near_pi_and_zero():
    from robust_ts.kernels.so3 import hlog3_apply, jlog3_apply, jlog3_coefficient, log3_into

    def _log3(R):
        out = np.empty(3)
        log3_into(R, out)
        return out

    def _jlog3(theta):  # J_log column by column
        out = np.empty((3, 3))
        for k in range(3):
            jlog3_apply(theta, jlog3_coefficient(theta @ theta), np.eye(3)[k], out[:, k])
        return out

    def _hlog3(theta, dtheta):
        out = np.empty((3, 3))
        for k in range(3):
            hlog3_apply(theta, dtheta, np.eye(3)[k].copy(), out[:, k])
        return out

    rng = np.random.default_rng(5)
    for angle in (1e-9, 1e-5, 1e-3, 0.7, 2.5, np.pi - 1e-3, np.pi - 1e-5, np.pi - 1e-8):
        axis = rng.normal(size=3)
        R = pin.exp3(angle * axis / np.linalg.norm(axis))
        theta = _log3(R)
        np.testing.assert_allclose(pin.exp3(theta), R, atol=1e-10)
        np.testing.assert_allclose(theta, pin.log3(R), atol=1e-6 if np.pi - angle < 1e-4 else 1e-12)
        if angle < 3.0:
            np.testing.assert_allclose(_jlog3(theta), pin.Jlog3(R), atol=1e-9)
        if 1e-3 < angle < 3.0:
            w = rng.normal(size=3)
            np.testing.assert_allclose(_hlog3(theta, _jlog3(theta) @ w), pin.Hlog3(R, w), atol=1e-9)


@pytest.mark.parametrize("name", ["panda", "ur5", "two_link"])
def test_frame_terms_equal_pinocchio(name, rng):
    """Placement, LOCAL_WORLD_ALIGNED Jacobian and classical J̇q̇ from the parent joint's crba/nle buffers."""
    from robust_ts.kernels.frames import frame_terms

    robot = rts.scenarios.paper_two_link().controller.model if name == "two_link" else (
        rts.RobotModel.from_example_robot_data(name))  # fmt: skip
    model, data = robot.model, robot.model.createData()
    fid = robot.ee_frame_id
    frame = model.frames[fid]
    joint = frame.parentJoint
    mask = np.zeros(model.nv, dtype=np.int64)
    for j in model.supports[joint]:
        mask[model.idx_vs[j] : model.idx_vs[j] + model.nvs[j]] = 1
    lwa = pin.LOCAL_WORLD_ALIGNED
    for _ in range(5):
        q, v = pin.randomConfiguration(model), rng.normal(0, 1, model.nv)
        pin.crba(model, data, q, pin.Convention.WORLD)
        pin.nonLinearEffects(model, data, q, v)
        R, p, J6, a6 = np.empty((3, 3)), np.empty(3), np.empty((6, model.nv)), np.empty(6)
        frame_terms(data.oMi[joint].rotation, data.oMi[joint].translation, data.v[joint].vector,
                    data.a_gf[joint].vector, data.J, mask, frame.placement.rotation, frame.placement.translation,
                    model.gravity.linear, R, p, J6, a6)  # fmt: skip
        ref = model.createData()
        pin.forwardKinematics(model, ref, q, v, np.zeros(model.nv))
        pin.computeJointJacobians(model, ref, q)
        pin.updateFramePlacements(model, ref)
        np.testing.assert_allclose(R, ref.oMf[fid].rotation, atol=1e-12)
        np.testing.assert_allclose(p, ref.oMf[fid].translation, atol=1e-12)
        np.testing.assert_allclose(J6, pin.getFrameJacobian(model, ref, fid, lwa), atol=1e-12)
        np.testing.assert_allclose(a6, pin.getFrameClassicalAcceleration(model, ref, fid, lwa).vector, atol=1e-10)


def test_extreme_eigvals_equal_lapack(rng):
    """Householder + Laguerre extreme eigenvalues against LAPACK, with repeated, clustered and zero ones."""
    from robust_ts.kernels.linalg import extreme_eigvals

    cases = []
    for m in range(1, 7):
        A = rng.normal(size=(m, m))
        cases += [A + A.T, A @ A.T, np.diag(rng.normal(size=m)), np.eye(m), np.zeros((m, m))]
        U = np.linalg.qr(rng.normal(size=(m, m)))[0]
        cases.append(U @ np.diag(np.repeat([1e-9, 3.0], m)[:m]) @ U.T)  # repeated, near-singular
        cases.append(U @ np.diag(1.0 + 1e-7 * rng.normal(size=m)) @ U.T)  # a tight cluster
        cases.append(U @ np.diag(np.geomspace(1e-6, 1e3, m)) @ U.T)  # badly conditioned
        cases.append(U @ np.diag(np.r_[1.0, 1.0, 1.0, 2.0, 3.0, 3.0][:m]) @ U.T)  # exact multiple extremes
    for A in cases:
        m = A.shape[0]
        lam = np.linalg.eigvalsh(A)
        tol = 1e-12 * max(1.0, np.abs(A).max())
        for psd in (False, True) if lam[0] >= -tol else (False,):
            lo, hi = extreme_eigvals(A, np.empty((m, m)), np.empty(m), np.empty(m), psd)
            assert abs(lo - lam[0]) <= tol and abs(hi - lam[-1]) <= tol, (A, psd, lo, hi, lam)


def test_the_closed_form_largest_eigenvalue_of_a_3x3_equals_lapack(rng):
    """``largest_eigval_3`` against LAPACK: random, semi-definite, diagonal, badly conditioned, a multiple
    eigenvalue (all three equal, or the two largest: its fallback) and two largest ever closer."""
    from robust_ts.kernels.linalg import largest_eigval_3

    cases = [np.zeros((3, 3)), 2.5 * np.eye(3)]
    for _ in range(300):
        U = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        A = rng.normal(size=(3, 5))
        cases += [A[:, :3] + A[:, :3].T, A @ A.T, np.diag(rng.normal(size=3))]
        cases.append(U @ np.diag(np.geomspace(1e-8, 1e3, 3)) @ U.T)
        cases.append(U @ np.diag([0.3, 2.0, 2.0]) @ U.T)
        cases.append(U @ np.diag([0.3, 2.0, 2.0 + 10.0 ** rng.uniform(-16, -1)]) @ U.T)
        cases.append(U @ np.diag([1.0, 1.0 + 1e-9, 1.0 - 1e-9]) @ U.T)
    T, d, e = np.empty((3, 3)), np.empty(3), np.empty(3)
    for A in cases:
        lam = np.linalg.eigvalsh(A)[-1]
        assert abs(largest_eigval_3(A, T, d, e) - lam) <= 1e-12 * max(1.0, np.abs(A).max()), (A, lam)


@pytest.mark.parametrize("block", [1, 2, 3, 4])
def test_a_column_already_reduced_leaves_no_scratch_in_the_tridiagonal(rng, block):
    """Regression: when column k = block − 1 of a block-diagonal matrix is already zero below the diagonal
    (from the start for block 1, after earlier reflections otherwise), its coupling e[k] is 0: no scratch
    the caller's ``e`` held (large garbage here) leaks into the tridiagonal (that gave a wrong λ_min)."""
    from robust_ts.kernels.linalg import extreme_eigvals, tridiagonalize

    m, k = 6, block - 1
    B, C = rng.normal(size=(block, block)), rng.normal(size=(m - block, m - block))
    A = np.zeros((m, m))
    A[:block, :block] = B + B.T
    A[block:, block:] = C @ C.T + 0.1 * np.eye(m - block)
    T, d, e = np.empty((m, m)), np.empty(m), np.full(m, 1e6)
    tridiagonalize(A, T, d, e)
    assert e[k] == 0.0
    tri = np.diag(d) + np.diag(e[:-1], 1) + np.diag(e[:-1], -1)
    scale = np.abs(A).max()
    np.testing.assert_allclose(np.linalg.eigvalsh(tri), np.linalg.eigvalsh(A), rtol=0, atol=1e-12 * scale)
    lo, hi = extreme_eigvals(A, T, d, np.full(m, 1e6))
    lam = np.linalg.eigvalsh(A)
    assert abs(lo - lam[0]) <= 1e-12 * scale and abs(hi - lam[-1]) <= 1e-12 * scale
