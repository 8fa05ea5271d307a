"""Generated C for the NLP's functions, compiled once and cached on disk.

The library is named by a hash of the generated C source (so of the problem's shape, the
formulation, the backend's function set and the CasADi version), the compiler and its flags,
and lives
in ``$HMPC_CACHE_DIR`` or ``~/.cache/hmpc``.  Several processes may start at once: the build
holds an exclusive file lock and publishes the library by an atomic rename, so a reader sees
either no file or a complete one.  Without a C compiler (or when the build fails) the caller
gets ``None`` and runs the pure-CasADi functions instead.
"""
from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
import warnings
from collections.abc import Sequence
from pathlib import Path

import casadi as ca


def cache_dir(override: str | os.PathLike[str] | None = None) -> Path:
    """Where compiled solvers live: ``override``, else $HMPC_CACHE_DIR, else ~/.cache/hmpc."""
    if override is not None:
        return Path(override)
    env = os.environ.get("HMPC_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "hmpc"


def find_compiler(preferred: str = "gcc") -> str | None:
    for name in (os.environ.get("CC"), preferred, "cc", "clang"):
        if name and shutil.which(name):
            return name
    return None


def compiled_library(
    name: str,
    functions: Sequence[ca.Function],
    flags: Sequence[str] = ("-O1",),
    directory: str | os.PathLike[str] | None = None,
    compiler: str | None = None,
) -> Path | None:
    """Path of a shared library exporting ``functions`` (built on first use), or None.

    The C source is generated first (milliseconds) and its hash, with the compiler and
    flags, names the library: a changed formulation can never load a stale binary.
    """
    cc = compiler or find_compiler()
    if cc is None:
        return None
    root = cache_dir(directory)
    try:
        root.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=root) as tmp:
            src = Path(tmp) / f"{name}.c"
            gen = ca.CodeGenerator(src.name, {"with_header": False})
            for fn in functions:
                gen.add(fn)
            gen.generate(tmp + os.sep)
            digest = hashlib.sha256(src.read_bytes() + f"|{cc}|{' '.join(flags)}".encode()).hexdigest()[:20]
            target = root / f"{name}_{digest}.so"
            if target.exists():
                return target
            with open(root / f"{name}_{digest}.lock", "w") as lock:
                fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building the same file
                if target.exists():
                    return target
                out = Path(tmp) / "lib.so"
                subprocess.run([cc, *flags, "-fPIC", "-shared", str(src), "-o", str(out), "-lm"], check=True, capture_output=True)
                os.replace(out, target)  # atomic on one file system: readers see all or nothing
        return target
    except (OSError, subprocess.CalledProcessError, RuntimeError) as exc:
        warnings.warn(f"hmpc: could not build {name} ({exc}); using the pure-CasADi solver", RuntimeWarning, stacklevel=2)
        return None
