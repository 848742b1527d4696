r"""The simulated FR3: franka-sim in its own virtual environment, a server on 127.0.0.1 started and stopped by PID.

franka-sim (PyPI) is a MuJoCo server that speaks libfranka's wire protocol, so the real ``pylibfranka`` client
drives it exactly as it drives a robot. It pins ``numpy==1.26.4`` and ``mujoco<3.3``, which clash with
robust_ts's, so it never shares our environment: :func:`install` makes a virtual environment for it under the
user's cache directory (:func:`sim_home`; ``$ROBUST_TS_FRANKA_SIM_HOME`` overrides it) and pip-installs
:data:`FRANKA_SIM_VERSION` there, once (an install step, like ``pip install``; after it everything runs offline).

:class:`FrankaSim` writes the mesh-free FR3 MJCF of a :class:`~robust_ts.robots.franka.model.SimRobot` (or uses
the one given), points ``$FR3_MJCF`` at it (so franka-sim never fetches its default model from the network),
starts ``python -m franka_sim.run_server`` with :class:`subprocess.Popen` in its own process group, waits until
franka-sim's own probe (``franka_sim.health_check``: the real Connect handshake and one state datagram) passes,
and at exit stops it by PID: SIGINT (the server shuts down in about 0.2 s), SIGKILL after a grace period. The
server enforces the robot's communication constraints and motion limits (``--enforce-comm-constraints
--enforce-motion-limits``), so a torque jump or a 50 ms stall is a reflex there as on the robot.

The server runs under ``SCHED_FIFO`` (:data:`~robust_ts.robots.franka.realtime.SIM_PRIORITY`, every thread) where
the machine permits it, else at a negative nice value (:func:`~robust_ts.robots.franka.realtime.set_realtime`;
:attr:`FrankaSim.realtime` says which): a robot's controller is never delayed by the jobs on its client's
computer, and on a loaded machine an ordinary-priority sim stalled into ``communication_constraints_violation``
reflexes that no robot would have raised.

libfranka always dials TCP port 1337 (the gripper 1338, switched off here): one simulated robot per machine.
:class:`FrankaSim` waits for an exclusive lock on ``home/port-1337.lock`` (so two processes, e.g. two test
workers, take turns) and refuses to start when something else already listens on 127.0.0.1:1337.
"""

from __future__ import annotations

import atexit
import fcntl
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import TracebackType
from typing import Any

from robust_ts.errors import RobustTSError
from robust_ts.robots.franka.model import Obstacle, SimRobot
from robust_ts.robots.franka.realtime import SIM_PRIORITY, set_realtime

#: The franka-sim release the project tests against (speaks libfranka's protocol v10, as pylibfranka 0.21.3).
FRANKA_SIM_VERSION = "1.1.7"
#: The pylibfranka release the ``[franka]`` extra installs.
PYLIBFRANKA_VERSION = "0.21.3"
#: libfranka's fixed command port.
PORT = 1337
HOST = "127.0.0.1"


class FrankaSimError(RobustTSError, RuntimeError):
    """The simulated robot could not be installed, started or reached; the message says which and why."""


def sim_home() -> Path:
    """Where franka-sim's virtual environment and the MJCF live: ``$ROBUST_TS_FRANKA_SIM_HOME``, else
    ``$XDG_CACHE_HOME/robust_ts/franka-sim`` (default ``~/.cache/robust_ts/franka-sim``)."""
    override = os.environ.get("ROBUST_TS_FRANKA_SIM_HOME")
    if override:
        return Path(override)
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "robust_ts" / "franka-sim"


def venv_python(home: Path | None = None) -> Path:
    """The Python of franka-sim's virtual environment."""
    return (home or sim_home()) / "venv" / "bin" / "python"


def installed(home: Path | None = None) -> bool:
    """Whether :func:`install` has completed in ``home`` (the venv's Python imports franka_sim at the version)."""
    home = home or sim_home()
    marker = home / "venv" / f"franka-sim-{FRANKA_SIM_VERSION}.ok"
    return marker.is_file() and venv_python(home).is_file()


