"""References: their derivatives are exact."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts


def _check_derivatives(ref, times, h=1e-5, tol=1e-6):
    for t in times:
        _, dx, ddx = ref(t)
        xp, dxp, _ = ref(t + h)
        xm, dxm, _ = ref(t - h)
        np.testing.assert_allclose((xp - xm) / (2 * h), dx, atol=tol)
        np.testing.assert_allclose((dxp - dxm) / (2 * h), ddx, atol=tol)


def test_circle_derivatives_and_geometry():
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    _check_derivatives(ref, np.linspace(0, 7, 15))
    x0 = ref(0.0)[0]
    np.testing.assert_allclose(x0, [1.5, 0.4])
    for t in np.linspace(0, 6, 7):
        assert np.linalg.norm(ref(t)[0] - ref.center) == pytest.approx(0.3)


def test_circle_3d_plane():
    ref = rts.Circle((0.4, 0.0, 0.5), 0.05, 2.0, u=(0, 1, 0), w=(0, 0, 1))
    _check_derivatives(ref, np.linspace(0, 3, 7))
    assert np.all(np.abs([ref(t)[0][0] - 0.4 for t in np.linspace(0, 3, 7)]) < 1e-15)
    with pytest.raises(rts.InvalidArgument, match="orthonormal"):
        rts.Circle((0, 0, 0), 0.1, u=(1, 0, 0), w=(1, 1, 0))


def test_minimum_jerk_rest_to_rest():
    ref = rts.MinimumJerk(start=(0.0, 0.0), goal=(1.0, -2.0), duration=2.0, t0=0.5)
    _check_derivatives(ref, np.linspace(0.6, 2.4, 10), tol=1e-5)
    for t in (0.0, 0.5, 2.5, 3.0):
        _, dx, ddx = ref(t)
        np.testing.assert_allclose(dx, 0.0, atol=1e-12)
        np.testing.assert_allclose(ddx, 0.0, atol=1e-9)
    np.testing.assert_allclose(ref(2.5)[0], [1.0, -2.0])
    np.testing.assert_allclose(ref(1.5)[0], [0.5, -1.0])


def test_bad_reference_arguments():
    with pytest.raises(rts.InvalidArgument, match="radius"):
        rts.Circle((0, 0), -1.0)
    with pytest.raises(rts.InvalidArgument, match="duration"):
        rts.MinimumJerk((0, 0), (1, 1), 0.0)
    with pytest.raises(rts.InvalidArgument, match="goal"):
        rts.MinimumJerk((0, 0), (1, 1, 1), 1.0)
