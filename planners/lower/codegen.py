"""Generated C for the NLP's functions, compiled once and cached on disk.

The library is named by a hash of the generated C source (so of the problem's shape, the
formulation, the backend's function set and the CasADi version), the compiler and its flags,
and lives in ``$HMPC_CACHE_DIR``, else ``$XDG_CACHE_HOME/hmpc``, else ``~/.cache/hmpc``.

:func:`start_library` generates the source at once (milliseconds) and compiles it on a small
thread pool (gcc in subprocesses), so the libraries of several solvers build in parallel; the
first build of a process prints one line to stderr saying what it builds, where, and how long
it took.  With ``quick_flags`` (the solvers use ``-O0``) a library not yet cached is first
built with those flags (about three times faster to compile, cycles ~10-20 % slower) and the
optimised one (``flags``) is built by a detached, niced process for the next run, once this
process has exited.  With ``defer`` a library not cached yet is left to that detached process
alone (the caller runs on another library meanwhile: ``MPCC.start_builds(defer_small=True)``).

Several processes may start at once: each build holds an exclusive file lock and publishes the
library by an atomic rename, so a reader sees either no file or a complete one.  Without a C
compiler (or when a build fails) the caller gets ``None`` and runs the pure-CasADi functions
instead; a missing compiler is warned about once per process.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import casadi as ca

UPGRADE_STALE_S = 900.0  # a background build marker older than this is from a dead process


def cache_dir(override: str | os.PathLike[str] | None = None) -> Path:
    """Where compiled solvers live: ``override``, else $HMPC_CACHE_DIR, else
    $XDG_CACHE_HOME/hmpc, else ~/.cache/hmpc."""
    if override is not None:
        return Path(override)
    env = os.environ.get("HMPC_CACHE_DIR")
    if env:
        return Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg and os.path.isabs(xdg) else Path.home() / ".cache") / "hmpc"


def find_compiler(preferred: str = "gcc") -> str | None:
    """The C compiler command: $CC when set (only it: a CC that is not there means none), else
    the first of ``preferred``, cc, clang on PATH; None when there is none."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        return cc if shutil.which(shlex.split(cc)[0]) else None
    for name in (preferred, "cc", "clang"):
        if shutil.which(name):
            return name
    return None


_state_lock = threading.Lock()
_warned: set[str] = set()
_pool: ThreadPoolExecutor | None = None
_batch = {"pending": 0, "count": 0, "start": 0.0, "quick": False}


def _after_fork() -> None:
    """A forked child has none of the parent's pool threads (and maybe a held lock): start afresh."""
    global _pool, _state_lock
    _pool, _state_lock = None, threading.Lock()
    _batch.update(pending=0, count=0, start=0.0, quick=False)


os.register_at_fork(after_in_child=_after_fork)


def _warn_once(key: str, message: str) -> None:
    with _state_lock:
        if key in _warned:
            return
        _warned.add(key)
    warnings.warn(message, RuntimeWarning, stacklevel=3)


def _no_compiler() -> None:
    cc = os.environ.get("CC", "").strip()
    what = f"CC={cc!r} is not an executable" if cc else "no C compiler found (gcc, cc, clang are not on PATH)"
    _warn_once("compiler", f"hmpc: {what}: the solvers run in CasADi's virtual machine, several times slower "
                           f"than compiled; install gcc (or set CC) and the next run builds and caches them")


def _executor() -> ThreadPoolExecutor:
    global _pool
    with _state_lock:
        if _pool is None:
            # one more gcc than cores: the builds differ in size, and two on two cores left one core idle
            # while the largest finished alone (3.5 s instead of 2.6 s for the three libraries here)
            _pool = ThreadPoolExecutor(max_workers=min(8, (os.cpu_count() or 1) + 1), thread_name_prefix="hmpc-cc")
        return _pool


def _begin(root: Path, quick: bool) -> None:
    with _state_lock:
        if _batch["pending"] == 0:
            _batch.update(count=0, start=time.perf_counter(), quick=False)
            print(f"hmpc: building solvers (first run, cached in {root}): ", end="", file=sys.stderr, flush=True)
        _batch["pending"] += 1
        _batch["count"] += 1
        _batch["quick"] = _batch["quick"] or quick


def _end() -> None:
    with _state_lock:
        _batch["pending"] -= 1
        if _batch["pending"]:
            return
        n, seconds = _batch["count"], time.perf_counter() - _batch["start"]
        later = "; the optimised ones build in the background for the next run" if _batch["quick"] else ""
        print(f"{n} librar{'y' if n == 1 else 'ies'} ... done in {seconds:.1f} s{later}", file=sys.stderr, flush=True)


def _digest(source: bytes, cc: str, flags: Sequence[str]) -> str:
    return hashlib.sha256(source + f"|{cc}|{' '.join(flags)}".encode()).hexdigest()[:20]


