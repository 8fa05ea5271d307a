"""Generated C for the NLP's functions, compiled once and cached on disk.

The library is named by a hash of everything that changes the generated code (the problem's
shape, the backend's function set, the CasADi version, the compiler and its flags) and lives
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
from pathlib import Path
from typing import Sequence

import casadi as ca


def cache_dir(override: str | os.PathLike | None = None) -> Path:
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


def library_key(shape_key: str, functions: Sequence[str], compiler: str, flags: Sequence[str]) -> str:
    blob = "|".join([shape_key, ",".join(functions), ca.__version__, compiler, " ".join(flags)])
    return hashlib.sha256(blob.encode()).hexdigest()[:20]


def compiled_library(
    name: str,
    shape_key: str,
    functions: Sequence[ca.Function],
    flags: Sequence[str] = ("-O1",),
    directory: str | os.PathLike | None = None,
    compiler: str | None = None,
) -> Path | None:
    """Path of a shared library exporting ``functions`` (built on first use), or None."""
    cc = compiler or find_compiler()
    if cc is None:
        return None
    key = library_key(shape_key, [f.name() for f in functions], cc, flags)
    root = cache_dir(directory)
    target = root / f"{name}_{key}.so"
    if target.exists():
        return target
    try:
        root.mkdir(parents=True, exist_ok=True)
        with open(root / f"{name}_{key}.lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # another process may be building the same file
            if target.exists():
                return target
            with tempfile.TemporaryDirectory(dir=root) as tmp:
                src_name = f"{name}_{key}.c"
                gen = ca.CodeGenerator(src_name, {"with_header": False})
                for fn in functions:
                    gen.add(fn)
                gen.generate(tmp + os.sep)
                out = Path(tmp) / "lib.so"
                subprocess.run(
                    [cc, *flags, "-fPIC", "-shared", str(Path(tmp) / src_name), "-o", str(out), "-lm"],
                    check=True,
                    capture_output=True,
                )
                os.replace(out, target)  # atomic on one file system
        return target
    except (OSError, subprocess.CalledProcessError, RuntimeError) as exc:
        warnings.warn(f"hmpc: could not build {name} ({exc}); using the pure-CasADi solver", RuntimeWarning)
        return None
