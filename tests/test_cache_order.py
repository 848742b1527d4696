"""numba's on-disk cache gives every configuration its own compiled step, however the cache was filled (issue 26).

The step has one compiled entry per configuration (:func:`robust_ts.kernels.step.task_step_at`). Before the fix
every entry had one name, and its compiled symbol was that name plus a per-process counter: two entries compiled
first in two processes defined one symbol. A process that loaded both from the cache still ran each one right when
called from Python, but the simulator's compiled loops, which take the step as a first-class function (its address,
looked up by symbol name), ran one configuration's step on the other's blocks: the tuned two-link run reported
``status failed``, with ρ ~ 1e-302. So the probe runs each configuration's closed loop for a few periods too.

Every process here is ``tests/cache_probe.py`` (it builds configurations and dumps their τ at fixed states and
along a short run), with ``NUMBA_CACHE_DIR`` in a scratch folder, so the repository's own cache is neither read
nor written. Compiling is what these tests cost (a fresh compile of every configuration is minutes of CPU), so
they compile every kernel once and every step entry three times, and share what they compiled:

- the reference: one process compiles every configuration with an empty cache of its own (nothing loaded);
- the forward fill: a copy of that cache without the step entries (the only functions numba caches that a factory
  makes, :func:`robust_ts.kernels.caching.content_named`), whose entries two processes compile again
  (:data:`FORWARD`, one after the other), each starting with a two-link case: with every other kernel loaded, its
  entry is the first function the process compiles, so that before the fix the two got one symbol;
- the cache-order test checks a fresh process that loads everything from the forward fill;
- the recipe deletes the step entries from a copy of the forward fill again and compiles each entry alone in a
  process of its own, the configurations backward: the second order in which the entries are filled by several
  processes, and the issue's recipe for every pair of entries at once; then it loads them all in one process, both
  ways round;
- the poison test loads the reference's cache with the step's and the plant's blocks NaN until written (run
  beside the forward fill).

``ROBUST_TS_CACHE_TEST_CONFIGS=paper,tuned`` narrows every test to those configurations (a quick run; the full set
is what CI runs).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cache_probe import CONFIGS

PROBE = Path(__file__).with_name("cache_probe.py")
_ONLY = [c for c in os.environ.get("ROBUST_TS_CACHE_TEST_CONFIGS", "").split(",") if c]
#: Every shipped configuration the probe builds (or the ones ``ROBUST_TS_CACHE_TEST_CONFIGS`` names).
ALL: tuple[str, ...] = tuple(c for c in CONFIGS if not _ONLY or c in _ONLY)
#: The forward fill: the configurations each process builds, process after process, on the reference's cache
#: without its step entries. Each process starts with a two-link case whose entry is not cached yet: numba numbers
#: a process's compiled functions in the order it compiles them (the symbol's ``v1``), and every other kernel is
#: loaded, so that before the fix the paper's and the tuned entry, each compiled first in its process, got one
#: symbol. (Filled from an empty cache instead, the first process compiles hundreds of kernels before its entry, and
#: the two entries' numbers differ: that fill passed with the fix undone.)
FORWARD: tuple[tuple[str, ...], ...] = tuple(
    tuple(c for c in group if c in ALL)
    for group in (
        ("paper", "panda_pose", "osc", "ur5_pose"),
        ("tuned", "computed_torque", "any_arm_panda", "faults", "mujoco"),
    )
)
#: The step entries' cache files: ``step._configured.<locals>.entry-….nbi/.nbc`` before the fix,
#: ``step.entry__<configuration>-….nbi/.nbc`` after it.
ENTRY_FILES = "step.*entry*"
#: Environment variable of :mod:`robust_ts.kernels.layout` that fills new blocks with NaN.
POISON_SCRATCH = "ROBUST_TS_POISON_SCRATCH"
#: Same compiled code on the same input: the same τ (to the bit, in practice).
TOL = 1e-12
#: Processes at a time (the machine has two cores).
WORKERS = 2
#: A guard against a hung process, not a measurement.
TIMEOUT = 1800


@dataclass
class Probe:
    """What one probe process reported (see ``tests/cache_probe.py``)."""

    meta: dict[str, Any]
    arrays: dict[str, np.ndarray]
    cache: Path

    def key(self, config: str) -> str:
        return str(self.meta["configs"][config]["key"])

    def compiled(self) -> list[str]:
        """The entries this process compiled (rather than loaded from the cache)."""
        return [str(e["key"]) for e in self.meta["entries"] if e["compiled"]]


def probe(configs: Iterable[str], cache: Path, dump: Path, *, build_only: bool = False, **env: str) -> Probe:
    """``tests/cache_probe.py configs --dump dump`` in a fresh process with ``NUMBA_CACHE_DIR=cache``."""
    args = [sys.executable, str(PROBE), *configs, "--dump", str(dump), *(["--build-only"] if build_only else [])]
    environ = {k: v for k, v in os.environ.items() if k != POISON_SCRATCH}
    environ.update(NUMBA_CACHE_DIR=str(cache), **env)
    proc = subprocess.run(args, env=environ, capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{' '.join(args[1:])} failed:\n{proc.stdout}\n{proc.stderr}"
    with np.load(dump) as data:
        arrays = {k: data[k] for k in data.files if k != "meta"}
        meta = json.loads(str(data["meta"]))
    return Probe(meta, arrays, cache)


def in_parallel(jobs: Sequence[Callable[[], Any]]) -> list[Any]:
    with ThreadPoolExecutor(WORKERS) as pool:
        return [f.result() for f in [pool.submit(job) for job in jobs]]


def mismatches(got: Probe, ref: Probe, configs: Iterable[str], label: str) -> list[str]:
    """Every array of ``configs`` that differs from the reference's (beyond :data:`TOL`), or is missing, and what
    an evaluation raised."""
    out = [f"{label}: {config} raised {error}" for config, error in got.meta["errors"].items()]
    for config in configs:
        for name in sorted(k for k in ref.arrays if k.startswith(config + "/")):
            a, b = got.arrays.get(name), ref.arrays[name]
            if a is None or a.shape != b.shape:
                out.append(f"{label}: {name} missing or of shape {None if a is None else a.shape}, not {b.shape}")
            elif not np.allclose(a, b, rtol=TOL, atol=TOL, equal_nan=False):
                diff = np.max(np.abs(np.nan_to_num(a - b, nan=np.inf)))
                out.append(f"{label}: {name} differs by up to {diff:.3g}: {a.ravel()[:4]} vs {b.ravel()[:4]}")
    return out


def nothing_compiled(got: Probe, label: str) -> list[str]:
    """A check process must load every entry from the cache (else it tests a fresh compile, not the cache)."""
    return [f"{label}: compiled {key} instead of loading it" for key in got.compiled()]


def without_entries(cache: Path) -> Path:
    """``cache`` with its step entries' files deleted (every other kernel stays)."""
    entries = sorted(cache.rglob(ENTRY_FILES))
    assert any(p.suffix == ".nbc" for p in entries), f"no step entry in {cache}"
    for path in entries:
        path.unlink()
    assert any(cache.rglob("*.nbc")), "the other kernels stay cached"
    return cache


