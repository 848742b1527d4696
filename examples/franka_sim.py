"""The certified figure-eight on a simulated Franka FR3, end to end through the real libfranka client.

    pip install -e ".[franka]"           # pylibfranka (libfranka's Python bindings)
    robust-ts franka-sim install         # franka-sim in its own venv (once; needs the package index)
    python examples/franka_sim.py [OUT]

It starts franka-sim on 127.0.0.1:1337 (a mesh-free FR3 MJCF, armature 0.3 kg·m², damping 1 N·m·s/rad), connects
with ``pylibfranka``, moves the arm to the start pose with libfranka's joint position control, runs the robust law
in the 1 kHz torque loop for 10 s (3 s with ROBUST_TS_EXAMPLE_QUICK=1), prints the tracking and the loop's timing,
writes ``summary.json`` and ``result.npz`` to OUT (default ``out/franka_example``) and stops the sim by PID.
"""

from __future__ import annotations

import os
import sys

from robust_ts.robots.franka import FrankaSim
from robust_ts.robots.franka.command import connect, run_case

out = sys.argv[1] if len(sys.argv) > 1 else "out/franka_example"
duration = 3.0 if os.environ.get("ROBUST_TS_EXAMPLE_QUICK") else 10.0

with FrankaSim() as sim:  # stopped (SIGINT to its PID) when the block ends, also on an error
    robot = connect("127.0.0.1")
    run, case = run_case(robot, duration=duration, controller="robust", clock="sim")
    print(case.design.report())
    s = run.summary()
    print(
        f"status {s['status']}: RMS {s['rms_position_error_mm']:.3f} mm, {s['rms_orientation_error_mrad']:.3f} mrad "
        f"after 1 s; period median {s['period_ms']['median']:.2f} ms, p99 {s['period_ms']['p99']:.2f} ms, "
        f"max {s['period_ms']['max']:.2f} ms; {s['missed_cycles']} missed cycles; reflexes {s['reflexes'] or 0}; "
        f"fallback {s['fallback']}"
    )
    run.save(out)
    print(f"wrote {out}/summary.json and result.npz")