def install(home: Path | None = None, *, python: str | None = None, quiet: bool = True) -> Path:
    """Create franka-sim's virtual environment in ``home`` (default :func:`sim_home`) and install
    franka-sim :data:`FRANKA_SIM_VERSION` into it; a no-op when that is done. Returns the venv's Python.

    ``python`` is the interpreter that makes the venv (default: this one). Every step is a child process that
    ends before this returns. Raises :class:`FrankaSimError` with pip's last lines when it fails.
    """
    home = home or sim_home()
    if installed(home):
        return venv_python(home)
    venv = home / "venv"
    home.mkdir(parents=True, exist_ok=True)
    steps = [
        [python or sys.executable, "-m", "venv", "--clear", str(venv)],
        [str(venv / "bin" / "python"), "-m", "pip", "install", *(["-q"] if quiet else []),
         "--disable-pip-version-check", f"franka-sim=={FRANKA_SIM_VERSION}"],
        [str(venv / "bin" / "python"), "-c", "import franka_sim.run_server, franka_sim.health_check"],
    ]  # fmt: skip
    for cmd in steps:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            tail = "\n".join((done.stderr or done.stdout).strip().splitlines()[-8:])
            raise FrankaSimError(f"installing franka-sim failed at `{' '.join(cmd[:4])} ...`:\n{tail}")
    (venv / f"franka-sim-{FRANKA_SIM_VERSION}.ok").write_text(f"franka-sim=={FRANKA_SIM_VERSION}\n")
    return venv_python(home)


