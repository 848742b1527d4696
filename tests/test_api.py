"""Public names and the random perturbation helper."""

from __future__ import annotations

import numpy as np
import pytest

import robust_ts as rts


def test_every_name_in_all_exists():
    for name in rts.__all__:
        assert getattr(rts, name) is not None, name


def test_perturbation_sample_is_seeded_and_within_ranges(ur5):
    a = rts.Perturbation.sample(ur5, np.random.default_rng(1), payload_range=(0.5, 1.0), com_shift=0.01)
    b = rts.Perturbation.sample(ur5, np.random.default_rng(1), payload_range=(0.5, 1.0), com_shift=0.01)
    np.testing.assert_array_equal(a.mass_scale, b.mass_scale)
    assert np.all((a.mass_scale >= 0.8) & (a.mass_scale <= 1.2)) and np.ptp(a.mass_scale) > 0
    assert 0.5 <= a.payload.mass <= 1.0
    plant = a.apply(ur5)
    total = sum(plant.model.inertias[j].mass for j in range(1, plant.model.njoints))
    nominal = sum(ur5.model.inertias[j].mass for j in range(1, ur5.model.njoints))
    assert total != nominal
    with pytest.raises(rts.InvalidArgument, match="rng"):
        rts.Perturbation.sample(ur5, 0)
    with pytest.raises(rts.InvalidArgument, match="mass_range"):
        rts.Perturbation.sample(ur5, np.random.default_rng(0), mass_range=(1.2, 0.8))


def test_result_roundtrip_keeps_new_fields(tmp_path, two_link):
    ref = rts.Circle((1.2, 0.4), 0.3, 1.0)
    ctrl = rts.RobustTaskSpaceController(two_link, rts.PositionTask("xz"), ref, K=5.0, alpha=2.0)
    res = rts.simulate(rts.Plant(two_link), ctrl, [1.0, -1.4], [0.0, 0.0], 0.02, control_period=1e-3, saturate=True)
    path = res.save(tmp_path / "r.npz")
    back = rts.Result.load(path)
    np.testing.assert_array_equal(back.saturated, res.saturated)
    np.testing.assert_array_equal(back.sigma, res.sigma)
    assert back.meta["task_labels"] == ["x", "z"] and back.meta["effort_limit"] == [5000.0, 5000.0]
    assert rts.summary(back)["limits"] == rts.summary(res)["limits"]


SUBPACKAGES = ("model", "plants", "tasks", "uncertainty", "control", "simulation", "analysis")


@pytest.mark.parametrize("name", SUBPACKAGES)
def test_every_name_of_each_subpackage_exists(name):
    module = getattr(rts, name)
    assert module.__all__, name
    for item in module.__all__:
        assert getattr(module, item) is not None, f"{name}.{item}"


def test_the_top_package_stays_small():
    """The names a first hour needs, not every class (the issue asks for about 30)."""
    assert 25 <= len(rts.__all__) <= 40


def test_the_library_satisfies_its_contracts(two_link):
    """runtime_checkable Protocols: the library's pieces are what they claim to be (mypy checks the signatures)."""
    c = rts.contracts
    sc = rts.scenarios.panda_pose(duration=1.0)
    ctrl = sc.controller
    assert isinstance(ctrl, c.RobustLaw) and isinstance(ctrl, c.LoggingController)
    assert isinstance(ctrl.reference, c.Reference) and isinstance(ctrl.rho, c.RhoBound)
    assert isinstance(ctrl.bounds, c.InertiaBounds)
    for bounds in (rts.MassIntervalBounds(), rts.FixedBounds(1.0, 0.5)):
        assert isinstance(bounds, c.InertiaBounds)
    assert isinstance(rts.DerivedRho(two_link, rts.UncertaintySet()), c.RhoBound)
    assert isinstance(rts.PolynomialBound(1.0), c.RhoBound)
    osc = rts.OperationalSpaceController(ctrl.model, ctrl.task, ctrl.reference)
    assert isinstance(osc, c.TaskSpaceController) and not isinstance(osc, c.RobustLaw)
    assert isinstance(sc.plant, c.Plant) and isinstance(sc.plant, c.SteppingPlant)
    faulty = rts.apply_faults(sc, [rts.simulation.Latency(1)], np.random.default_rng(0)).controller
    assert isinstance(faulty, c.RobustLaw) and isinstance(faulty, c.SteppedController)


def test_kernels_import_nothing_above_them():
    """The numba kernels sit at the bottom of the data path: they import no other part of robust_ts."""
    import ast
    import pathlib

    root = pathlib.Path(rts.__file__).parent / "kernels"
    for path in root.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("robust_ts"):
                assert node.module.startswith("robust_ts.kernels"), f"{path.name} imports {node.module}"


def test_every_warning_the_package_defines_is_a_robust_ts_warning():
    """One filter silences or raises all of them: ``warnings.simplefilter("error", rts.RobustTSWarning)``."""
    import importlib
    import pkgutil

    import robust_ts
    from robust_ts.errors import RobustTSWarning

    found = {}
    for info in pkgutil.walk_packages(robust_ts.__path__, "robust_ts."):
        if info.name.startswith(("robust_ts.robots", "robust_ts.viz")):  # optional extras (their imports may fail)
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if isinstance(obj, type) and issubclass(obj, Warning) and obj.__module__ == info.name:
                found[f"{info.name}.{name}"] = obj
    assert "robust_ts.control.design.GainDesignWarning" in found
    assert [k for k, cls in found.items() if not issubclass(cls, RobustTSWarning)] == []