@dataclass
class Fills:
    """What every test starts from, two processes at a time: the reference (one process, every configuration, an
    empty cache), then at once the forward fill (:data:`FORWARD`, one process after the other, on the reference's
    cache without its entries) and the poisoned run (on the reference's cache)."""

    reference: Future[Probe]
    forward: Future[list[Probe]]
    poisoned: Future[Probe]
    folder: Path

    def settled(self) -> Probe:
        """The reference, once its process is done: every entry compiled there (none loaded), nothing raised."""
        ref = self.reference.result()
        assert not ref.meta["errors"], ref.meta["errors"]
        assert all(e["compiled"] and not e["loaded"] for e in ref.meta["entries"]), "the reference loaded a step"
        return ref

    def copy(self, cache: Path, to: Path) -> Path:
        shutil.copytree(cache, to)
        return to


@pytest.fixture(scope="module")
def fills(tmp_path_factory: pytest.TempPathFactory) -> Any:
    folder = tmp_path_factory.mktemp("fills")
    with ThreadPoolExecutor(WORKERS) as pool:
        ref = pool.submit(probe, ALL, folder / "reference", folder / "reference.npz")

        def forward() -> list[Probe]:
            ref.result()
            cache = without_entries(shutil.copytree(folder / "reference", folder / "forward"))
            groups = [group for group in FORWARD if group]
            return [probe(group, cache, folder / f"forward-{i}.npz", build_only=True) for i, group in enumerate(groups)]

        def poisoned() -> Probe:
            ref.result()
            cache = shutil.copytree(folder / "reference", folder / "poisoned")
            return probe(ALL, cache, folder / "poisoned.npz", **{POISON_SCRATCH: "1"})

        yield Fills(ref, pool.submit(forward), pool.submit(poisoned), folder)