def port_in_use(host: str = HOST, port: int = PORT) -> bool:
    """Whether something accepts TCP connections on ``host:port``."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.settimeout(0.5)
        return s.connect_ex((host, port)) == 0


class FrankaSim:
    """franka-sim serving a simulated FR3 on 127.0.0.1:1337, as a context manager (``with FrankaSim() as sim:``).

    Args:
        robot: The simulated robot whose MJCF is written (default :class:`SimRobot()`); ignored with ``mjcf``.
        mjcf: An MJCF file to serve instead (the user's robot model; its joints must be named ``*joint1`` …
            ``*joint7`` and its flange body ``*link7``, as franka-sim requires).
        obstacles: Static boxes in the simulated world (an unmodelled contact; written into the MJCF).
        home: franka-sim's home (default :func:`sim_home`); :func:`install` runs there if needed.
        enforce: Abort motions on communication-constraint and motion-limit violations, as the robot does.
        startup_timeout: Seconds to wait for the server's handshake.
        install_if_missing: Make the venv first if it is not there (an install step: needs the package index).
        realtime: The server's ``SCHED_FIFO`` priority (``None``: ordinary scheduling); refused, it falls back to
            a negative nice value, and to nothing, and says so in :attr:`realtime_got`.

    Attributes:
        pid: The server's process id (``None`` when not running).
        realtime_got: The scheduling the server got (``"SCHED_FIFO 85"``, ``"nice -10 (...)"``, ``"none (...)"``).
        log_path: The server's output.
        mjcf_path: The MJCF it serves.
    """

    def __init__(
        self,
        robot: SimRobot | None = None,
        *,
        mjcf: str | os.PathLike[str] | None = None,
        obstacles: tuple[Obstacle, ...] = (),
        home: Path | None = None,
        enforce: bool = True,
        startup_timeout: float = 60.0,
        install_if_missing: bool = True,
        realtime: int | None = SIM_PRIORITY,
    ) -> None:
        self.robot = robot or SimRobot()
        self.home = Path(home) if home is not None else sim_home()
        self.obstacles = tuple(obstacles)
        self.user_mjcf = Path(mjcf) if mjcf is not None else None
        self.enforce = enforce
        self.startup_timeout = float(startup_timeout)
        self.install_if_missing = install_if_missing
        self.process: subprocess.Popen[bytes] | None = None
        self.log_path: Path | None = None
        self.mjcf_path: Path | None = None
        self._lock: Any = None
        self.realtime = realtime
        self.realtime_got = "none (not started)"

    @property
    def pid(self) -> int | None:
        return None if self.process is None else self.process.pid

    @property
    def running(self) -> bool:
        return self.process is not None and self.process.poll() is None

    def write_mjcf(self) -> Path:
        """The MJCF the server loads: the user's, or the robot's written into ``home`` (named by content)."""
        if self.user_mjcf is not None:
            if not self.user_mjcf.is_file():
                raise FrankaSimError(f"--sim-mjcf: no such file {self.user_mjcf}")
            return self.user_mjcf.resolve()
        text = self.robot.mjcf(self.obstacles)
        self.home.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix="fr3-", suffix=".xml", dir=self.home)
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        return Path(name)

    def start(self) -> FrankaSim:
        """Start the server and wait for its handshake; returns ``self``."""
        if self.running:
            return self
        if not installed(self.home):
            if not self.install_if_missing:
                raise FrankaSimError(f"franka-sim is not installed in {self.home}: run `robust-ts franka-sim install`")
            install(self.home)
        self._take_lock()
        if port_in_use():
            self._release_lock()
            raise FrankaSimError(f"something already listens on {HOST}:{PORT} (another franka-sim or a robot "
                                 "server): libfranka always dials that port")  # fmt: skip
        self.mjcf_path = self.write_mjcf()
        env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV", "NUMBA"))}
        env["FR3_MJCF"] = str(self.mjcf_path)
        env.setdefault("MUJOCO_GL", "egl")
        flags = ["--enforce-comm-constraints", "--enforce-motion-limits"] if self.enforce else []
        cmd = [str(venv_python(self.home)), "-m", "franka_sim.run_server", "--no-gripper", "--port", str(PORT), *flags]
        fd, log = tempfile.mkstemp(prefix="franka-sim-", suffix=".log", dir=self.home)
        self.log_path = Path(log)
        with os.fdopen(fd, "w") as fh:
            self.process = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                            env=env, start_new_session=True)  # fmt: skip
        atexit.register(self.stop)
        try:
            set_realtime(self.realtime, self.process.pid, all_threads=True, quiet=True)  # its later threads inherit it
            self._wait_ready()
            self.realtime_got = set_realtime(self.realtime, self.process.pid, all_threads=True)  # and every one now
        except BaseException:
            self.stop()
            raise
        return self

    def _take_lock(self, timeout: float = 900.0) -> None:
        """One simulated robot per machine: an exclusive lock on ``home/port-1337.lock``, waited for (another
        process's sim, e.g. another test worker's, ends first) up to ``timeout`` s."""
        self.home.mkdir(parents=True, exist_ok=True)
        fh = open(self.home / f"port-{PORT}.lock", "w")  # held until stop()
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() > deadline:
                    fh.close()
                    held = f"{self.home}/port-{PORT}.lock"
                    raise FrankaSimError(f"another franka-sim held {held} for {timeout:g} s") from None
                time.sleep(0.5)
        self._lock = fh

    def _release_lock(self) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            self._lock.close()
            self._lock = None

    def _wait_ready(self) -> None:
        deadline = time.monotonic() + self.startup_timeout
        probe = [str(venv_python(self.home)), "-m", "franka_sim.health_check", "--host", HOST, "--port", str(PORT),
                 "--timeout", "5"]  # fmt: skip
        last = ""
        while time.monotonic() < deadline:
            assert self.process is not None
            if self.process.poll() is not None:
                raise FrankaSimError(f"franka-sim exited with code {self.process.returncode} before it was ready:\n"
                                     f"{self.log_tail()}")  # fmt: skip
            if port_in_use():
                done = subprocess.run(probe, capture_output=True, text=True, check=False,
                                      timeout=max(1.0, deadline - time.monotonic()) + 5)  # fmt: skip
                if done.returncode == 0:
                    return
                last = (done.stderr or done.stdout).strip()[-300:]
            time.sleep(0.2)
        raise FrankaSimError(f"franka-sim did not answer the handshake within {self.startup_timeout:g} s "
                             f"({last or 'port never opened'}):\n{self.log_tail()}")  # fmt: skip

    def stop(self, grace: float = 5.0) -> None:
        """Stop the server by PID: SIGINT to its process group, SIGKILL after ``grace`` s; idempotent."""
        process = self.process
        if process is None:
            return
        if process.poll() is None:
            for sig, wait in ((signal.SIGINT, grace), (signal.SIGKILL, 5.0)):
                try:
                    os.killpg(process.pid, sig)
                except (ProcessLookupError, PermissionError):
                    pass
                try:
                    process.wait(timeout=wait)
                    break
                except subprocess.TimeoutExpired:
                    continue
        atexit.unregister(self.stop)
        self._release_lock()
        if self.user_mjcf is None and self.mjcf_path is not None:
            self.mjcf_path.unlink(missing_ok=True)

    def log_tail(self, lines: int = 30) -> str:
        """The last lines of the server's output."""
        if self.log_path is None or not self.log_path.is_file():
            return "<no log>"
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])

    def __enter__(self) -> FrankaSim:
        return self.start()

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None) -> None:
        self.stop()

    def __repr__(self) -> str:
        state = f"pid {self.pid}, {self.realtime_got}" if self.running else "stopped"
        return f"FrankaSim({HOST}:{PORT}, {state}, mjcf={self.mjcf_path})"


__all__ = ["FRANKA_SIM_VERSION", "PYLIBFRANKA_VERSION", "FrankaSim", "FrankaSimError", "install", "installed",
           "sim_home", "venv_python"]  # fmt: skip