def _compile(cc: str, flags: Sequence[str], src: Path, target: Path) -> None:
    """Build ``target`` from ``src`` under its lock unless it exists (raises on failure)."""
    with open(target.with_suffix(".lock"), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building the same file
        if target.exists():
            return
        out = target.with_name(f"{target.stem}.{os.getpid()}.{threading.get_ident()}.tmp")
        try:
            subprocess.run([*shlex.split(cc), *flags, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"],
                           check=True, capture_output=True)
            os.replace(out, target)  # atomic on one file system: readers see all or nothing
        finally:
            out.unlink(missing_ok=True)


# The detached optimised build: standard library only (no hmpc import), niced, survives its parent.
# It starts once its parent has exited and builds one library at a time (upgrade.lock): on two
# cores, three niced gcc beside an episode doubled its cycle times and made a tenth of the first
# run's cycles miss their budget, though nice 19 should have kept them out of its way.
_UPGRADE = r"""
import fcntl, os, subprocess, sys, time
parent, src, target, marker, *cmd = sys.argv[1:]
try:
    os.nice(19)
    while os.getppid() == int(parent):
        time.sleep(0.5)
    with open(os.path.join(os.path.dirname(target), "upgrade.lock"), "w") as one_at_a_time, \
            open(target[:-3] + ".lock", "w") as lock:
        fcntl.flock(one_at_a_time, fcntl.LOCK_EX)
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not os.path.exists(target):
            tmp = target[:-3] + ".%d.bg.tmp" % os.getpid()
            if subprocess.run(cmd + [src, "-o", tmp, "-lm"], capture_output=True).returncode == 0:
                os.replace(tmp, target)
            elif os.path.exists(tmp):
                os.remove(tmp)
finally:
    for path in (src, marker):
        try:
            os.remove(path)
        except OSError:
            pass
"""


def _start_upgrade(cc: str, flags: Sequence[str], source: bytes, target: Path) -> None:
    """Build ``target`` with ``flags`` in a detached niced process, unless one is already at it."""
    marker = target.with_suffix(".building")
    try:
        if marker.exists() and time.time() - marker.stat().st_mtime < UPGRADE_STALE_S:
            return
        marker.unlink(missing_ok=True)
        fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        os.close(fd)
    except OSError:
        return  # another process started it a moment ago (or the folder is read-only)
    src = target.with_suffix(".bg.c")
    try:
        src.write_bytes(source)
        subprocess.Popen([sys.executable, "-c", _UPGRADE, str(os.getpid()), str(src), str(target), str(marker),
                          *shlex.split(cc), *flags, "-fPIC", "-shared"],
                         stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True, close_fds=True)
    except OSError:
        marker.unlink(missing_ok=True)
        src.unlink(missing_ok=True)


def _done(value: Path | None) -> Future[Path | None]:
    fut: Future[Path | None] = Future()
    fut.set_result(value)
    return fut


def start_library(
    name: str,
    functions: Sequence[ca.Function],
    flags: Sequence[str] = ("-O1",),
    directory: str | os.PathLike[str] | None = None,
    compiler: str | None = None,
    quick_flags: Sequence[str] | None = None,
    defer: bool = False,
) -> Future[Path | None] | None:
    """A Future of the path of a shared library exporting ``functions``, or of None (no
    compiler, or the build failed: the caller runs CasADi's virtual machine).

    The C source is generated here, in the calling thread (CasADi is not called from the build
    threads); its hash, with the compiler and flags, names the library, so a changed
    formulation can never load a stale binary.  A cached library resolves at once; otherwise
    the build runs on the pool.  ``quick_flags``: see the module docstring.  ``defer``: a
    library not cached yet is not built in this process but by the detached one, for the next
    run, and None (not a Future) is returned."""
    cc = compiler or find_compiler()
    if cc is None:
        _no_compiler()
        return _done(None)
    if quick_flags is not None and tuple(quick_flags) == tuple(flags):
        quick_flags = None
    root = cache_dir(directory)
    tmp = None
    try:
        root.mkdir(parents=True, exist_ok=True)
        tmp = tempfile.mkdtemp(dir=root, prefix=f".{name}-")
        src = Path(tmp) / f"{name}.c"
        gen = ca.CodeGenerator(src.name, {"with_header": False})
        for fn in functions:
            gen.add(fn)
        gen.generate(tmp + os.sep)
        source = src.read_bytes()
    except (OSError, RuntimeError) as exc:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
        warnings.warn(f"hmpc: could not generate {name} in {root} ({exc}); using the pure-CasADi solver",
                      RuntimeWarning, stacklevel=2)
        return _done(None)
    target = root / f"{name}_{_digest(source, cc, flags)}.so"
    quick = root / f"{name}_{_digest(source, cc, quick_flags)}.so" if quick_flags else None
    if target.exists() or (quick is not None and quick.exists()):
        shutil.rmtree(tmp, ignore_errors=True)
        if not target.exists():
            _start_upgrade(cc, flags, source, target)
        return _done(target if target.exists() else quick)
    if defer:
        shutil.rmtree(tmp, ignore_errors=True)
        _start_upgrade(cc, flags, source, target)
        return None
    build, build_flags = (quick, tuple(quick_flags or ())) if quick is not None else (target, tuple(flags))

    def job() -> Path | None:
        try:
            _compile(cc, build_flags, src, build)
            if quick is not None:
                _start_upgrade(cc, flags, source, target)
            return build
        except (OSError, subprocess.CalledProcessError) as exc:
            detail = exc.stderr.decode(errors="replace").strip()[-400:] if isinstance(exc, subprocess.CalledProcessError) else exc
            warnings.warn(f"hmpc: could not build {name} with {cc} ({detail}); using the pure-CasADi solver",
                          RuntimeWarning, stacklevel=2)
            return None
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
            _end()

    _begin(root, quick is not None)
    return _executor().submit(job)


def compiled_library(
    name: str,
    functions: Sequence[ca.Function],
    flags: Sequence[str] = ("-O1",),
    directory: str | os.PathLike[str] | None = None,
    compiler: str | None = None,
) -> Path | None:
    """Path of a shared library exporting ``functions`` (built on first use, waiting for it), or None."""
    future = start_library(name, functions, flags, directory, compiler)
    assert future is not None  # not deferred
    return future.result()