# ---------------------------------------------------------------------------------------------- 1. cache order
@pytest.mark.slow
def test_one_cache_filled_by_several_processes_gives_each_configuration_its_fresh_compile_torque(fills, tmp_path):
    """The forward fill (:data:`FORWARD`: two processes, each starting with a two-link case), then two fresh
    processes that load every configuration from it, forward and backward: the torque of the fresh compile, at the
    states and along the closed loop. (The other fill order is the recipe's, below.)"""
    assert sorted(c for group in FORWARD for c in group) == sorted(ALL)
    ref, filled = fills.settled(), fills.forward.result()
    # the premise of FORWARD: the two-link entries compiled in two processes
    where = {key: i for i, fill in enumerate(filled) for key in fill.compiled()}
    if {"paper", "tuned"} <= set(ALL):
        assert where[ref.key("paper")] != where[ref.key("tuned")], where
    assert set(where) == {ref.key(c) for c in ALL}, where
    # both ways round: of two colliding entries the one loaded last wins, and an entry with more pieces compiled in
    # runs a configuration with fewer right (its flags select them), so only one of the two orders may show it
    cache = fills.folder / "forward"
    checks = in_parallel(
        [
            lambda: ("forward fill, loaded forward", probe(ALL, cache, tmp_path / "forward.npz")),
            lambda: ("forward fill, loaded backward", probe(ALL[::-1], cache, tmp_path / "backward.npz")),
        ]
    )
    bad = [m for label, got in checks for m in nothing_compiled(got, label)]
    bad += [m for label, got in checks for m in mismatches(got, ref, ALL, label)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------- 2. the recipe
def representatives(ref: Probe) -> tuple[list[str], list[str]]:
    """One configuration per distinct entry key, in two phases: those whose build asks for their own entry only,
    then the others (a baseline's build designs the robust law first), whose other entries phase 1 compiles.
    Backward: the configurations' order reversed, the other order in which a cache is filled here."""
    by_key: dict[str, list[str]] = {}
    for config in ALL[::-1]:
        by_key.setdefault(ref.key(config), []).append(config)
    asks = {c: [str(k) for k in ref.meta["requests"][c]] for c in ALL}
    alone, after = [], []
    for key, configs in by_key.items():
        own = [c for c in configs if asks[c] == [key]]
        (alone if own else after).append(own[0] if own else min(configs, key=lambda c: len(asks[c])))
    first = {ref.key(c) for c in alone}
    for config in after:
        missing = [k for k in asks[config] if k != ref.key(config) and k not in first]
        assert not missing, f"{config}'s build asks for {missing}, which no configuration compiles alone"
    return alone, after


@pytest.mark.slow
def test_entries_compiled_alone_in_separate_processes_then_loaded_together_run_their_own_steps(fills, tmp_path):
    """The issue's recipe for every pair of configurations with different entries, at once: take a filled cache
    (the forward fill's), delete its step entries, compile each entry alone (the only entry compiled in its process,
    so that before the fix each got the same symbol), then load them all in one fresh process, in both orders, and
    check every configuration's τ.

    Loading all the entries in one process puts every pair (A, B) in it, in both orders across the two check
    processes: the pairwise recipe's pairs in one compile per entry and two checks. This is also the second order
    in which one cache is filled by several processes (configurations backward, one entry per process)."""
    ref = fills.settled()
    fills.forward.result()
    if {"paper", "tuned"} <= set(ALL):
        assert ref.key("tuned") != ref.key("paper")  # the pair has two entries
    cache = without_entries(fills.copy(fills.folder / "forward", tmp_path / "cache"))

    alone, after = representatives(ref)
    assert len(alone) + len(after) == len({ref.key(c) for c in ALL})
    compiles = {}
    for phase in (alone, after):
        runs = in_parallel([lambda c=c: probe([c], cache, tmp_path / f"alone-{c}.npz", build_only=True) for c in phase])
        compiles.update(zip(phase, runs, strict=True))
    # the recipe's premise: each entry is the one entry its process compiled (the others it needs were loaded)
    assert {c: got.compiled() for c, got in compiles.items()} == {c: [ref.key(c)] for c in compiles}

    checks = in_parallel(
        [
            lambda: ("all, forward", probe(ALL, cache, tmp_path / "forward.npz")),
            lambda: ("all, backward", probe(ALL[::-1], cache, tmp_path / "backward.npz")),
        ]
    )
    bad = [m for label, got in checks for m in nothing_compiled(got, label)]
    bad += [m for label, got in checks for m in mismatches(got, ref, ALL, label)]
    assert not bad, "\n".join(bad)


# ---------------------------------------------------------------------------------------------- 3. poisoned blocks
@pytest.mark.slow
def test_no_kernel_reads_a_block_before_writing_it(fills):
    """With the step's blocks (outputs, dynamics, scratch, the derived ρ's work and terms) and the plant's RK4
    block NaN wherever their builders write nothing, every configuration's τ, along the run too, is finite and
    the unpoisoned one: no kernel reads a float of them before writing it, in any configuration."""
    from robust_ts.kernels import layout

    assert layout.POISON_SCRATCH == POISON_SCRATCH
    ref, got = fills.settled(), fills.poisoned.result()
    configs = got.meta["configs"]
    # the poison is live (NaN in the step's block before the first call), and absent from the reference
    assert {c: m["nan"] for c, m in configs.items()} == dict.fromkeys(ALL, True)
    assert {c: m["nan"] for c, m in ref.meta["configs"].items()} == dict.fromkeys(ALL, False)
    bad = [f"{k} not finite: {a}" for k, a in got.arrays.items() if not np.all(np.isfinite(a))]
    bad += nothing_compiled(got, "poisoned") + mismatches(got, ref, ALL, "poisoned")
    assert not bad, "\n".join(bad)
