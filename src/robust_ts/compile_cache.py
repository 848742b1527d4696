"""numba's on-disk cache of robust_ts's compiled kernels: where it is, how to clear it, and a notice while it fills.

The kernels are compiled by numba on first use and cached on disk (``cache=True``); later processes load them.
:func:`cache_folders` finds the folders from the dispatchers themselves (``dispatcher._cache._cache_path``, so
that ``NUMBA_CACHE_DIR`` and numba's fallback to a user-wide folder for a read-only install are followed);
:func:`clear` removes robust_ts's ``*.nbi`` / ``*.nbc`` files there and nothing else.

:class:`CompileNotice` tells a user why the first run is silent for half a minute. It listens to numba's own
``numba:compile`` event, which numba fires only when it compiles a function it could not load from the cache (a
cache miss: no index, an index for another source stamp or numba version, or a signature the index lacks); no
kernel is named, so it follows whatever entries the kernels define. A run whose kernels all load from the cache
receives no such event and prints nothing.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

#: The cold start the notice announces: the first ``robust-ts paper`` on a 2-core machine, numba compiling
#: (measured with an empty ``NUMBA_CACHE_DIR``; ``docs/performance.md`` gives the command and the time).
TYPICAL_COMPILE_S = "20–45 s"
#: Seconds between two "still compiling" lines.
TICK_S = 10.0

#: The cache files numba writes: an index per function and its data files.
SUFFIXES = (".nbi", ".nbc")


def _uses_numba(name: str) -> bool:
    """Whether module ``name``'s source imports numba (read, not imported: viz and mujoco stay unimported)."""
    spec = importlib.util.find_spec(name)
    if spec is None or not spec.origin or not spec.origin.endswith(".py"):
        return False
    text = Path(spec.origin).read_text(encoding="utf-8")
    return "from numba" in text or "import numba" in text


#: The package's own folder (found from this file, so that this module imports nothing of the package above it).
_PACKAGE = Path(__file__).resolve().parent


def dispatchers() -> list[Any]:
    """Every cached numba dispatcher defined at module level in robust_ts (the modules that import numba).

    The configurations' entries made on demand (closures) are not among them but live in the same folder as their
    module's."""
    from numba.core.registry import CPUDispatcher

    found = []
    for info in pkgutil.walk_packages([str(_PACKAGE)], "robust_ts."):  # the package's folder: this file's
        if info.ispkg or not _uses_numba(info.name):
            continue
        module = importlib.import_module(info.name)
        for obj in vars(module).values():
            if isinstance(obj, CPUDispatcher) and getattr(obj.py_func, "__module__", None) == info.name:
                if getattr(getattr(obj, "_cache", None), "_cache_path", None):  # a NullCache (cache=False) has none
                    found.append(obj)
    return found


@dataclass(frozen=True)
class CacheFolder:
    """One folder of numba cache files and the robust_ts files in it."""

    path: Path
    source: Path  #: the robust_ts source folder whose functions are cached here
    files: tuple[Path, ...]

    @property
    def size(self) -> int:
        """Bytes of robust_ts's cache files in the folder."""
        return sum(f.stat().st_size for f in self.files if f.exists())


def cache_folders() -> list[CacheFolder]:
    """The folders numba caches robust_ts's kernels in, each with robust_ts's cache files there.

    A file is robust_ts's when it ends in ``.nbi`` or ``.nbc`` and its name starts with the stem of a module of
    the source folder (numba names them ``<module>.<function>-<line>.py<version>.nbi``)."""
    folders: dict[Path, Path] = {}
    for d in dispatchers():
        source = Path(d.py_func.__code__.co_filename).resolve().parent
        folders.setdefault(Path(d._cache._cache_path), source)
    out = []
    for path, source in sorted(folders.items()):
        stems = {p.stem for p in source.glob("*.py")}
        names = sorted(path.iterdir()) if path.is_dir() else []
        files = tuple(f for f in names if f.is_file() and f.suffix in SUFFIXES and f.name.split(".")[0] in stems)
        out.append(CacheFolder(path, source, files))
    return out


def clear() -> tuple[int, int]:
    """Remove robust_ts's numba cache files (only those); return (files removed, bytes freed)."""
    n = freed = 0
    for folder in cache_folders():
        for f in folder.files:
            try:
                size = f.stat().st_size
                f.unlink()
            except FileNotFoundError:  # another process cleared it first
                continue
            n += 1
            freed += size
    return n, freed


def human(size: float) -> str:
    """Bytes as ``12.3 MB``."""
    for unit in ("B", "kB", "MB", "GB"):
        if size < 1000 or unit == "GB":
            return f"{size:.0f} {unit}" if unit == "B" else f"{size:.1f} {unit}"
        size /= 1000
    raise AssertionError  # pragma: no cover


class CompileNotice:
    """While active, announce numba compiling robust_ts's functions: one line when the first compile starts,
    then ``still compiling… N s`` every ``tick`` seconds while a compile is under way (on ``stream``, stderr by
    default). Nothing is printed when every kernel loads from the cache.

    ``with CompileNotice(): ...`` around a command; ``compiled`` and ``seconds`` say afterwards what happened."""

    def __init__(self, stream: TextIO | None = None, tick: float = TICK_S, typical: str = TYPICAL_COMPILE_S):
        self.stream = stream
        self.tick = tick
        self.typical = typical
        self.compiled = 0  #: robust_ts functions numba compiled (cache misses)
        self.seconds = 0.0  #: wall time spent inside those compiles (outermost ones)
        self._depth = 0
        self._began: float | None = None
        self._outer: float | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._listener: Any = None

    def _say(self, text: str) -> None:
        stream = self.stream if self.stream is not None else sys.stderr
        print(f"robust-ts: {text}", file=stream, flush=True)

    def _start(self, event: Any) -> None:
        dispatcher = (event.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if not module.startswith("robust_ts"):
            return
        self.compiled += 1
        self._depth += 1
        if self._depth == 1:
            self._outer = time.perf_counter()
        if self._began is None:
            self._began = time.perf_counter()
            self._say(f"compiling the control kernels for this configuration (about {self.typical}, once; "
                      "later runs load them from the cache)")  # fmt: skip
            self._thread = threading.Thread(target=self._ticker, name="robust-ts-compile-notice", daemon=True)
            self._thread.start()

    def _end(self, event: Any) -> None:
        dispatcher = (event.data or {}).get("dispatcher")
        module = getattr(getattr(dispatcher, "py_func", None), "__module__", "") or ""
        if not module.startswith("robust_ts") or self._depth == 0:
            return
        self._depth -= 1
        if self._depth == 0 and self._outer is not None:
            self.seconds += time.perf_counter() - self._outer

    def _ticker(self) -> None:
        while not self._stop.wait(self.tick):
            if self._depth > 0 and self._began is not None:
                self._say(f"still compiling… {time.perf_counter() - self._began:.0f} s")

    def __enter__(self) -> CompileNotice:
        from numba.core import event

        notice = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                notice._start(ev)

            def on_end(self, ev: Any) -> None:
                notice._end(ev)

        self._listener = _Listener()
        event.register("numba:compile", self._listener)
        return self

    def __exit__(self, *exc: object) -> None:
        from numba.core import event

        event.unregister("numba:compile", self._listener)
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
